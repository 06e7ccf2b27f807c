"""How conav compiles its per-pixel and per-point loops (numba): one policy for every kernel module.

``kernel`` compiles a function on its first call and caches the machine code on disk (the next
process loads it), releases the GIL, keeps numpy's float semantics for errors (a division by zero
gives inf or nan, as in numpy, not an exception) and leaves out bounds checks (the callers pass
arrays of the sizes the kernels document).
"""

from __future__ import annotations

import numba

kernel = numba.njit(cache=True, nogil=True, error_model="numpy", boundscheck=False)
