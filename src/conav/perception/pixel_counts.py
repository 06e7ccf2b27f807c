"""Pixel counts of the instance ids a frame sees with valid depth, in one compiled pass (numba) over the
frame instead of a mask, a gather and a ``bincount`` (the same counts; about a millisecond less per
640 x 480 frame). Compiled code is cached on disk after the first call of a process."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from conav.core.compiled import kernel


@kernel
def visible_instance_counts(
    instance: NDArray[np.integer], depth: NDArray[np.floating], n: int
) -> NDArray[np.int64]:
    """Per instance id in [0, ``n``), its pixels whose depth is valid (> 0); other ids are not counted."""
    counts = np.zeros(n, dtype=np.int64)
    h, w = instance.shape
    for r in range(h):
        for c in range(w):
            i = instance[r, c]
            if depth[r, c] > 0 and i >= 0 and i < n:
                counts[i] += 1
    return counts
