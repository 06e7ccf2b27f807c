"""Free-space evidence and outlier removal for the team map (robust mapping of real or noisy depth).

Free space (``FreeSpaceCarver``), as a 2D costmap clears along a laser scan made from a depth image:
the frame's sampled pixels are binned by the azimuth of their rays (``BIN_DEG`` wide); in each bin the
nearest point above the floor band (an obstacle, or anything taller) bounds what the camera saw
through, and where the bin has no such point, its farthest floor point does. The cells along the bin's
centre ray, from where the lowest ray of the camera reaches obstacle height (nearer cells are under
the camera's blind cone) to ``CARVE_MARGIN`` before that bound, are seen free in this frame. They are
free-space evidence for the occupancy log-odds (a miss), and they are explored floor: depth holes
(invalid pixels) between valid rays then leave no unknown gaps that would become frontiers.

Outliers (``MapConfig.outlier_filter``): flying pixels are dropped before back-projection: with
``outlier_edges`` "span" every pixel whose 3 x 3 neighbourhood in the sampled image spans
more than ``outlier_edge_jump`` of its depth (both sides of every depth edge, real structure included),
with "flying" (default) only the edge pixels that their 4 neighbours do not support (``flying_pixels``); and
points above the floor band with fewer than ``outlier_min_points`` points of the frame in the 3 x 3
cells around them (a radius filter on the 5 cm grid) are dropped after it. With free-space evidence the
filter also makes the occupancy evidence robust to depth and pose noise, which otherwise thickens every
wall by a cell or two and walls off free floor: front ghosts (the near tail of a surface's depth noise,
``FreeSpaceCarver.scan``) are no hits and are carved through, carving reaches the first real return
(``outlier_carve_margin``), and a hit weighs less the farther its cell (``range_weighted_hits``), so
that near views, which place walls best, outweigh far ones.

Both cost O(points of the frame) plus O(bins x range / resolution), independent of the map's size.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from numpy.typing import NDArray

from conav.core.geometry import MapGeometry, camera_rotation, pixel_rays
from conav.core.types import CameraIntrinsics, Pose
from conav.mapping.freespace_kernels import (
    carved_cells,
    flying_pixel_mask,
    front_ghost_cells,
    nearest_range_per_cell,
    scan_histogram,
)

#: azimuth bin width of the virtual scan (degrees): at 5 m neighbouring bin rays are 4.4 cm apart
BIN_DEG = 0.5
#: cells closer than this (metres) to a bin's bound stay untouched (depth noise, cell rounding)
CARVE_MARGIN = 0.1
#: range cells behind a (bin, range cell) that a front ghost is compared with: 3 cells (15 cm) from
#: ``GHOST_RANGE`` metres on, fewer nearer (as the square of the range: none within 2.3 m, where depth
#: noise is far below a cell)
GHOST_DEPTH = 3
GHOST_RANGE = 4.0
_CROSS = cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))
_BOX = np.ones((3, 3), np.float32)


class FreeSpaceCarver:
    """Free cells of one frame of a camera model (see module docstring); caches per camera pitch."""

    def __init__(
        self, intrinsics: CameraIntrinsics, stride: int, max_range: float, resolution: float
    ) -> None:
        self.intrinsics = intrinsics
        self.stride = stride
        self.max_range = max_range
        self.resolution = resolution
        self._rays = pixel_rays(intrinsics, stride)
        half = math.atan((intrinsics.width / 2.0) / intrinsics.fx)
        self.bins = max(1, int(math.ceil(2.0 * math.degrees(half) / BIN_DEG)))
        self._half = half
        #: range cells per bin of the (bin, range) histogram
        self._n_r = int(math.ceil(max_range / resolution)) + 2
        #: per range cell, how many cells behind it a front ghost is compared with (range^2 growth)
        r_cells = (np.arange(self._n_r) + 0.5) * resolution
        self._ghost_window = np.floor(GHOST_DEPTH * (r_cells / GHOST_RANGE) ** 2).astype(np.int64)
        self._by_pitch: dict[float, tuple[NDArray[np.int32], NDArray[np.float64], float]] = {}

    def _pitch_tables(self, pitch: float) -> tuple[NDArray[np.int32], NDArray[np.float64], float]:
        """(histogram row offset of each sampled pixel's azimuth bin, bin centre azimuths, lowest ray
        elevation) at ``pitch``."""
        key = round(pitch, 9)
        cached = self._by_pitch.get(key)
        if cached is None:
            d = self._rays @ camera_rotation(0.0, pitch).T  # (N, 3) world directions at yaw 0
            az = np.arctan2(d[:, 1], d[:, 0])
            width = 2.0 * self._half / self.bins
            b = np.clip(((az + self._half) / width).astype(np.int64), 0, self.bins - 1)
            centres = -self._half + (np.arange(self.bins) + 0.5) * width
            lowest = float(np.min(np.arctan2(d[:, 2], np.hypot(d[:, 0], d[:, 1]))))
            cached = ((b * self._n_r).astype(np.int32), np.asarray(centres, np.float64), lowest)
            if len(self._by_pitch) > 16:
                self._by_pitch.clear()
            self._by_pitch[key] = cached
        return cached

    def scan(
        self,
        geometry: MapGeometry,
        pose: Pose,
        camera_height: float,
        pitch: float,
        pixels: NDArray[np.intp],
        x: NDArray[np.floating],
        y: NDArray[np.floating],
        above_floor: NDArray[np.bool_],
        obstacle_min_height: float,
        front_share: float = 0.0,
        margin: float = CARVE_MARGIN,
    ) -> tuple[NDArray[np.int64], NDArray[np.bool_] | None]:
        """(flat cells seen free by one frame, duplicates possible; which points are front ghosts, or
        None when ``front_share`` is 0).

        ``pixels`` are the sampled-pixel indices of the frame's points (world ``x``, ``y``), and
        ``above_floor`` says which points lie above the floor band.

        Front ghosts: points above the floor band in a (bin, range cell) of the virtual scan that holds
        fewer than ``front_share`` times the points of a range cell up to ``GHOST_DEPTH`` behind it in
        the same bin (fewer cells at short range, see ``GHOST_RANGE``): the near tail of a surface's
        depth noise (a wall seen at 4 m with a few cm of noise puts a thin spray of points one or two
        cells in front of it). They are no obstacle evidence, and the bin is carved up to ``margin``
        before its first range cell that is not a ghost.
        """
        offset, centres, lowest = self._pitch_tables(pitch)
        if lowest >= 0 or len(pixels) == 0:
            return np.empty(0, dtype=np.int64), (np.zeros(len(pixels), bool) if front_share > 0 else None)
        res, n_r, nb = self.resolution, self._n_r, self.bins
        size = nb * n_r
        # (bin, range cell) histogram of floor points, and of points above the floor band (+ size)
        key = np.empty(len(x), dtype=np.int32)
        flat_counts = np.zeros(2 * size, dtype=np.int64)
        scan_histogram(
            x, y, np.float32(pose.x), np.float32(pose.y), np.float32(1.0 / res), n_r, offset,
            np.asarray(pixels, np.intp), np.asarray(above_floor, np.bool_), size, key, flat_counts,
        )  # fmt: skip
        counts = flat_counts.reshape(2, nb, n_r)
        ghosts = None
        if front_share > 0:
            ghost_cell = front_ghost_cells(counts[1], self._ghost_window, GHOST_DEPTH, float(front_share))
            counts[1][ghost_cell] = 0
            ghosts = np.zeros(len(key), dtype=bool)
            ghosts[above_floor] = ghost_cell.reshape(-1)[key[above_floor] - size]
        hist = counts > 0
        floor, hit = hist[0], hist[1]
        has_hit = hit.any(axis=1)
        first_hit = np.argmax(hit, axis=1) * res
        last_floor = (n_r - np.argmax(floor[:, ::-1], axis=1)) * res
        bound = np.where(has_hit, first_hit, np.where(floor.any(axis=1), last_floor, 0.0)) - margin
        # nearer than this the lowest ray is still above obstacle height: that floor is not seen
        start = max(camera_height - obstacle_min_height, 0.0) / math.tan(-lowest)
        far = float(bound.max())
        if far <= start:
            return np.empty(0, dtype=np.int64), ghosts
        s = np.arange(start, far + 1e-9, res)
        ang = centres + pose.yaw
        # the bins' directions come from numpy's cos and sin, as they always did (libm's may differ in a bit)
        cells = carved_cells(
            np.asarray(bound, np.float64), np.cos(ang), np.sin(ang), np.asarray(s, np.float64),
            float(pose.x), float(pose.y), float(geometry.origin_x), float(geometry.origin_y),
            float(geometry.resolution), int(geometry.rows), int(geometry.cols),
        )  # fmt: skip
        return cells, ghosts


def edge_pixels(sampled_depth: NDArray[np.float32], jump: float) -> NDArray[np.bool_]:
    """Valid pixels of a (sampled) depth image whose 3 x 3 cross neighbourhood spans more than
    ``jump`` times their depth: flying-pixel suspects at depth discontinuities."""
    d = np.ascontiguousarray(sampled_depth, dtype=np.float32)
    span = cv2.dilate(d, _CROSS) - cv2.erode(d, _CROSS)
    return np.asarray((span > d * np.float32(jump)) & (d > 0), dtype=bool)


def flying_pixels(sampled_depth: NDArray[np.float32], jump: float) -> NDArray[np.bool_]:
    """Pixels at depth edges (``edge_pixels``) that their 4 neighbours do not support: no neighbour off
    the edges lies within ``jump`` times their depth, nor do two neighbours on the edges. A flying pixel
    (a mix of the two surfaces at an edge, often next to others of random depths) matches neither
    surface; a pixel at the edge of a real surface, or on a thin structure, has neighbours on that
    surface, so clean depth loses (almost) nothing."""
    d = np.ascontiguousarray(sampled_depth, dtype=np.float32)
    # a neighbour "supports" a pixel within jump * its depth; two such neighbours on the edges count as
    # a line of pixels along a real surface's edge (or a thin structure)
    return np.asarray(flying_pixel_mask(d, np.float32(jump)))


def isolated_points(cells: NDArray[np.int64], geometry: MapGeometry, min_points: int) -> NDArray[np.bool_]:
    """Which of a frame's points (by flat cell) have fewer than ``min_points`` points of the same set in
    the 3 x 3 cells around them (their own included)."""
    if len(cells) == 0 or min_points <= 1:
        return np.zeros(len(cells), dtype=bool)
    # a band of whole map rows (no per-point divmod): flat cell index minus the band's first cell
    w = geometry.cols
    r0 = int(cells.min()) // w
    h = int(cells.max()) // w - r0 + 1
    local = cells - r0 * w
    counts = np.bincount(local, minlength=h * w).astype(np.float32).reshape(h, w)
    support = cv2.filter2D(counts, -1, _BOX, borderType=cv2.BORDER_CONSTANT)
    return np.asarray(support.reshape(-1)[local] < min_points - 0.5, dtype=bool)


#: the least weight of a far hit (``range_weighted_hits``): far walls are still mapped
MIN_HIT_WEIGHT = 0.2


def range_weighted_hits(
    cells: NDArray[np.int64], x: NDArray[np.floating], y: NDArray[np.floating], pose: Pose, hit_range: float
) -> tuple[NDArray[np.int64], NDArray[np.float32]]:
    """The unique cells of a frame's obstacle points and each one's hit weight: ``(hit_range / r)^2``
    (at most 1, at least ``MIN_HIT_WEIGHT``) for the cell's nearest point at range ``r``. Far points
    carry depth noise growing as r^2 and a yaw error's offset growing as r, so a far view of a wall
    weighs less than a near one (``hit_range`` 0: every hit weighs 1)."""
    if len(cells) == 0:
        return np.empty(0, dtype=np.int64), np.empty(0, dtype=np.float32)
    if hit_range <= 0:
        unique = np.unique(cells)
        return unique, np.ones(len(unique), dtype=np.float32)
    # the nearest point per cell, over the span of the frame's cells (a frame's ~30k points fall in a few
    # hundred cells: one pass over the points, no sort)
    base = int(cells.min())
    local = np.asarray(cells - base, np.int64)
    xd, yd = np.asarray(x, np.float64), np.asarray(y, np.float64)
    nearest = nearest_range_per_cell(local, xd, yd, float(pose.x), float(pose.y), int(local.max()) + 1)
    hit = np.flatnonzero(nearest < np.inf)
    weights = np.clip((hit_range / np.maximum(nearest[hit], 1e-3)) ** 2, MIN_HIT_WEIGHT, 1.0)
    return hit + base, weights.astype(np.float32)
