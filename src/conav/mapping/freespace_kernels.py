"""Compiled loops of the free-space scan and the outlier filter (``mapping/freespace.py`` documents the
rules): each is one pass over a frame's points or pixels instead of several whole-array numpy passes.

They compute exactly what the numpy formulation computes, bit for bit: the same float32 and float64
operations in the same order. Two ranges avoid the slow libm ``hypot`` calls numpy makes without
changing a bit: a float32 range is ``float32(sqrt(double(dx)² + double(dy)²))``, which is how glibc's
``hypotf`` computes it, and the nearest range per cell calls ``hypot`` only for the points whose squared
distance can be the cell's least. ``tests/test_freespace_kernels.py`` checks each kernel against the
numpy formulation on synthetic frames made to hit the edge cases and on every frame of a noisy episode.
Compiled code is cached on disk after the first call of a process.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from conav.core.compiled import kernel


@kernel
def scan_histogram(
    x: NDArray[np.float32],
    y: NDArray[np.float32],
    px: np.float32,
    py: np.float32,
    inv_res: np.float32,
    n_r: int,
    bin_offset: NDArray[np.int32],
    pixels: NDArray[np.intp],
    above_floor: NDArray[np.bool_],
    size: int,
    key: NDArray[np.int32],
    counts: NDArray[np.int64],
) -> None:
    """(bin, range cell) histogram of a frame's points into ``counts`` (2 * ``size``: floor points, then
    points above the floor band) and each point's histogram key into ``key``. The range cell is
    ``int32(hypotf(x - px, y - py) * inv_res)``, capped at ``n_r - 1`` (float32 points)."""
    last = np.int32(n_r - 1)
    for i in range(x.shape[0]):
        dx = np.float64(x[i] - px)
        dy = np.float64(y[i] - py)
        r = np.float32(math.sqrt(dx * dx + dy * dy)) * inv_res
        k = np.int32(r)
        if k > last:
            k = last
        k += bin_offset[pixels[i]]
        if above_floor[i]:
            k += np.int32(size)
        key[i] = k
        counts[k] += 1


@kernel
def front_ghost_cells(
    above: NDArray[np.int64], window: NDArray[np.int64], depth: int, front_share: float
) -> NDArray[np.bool_]:
    """(bin, range cell) cells of ``above`` (counts of points above the floor band) that hold fewer than
    ``front_share`` times the points of a cell up to ``window[j]`` (at most ``depth``) behind them."""
    nb, n_r = above.shape
    out = np.zeros((nb, n_r), dtype=np.bool_)
    for b in range(nb):
        for j in range(n_r):
            a = above[b, j]
            if a == 0:
                continue
            behind = 0
            for k in range(1, depth + 1):
                if j + k < n_r and window[j] >= k and above[b, j + k] > behind:
                    behind = above[b, j + k]
            out[b, j] = a < front_share * behind
    return out


@kernel
def nearest_range_per_cell(
    local: NDArray[np.int64], x: NDArray[np.float64], y: NDArray[np.float64], px: float, py: float, span: int
) -> NDArray[np.float64]:
    """Per cell of a span of ``span`` cells (``local`` indices), the least ``hypot(x - px, y - py)`` of
    its points (``inf`` where it has none). A point whose squared distance exceeds its cell's least by a
    relative 1e-12 is farther by far more than ``hypot``'s rounding, so only the others are measured."""
    least_sq = np.full(span, np.inf)
    for i in range(local.shape[0]):
        dx = x[i] - px
        dy = y[i] - py
        q = dx * dx + dy * dy
        if q < least_sq[local[i]]:
            least_sq[local[i]] = q
    nearest = np.full(span, np.inf)
    for i in range(local.shape[0]):
        c = local[i]
        dx = x[i] - px
        dy = y[i] - py
        if dx * dx + dy * dy <= least_sq[c] * (1.0 + 1e-12):
            r = math.hypot(dx, dy)
            if r < nearest[c]:
                nearest[c] = r
    return nearest


@kernel
def flying_pixel_mask(d: NDArray[np.float32], jump: np.float32) -> NDArray[np.bool_]:
    """``freespace.flying_pixels`` of a contiguous float32 depth image (its docstring gives the rule)."""
    h, w = d.shape
    interior = np.zeros((h, w), dtype=np.bool_)
    edge = np.zeros((h, w), dtype=np.bool_)
    for i in range(h):
        for j in range(w):
            c = d[i, j]
            if not c > 0:
                continue
            # the span of the 3 x 3 cross; pixels outside the image do not count (OpenCV's border)
            hi = c
            lo = c
            if i > 0:
                hi = max(hi, d[i - 1, j])
                lo = min(lo, d[i - 1, j])
            if i + 1 < h:
                hi = max(hi, d[i + 1, j])
                lo = min(lo, d[i + 1, j])
            if j > 0:
                hi = max(hi, d[i, j - 1])
                lo = min(lo, d[i, j - 1])
            if j + 1 < w:
                hi = max(hi, d[i, j + 1])
                lo = min(lo, d[i, j + 1])
            if hi - lo > c * jump:
                edge[i, j] = True
            else:
                interior[i, j] = True
    out = np.zeros((h, w), dtype=np.bool_)
    zero = np.float32(0.0)
    for i in range(h):
        for j in range(w):
            if not edge[i, j]:
                continue
            c = d[i, j]
            tol = c * jump
            supported = False
            close = 0
            for di, dj in ((-1, 0), (1, 0), (0, -1), (0, 1)):
                a, b = i + di, j + dj
                n = d[a, b] if 0 <= a < h and 0 <= b < w else zero
                if n > 0 and abs(n - c) <= tol:
                    close += 1
                    if interior[a, b]:
                        supported = True
            if not supported and close < 2:
                out[i, j] = True
    return out


@kernel
def carved_cells(
    bound: NDArray[np.float64],
    cos_a: NDArray[np.float64],
    sin_a: NDArray[np.float64],
    s: NDArray[np.float64],
    px: float,
    py: float,
    origin_x: float,
    origin_y: float,
    res: float,
    rows: int,
    cols: int,
) -> NDArray[np.int64]:
    """Flat grid cells of the scan's samples, bin by bin: sample i of bin b (at ``px + cos_a[b] * s[i]``,
    ``py + sin_a[b] * s[i]``) where ``s[i] <= bound[b]``, in the cell ``floor((x - origin_x) / res)``
    (and so for y); samples off the grid are left out, duplicates kept."""
    out = np.empty(bound.shape[0] * s.shape[0], dtype=np.int64)
    n = 0
    for b in range(bound.shape[0]):
        for i in range(s.shape[0]):
            if s[i] <= bound[b]:
                col = np.int64(np.floor((px + cos_a[b] * s[i] - origin_x) / res))
                row = np.int64(np.floor((py + sin_a[b] * s[i] - origin_y) / res))
                if row >= 0 and row < rows and col >= 0 and col < cols:
                    out[n] = row * cols + col
                    n += 1
    return out[:n]
