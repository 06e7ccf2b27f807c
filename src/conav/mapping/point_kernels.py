"""Compiled loops of back-projection, voxel location and hit counting (``FrameProjector.project``,
``VoxelLayout.locate`` and ``VoxelMap.integrate`` document what they compute): one pass over a frame's
points each, instead of a dozen whole-array numpy passes.

The float32 (or float64) operations are numpy's, in numpy's order, so the points, cells and layers are
bit for bit the same; ``tests/test_point_kernels.py`` checks that against the numpy formulation.
Compiled code is cached on disk after the first call of a process.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from conav.core.compiled import kernel


@kernel
def back_project(
    depth: NDArray[np.float32],
    pixels: NDArray[np.intp],
    dirs: NDArray[np.float32],
    cos_yaw: np.float32,
    sin_yaw: np.float32,
    cam_x: np.float32,
    cam_y: np.float32,
    cam_z: np.float32,
) -> tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.float32]]:
    """World (x, y, z) of the sampled pixels ``pixels`` of ``depth`` along their yaw-0 ray directions
    ``dirs`` (3, N), for a camera at (``cam_x``, ``cam_y``, ``cam_z``) turned by the yaw."""
    n = pixels.shape[0]
    x = np.empty(n, dtype=np.float32)
    y = np.empty(n, dtype=np.float32)
    z = np.empty(n, dtype=np.float32)
    for k in range(n):
        i = pixels[k]
        d = depth[i]
        a = d * dirs[0, i]
        b = d * dirs[1, i]
        x[k] = (cos_yaw * a - sin_yaw * b) + cam_x
        y[k] = (sin_yaw * a + cos_yaw * b) + cam_y
        z[k] = d * dirs[2, i] + cam_z
    return x, y, z


@kernel
def locate_points(
    x: NDArray[np.floating],
    y: NDArray[np.floating],
    z: NDArray[np.floating],
    origin_x: np.float32,
    origin_y: np.float32,
    z_min: np.float32,
    inv_res: np.float32,
    rows: int,
    cols: int,
    layers: int,
    max_height: np.float32,
) -> tuple[NDArray[np.intp], NDArray[np.int64], NDArray[np.int64]]:
    """(kept point index, flat cell, layer) of the points inside the grid and the band
    [``z_min``, ``max_height``); a point at the very top of the band is put in the last layer."""
    n = x.shape[0]
    keep = np.empty(n, dtype=np.intp)
    cell = np.empty(n, dtype=np.int64)
    layer = np.empty(n, dtype=np.int64)
    m = 0
    top = layers - 1
    for i in range(n):
        colf = (x[i] - origin_x) * inv_res
        rowf = (y[i] - origin_y) * inv_res
        layf = (z[i] - z_min) * inv_res
        if colf >= 0 and colf < cols and rowf >= 0 and rowf < rows and layf >= 0 and z[i] < max_height:
            keep[m] = i
            cell[m] = np.int64(rowf) * cols + np.int64(colf)
            lay = np.int64(layf)
            layer[m] = lay if lay < top else top
            m += 1
    return keep[:m], cell[:m], layer[:m]


@kernel
def count_hits(
    hits: NDArray[np.uint8], owner: NDArray[np.int32], voxels: NDArray[np.int64]
) -> tuple[NDArray[np.uint8], NDArray[np.intp]]:
    """One frame's hits at ``voxels`` (one entry per point, duplicates allowed): every voxel it hit gains
    one hit (at most 255). Returns each point's voxel hit count before the frame and, for each voxel the
    frame created, the last of its points (ascending). ``owner`` is scratch of the map's size."""
    n = voxels.shape[0]
    before = np.empty(n, dtype=np.uint8)
    for i in range(n):
        before[i] = hits[voxels[i]]
    fresh = 0
    for i in range(n):
        h = before[i]
        hits[voxels[i]] = (h if h < 254 else np.uint8(254)) + np.uint8(1)
        if h == 0:
            owner[voxels[i]] = i
            fresh += 1
    new = np.empty(fresh, dtype=np.intp)
    m = 0
    for i in range(n):
        if before[i] == 0 and owner[voxels[i]] == i:
            new[m] = i
            m += 1
    return before, new[:m]
