"""Compiled per-pixel loops of the sensor noise models (``sim/noise.py`` documents the models).

Each model is one pass over the frame (numba, ``nogil``, one thread): the edge, grazing and noise
tests of a pixel read its 3 x 3 cross neighbourhood once, instead of a dozen whole-frame array passes.
The random numbers come in as bytes drawn from the robot's ``numpy.random.Generator``, so a run stays
reproducible from its seed. Compiled code is cached on disk after the first call of a process.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

from conav.core.compiled import kernel

#: fixed-point unit of the colour kernel's Gaussian draws (int16: |draw| < 32 sigma)
NOISE_ONE = 1024


@numba.njit(inline="always", error_model="numpy")
def _keep(
    c: np.float32,
    up: np.float32,
    down: np.float32,
    left: np.float32,
    right: np.float32,
    jump: np.float32,
    graze: np.float32,
) -> tuple[np.bool_, np.bool_]:
    """(object edge, worth a depth reading) of a pixel from its clean depth and 3 x 3 cross."""
    two = np.float32(2.0)
    is_edge = max(abs(left - two * c + right), abs(up - two * c + down)) > jump * c
    hi = max(max(max(up, down), max(left, right)), c)
    lo = min(min(min(up, down), min(left, right)), c)
    grazing = (hi - lo > graze * c) & (graze > np.float32(0.0)) & (not is_edge)
    return is_edge, (c > np.float32(0.0)) & (not grazing)


@kernel
def depth_noise(
    zp: NDArray[np.float32],
    noise: NDArray[np.float32],
    out: NDArray[np.float32],
    edge: NDArray[np.bool_],
    stereo: bool,
    axial: tuple[float, float, float],
    scale: float,
    edge_jump: float,
    graze: float,
    min_depth: float,
    max_depth: float,
) -> int:
    """Noisy depth into ``out`` and the object-edge mask into ``edge``; returns the number of edge
    pixels. ``zp`` is the clean depth padded by one replicated pixel. Holes (0) stay 0.

    ``stereo``: ``noise`` holds Gaussian draws in disparity units (steps, or pixels without
    quantisation). Kinect: ``noise`` is unit Gaussian, sigma = a + b (z - z0)^2 in depth (``axial``).
    ``scale`` is f B / step, and disparity is rounded to whole steps; -f B means no rounding."""
    rows, cols = out.shape
    count = 0
    ka, kb, kz = np.float32(axial[0]), np.float32(axial[1]), np.float32(axial[2])
    quantise = scale > 0.0
    sc, jump, gz = np.float32(abs(scale)), np.float32(edge_jump), np.float32(graze)
    lo_ok, hi_ok = np.float32(min_depth), np.float32(max_depth)
    zero, half = np.float32(0.0), np.float32(0.5)
    for i in range(rows):
        zu, zc, zd = zp[i], zp[i + 1], zp[i + 2]
        ni, oi, ei = noise[i], out[i], edge[i]
        for j in range(cols):
            c = zc[j + 1]
            is_edge, keep = _keep(c, zu[j + 1], zd[j + 1], zc[j], zc[j + 2], jump, gz)
            # disparity of the noisy return: noise added in disparity (stereo) or in depth (Kinect)
            d = sc / c + ni[j] if stereo else sc / (c + (ka + kb * (c - kz) * (c - kz)) * ni[j])
            if quantise:
                d = np.float32(math.floor(d + half))
            v = sc / d
            oi[j] = v if keep & (d > zero) & (v >= lo_ok) & (v <= hi_ok) else zero
            ei[j] = is_edge
            count += int(is_edge)
    return count


@kernel
def edge_surfaces(
    z: NDArray[np.float32], idx: NDArray[np.int64]
) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """The nearest and farthest clean depth in the 3 x 3 cross around each flat pixel index."""
    rows, cols = z.shape
    near = np.empty(len(idx), np.float32)
    far = np.empty(len(idx), np.float32)
    for k in range(len(idx)):
        i, j = idx[k] // cols, idx[k] % cols
        c = z[i, j]
        lo, hi = c, c
        for di, dj in ((-1, 0), (1, 0), (0, -1), (0, 1)):
            a, b = i + di, j + dj
            if 0 <= a < rows and 0 <= b < cols:
                v = z[a, b]
                lo = min(lo, v)
                hi = max(hi, v)
        near[k], far[k] = lo, hi
    return near, far


@kernel
def colour_noise(
    img: NDArray[np.uint8],
    noise: NDArray[np.int16],
    gain: float,
    shot: float,
    read: float,
    out: NDArray[np.uint8],
) -> None:
    """Over the flat arrays: exposed ``e = min(gain I, 255)``, then
    ``out = clip(rint(e + sqrt(shot e + read^2) * noise / NOISE_ONE), 0, 255)`` (``noise`` unit
    Gaussian in fixed point: half the memory traffic of float32)."""
    g, k, r2 = np.float32(gain), np.float32(shot), np.float32(read * read)
    unit = np.float32(1.0 / NOISE_ONE)
    top, half = np.float32(255.0), np.float32(0.5)
    for i in range(img.size):
        e = min(g * np.float32(img[i]), top)
        v = np.float32(math.floor(e + math.sqrt(k * e + r2) * (np.float32(noise[i]) * unit) + half))
        out[i] = np.uint8(min(max(v, np.float32(0.0)), top))
