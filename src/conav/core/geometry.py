"""Frame helpers: camera rays and back-projection, and the 2D map frame (cells indexed (row, col)).

Map frame: ``col = floor((x - origin_x) / resolution)``, ``row = floor((y - origin_y) / resolution)``,
so row 0 is the southern-most row (smallest y). Images meant for humans are drawn north-up by flipping
rows (``np.flipud``) at drawing time only; every array in conav is indexed in this frame.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from conav.core.types import CameraIntrinsics, Pose


def camera_rotation(yaw: float, pitch: float) -> NDArray[np.float64]:
    """Rotation whose columns are the camera's optical axes (x right, y down, z forward) in world (z up).

    ``pitch`` > 0 looks up.
    """
    cy, sy = math.cos(yaw), math.sin(yaw)
    cp, sp = math.cos(pitch), math.sin(pitch)
    forward = np.array([cy * cp, sy * cp, sp])
    right = np.array([sy, -cy, 0.0])
    down = np.cross(forward, right)
    return np.stack([right, down, forward], axis=1)


def camera_position(pose: Pose, camera_height: float, floor_z: float = 0.0) -> NDArray[np.float64]:
    return np.array([pose.x, pose.y, floor_z + camera_height])


@functools.lru_cache(maxsize=16)
def pixel_rays(intrinsics: CameraIntrinsics, stride: int = 1) -> NDArray[np.float64]:
    """Unit-z ray directions in the optical frame for every pixel (row-major), shape (H*W, 3).

    Each ray has z = 1, so ``depth * ray`` is the camera-frame point for z-depth ``depth``. The array
    is cached per (intrinsics, stride) and read-only.
    """
    us = np.arange(0, intrinsics.width, stride, dtype=np.float64)
    vs = np.arange(0, intrinsics.height, stride, dtype=np.float64)
    uu, vv = np.meshgrid(us, vs)
    x = (uu - intrinsics.cx) / intrinsics.fx
    y = (vv - intrinsics.cy) / intrinsics.fy
    rays = np.stack([x.ravel(), y.ravel(), np.ones(x.size)], axis=1)
    rays.flags.writeable = False
    return rays


def backproject_depth(
    depth: NDArray[np.floating],
    intrinsics: CameraIntrinsics,
    pose: Pose,
    camera_height: float,
    camera_pitch: float,
    floor_z: float = 0.0,
    stride: int = 1,
) -> tuple[NDArray[np.float32], NDArray[np.bool_]]:
    """World points (N, 3) of every pixel sampled with ``stride``, and the mask of valid depth (> 0).

    Points of invalid pixels are returned too (as the camera centre) so that callers can index
    per-pixel attributes with the same flat index; use the mask to drop them.
    """
    d = np.asarray(depth[::stride, ::stride], dtype=np.float64).ravel()
    rays = pixel_rays(intrinsics, stride)
    rot = camera_rotation(pose.yaw, camera_pitch)
    cam = camera_position(pose, camera_height, floor_z)
    pts = (rays * d[:, None]) @ rot.T + cam
    return pts.astype(np.float32), d > 0


@dataclass(frozen=True)
class MapGeometry:
    """A square-celled 2D grid in the world frame: ``shape`` = (rows, cols), lower-left corner at origin."""

    origin_x: float
    origin_y: float
    resolution: float
    rows: int
    cols: int

    @classmethod
    def centred(cls, centre_x: float, centre_y: float, size_m: float, resolution: float) -> MapGeometry:
        n = int(round(size_m / resolution))
        half = n * resolution / 2.0
        return cls(centre_x - half, centre_y - half, resolution, n, n)

    @property
    def shape(self) -> tuple[int, int]:
        return (self.rows, self.cols)

    def world_to_cell(self, x: ArrayLike, y: ArrayLike) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        return world_to_cell(x, y, self)

    def cell_to_world(
        self, rows: ArrayLike, cols: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        return cell_to_world(rows, cols, self)

    def inside(self, rows: ArrayLike, cols: ArrayLike) -> NDArray[np.bool_]:
        r = np.asarray(rows)
        c = np.asarray(cols)
        return (r >= 0) & (r < self.rows) & (c >= 0) & (c < self.cols)

    def pose_cell(self, pose: Pose) -> tuple[int, int]:
        r, c = world_to_cell(pose.x, pose.y, self)
        return int(np.clip(r, 0, self.rows - 1)), int(np.clip(c, 0, self.cols - 1))


def world_to_cell(
    x: ArrayLike, y: ArrayLike, geometry: MapGeometry
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """(row, col) of the cells containing world points (x, y); may lie outside the grid."""
    col = np.floor((np.asarray(x, dtype=np.float64) - geometry.origin_x) / geometry.resolution)
    row = np.floor((np.asarray(y, dtype=np.float64) - geometry.origin_y) / geometry.resolution)
    return row.astype(np.int64), col.astype(np.int64)


def cell_to_world(
    rows: ArrayLike, cols: ArrayLike, geometry: MapGeometry
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """World (x, y) of cell centres."""
    x = geometry.origin_x + (np.asarray(cols, dtype=np.float64) + 0.5) * geometry.resolution
    y = geometry.origin_y + (np.asarray(rows, dtype=np.float64) + 0.5) * geometry.resolution
    return x, y


def fit_span(a: int, b: int, min_len: int, n: int) -> tuple[int, int]:
    """Widen the index range [a, b) symmetrically to at least ``min_len`` and shift/clip it into [0, n)
    (crop windows of map images)."""
    if b - a < min_len:
        extra = min_len - (b - a)
        a -= extra // 2
        b += extra - extra // 2
    if a < 0:
        b, a = b - a, 0
    if b > n:
        a, b = max(a - (b - n), 0), n
    return a, b


def wrap_angle(a: float) -> float:
    """Wrap an angle to (-pi, pi]."""
    w = math.atan2(math.sin(a), math.cos(a))
    return math.pi if w == -math.pi else w
