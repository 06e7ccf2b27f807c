"""Fast depth back-projection for the mapping hot path.

Same maths as ``conav.core.geometry.backproject_depth`` (tests check they agree), but the per-pixel
rays are computed once per (intrinsics, stride) and rotated by the camera pitch once per pitch, so a
frame costs a handful of vector operations on its valid pixels only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TypeVar

import numpy as np
from numpy.typing import NDArray

from conav.core.geometry import camera_rotation, pixel_rays
from conav.core.types import CameraIntrinsics, Pose
from conav.mapping.point_kernels import back_project

G = TypeVar("G", bound=np.generic)


@dataclass
class ProjectedFrame:
    """World points of one frame's valid (depth > 0) sampled pixels.

    ``pixels`` are flat indices into the stride-sampled image (``img[::s, ::s].ravel()``), so per-pixel
    attributes (colour, masks) are gathered with the same index.
    """

    x: NDArray[np.float32]
    y: NDArray[np.float32]
    z: NDArray[np.float32]
    pixels: NDArray[np.intp]
    sampled_shape: tuple[int, int]


class FrameProjector:
    """Back-projects stride-sampled depth images of one camera model into world points."""

    def __init__(self, intrinsics: CameraIntrinsics, stride: int = 1) -> None:
        if stride < 1:
            raise ValueError("stride must be >= 1")
        self.intrinsics = intrinsics
        self.stride = stride
        self._rays = pixel_rays(intrinsics, stride)
        self._by_pitch: dict[float, NDArray[np.float32]] = {}
        vs = np.arange(0, intrinsics.height, stride)
        us = np.arange(0, intrinsics.width, stride)
        self.sampled_shape = (len(vs), len(us))
        #: full-image flat index of every sampled pixel
        self.full_index = (vs[:, None] * intrinsics.width + us[None, :]).ravel().astype(np.intp)

    def _directions(self, pitch: float) -> NDArray[np.float32]:
        """Ray directions for yaw 0 (world axes), shape (3, N), cached per pitch."""
        key = round(pitch, 9)
        dirs = self._by_pitch.get(key)
        if dirs is None:
            rot = camera_rotation(0.0, pitch)
            dirs = np.ascontiguousarray((self._rays @ rot.T).T.astype(np.float32))
            if len(self._by_pitch) > 16:
                self._by_pitch.clear()
            self._by_pitch[key] = dirs
        return dirs

    def sample(self, image: NDArray[G]) -> NDArray[G]:
        """The stride-sampled image, flattened over pixels (keeps trailing channel axes)."""
        s = self.stride
        sub = image[::s, ::s]
        return sub.reshape((-1,) + sub.shape[2:])

    def gather(self, image: NDArray[G], pixels: NDArray[np.intp]) -> NDArray[G]:
        """Values of a full-size image at sampled pixels ``pixels`` (as in ``ProjectedFrame.pixels``).

        Equal to ``sample(image)[pixels]`` but reads only those pixels.
        """
        flat = image.reshape((-1,) + image.shape[2:])
        idx = self.full_index[pixels]
        if flat.ndim == 2 and flat.dtype == np.uint8 and flat.flags.c_contiguous:
            # rows of bytes (colour) as one opaque item each: a 1D gather, much faster than per row
            items = flat.view(f"V{flat.shape[1]}").reshape(-1)
            return items[idx].view(np.uint8).reshape(len(idx), flat.shape[1])  # type: ignore[return-value]
        return flat[idx]

    def project(
        self,
        depth: NDArray[np.floating],
        pose: Pose,
        camera_height: float,
        camera_pitch: float,
        floor_z: float = 0.0,
        exclude: NDArray[np.bool_] | None = None,
        sampled: NDArray[np.floating] | None = None,
    ) -> ProjectedFrame:
        """World points of the valid sampled pixels (``exclude``: sampled pixels to leave out;
        ``sampled``: ``sample(depth)`` when the caller has it already)."""
        if depth.shape != (self.intrinsics.height, self.intrinsics.width):
            raise ValueError(
                f"depth image has shape {depth.shape}, the camera model "
                f"{(self.intrinsics.height, self.intrinsics.width)}"
            )
        d = depth.reshape(-1)[self.full_index] if sampled is None else sampled.reshape(-1)
        d = d.astype(np.float32, copy=False)
        valid = d > 0
        if exclude is not None:
            valid &= ~exclude.reshape(-1)
        pixels = np.flatnonzero(valid)
        dirs = self._directions(camera_pitch)
        c, s = np.float32(math.cos(pose.yaw)), np.float32(math.sin(pose.yaw))
        x, y, z = back_project(
            np.ascontiguousarray(d), pixels, dirs, c, s,
            np.float32(pose.x), np.float32(pose.y), np.float32(floor_z + camera_height),
        )  # fmt: skip
        return ProjectedFrame(x, y, z, pixels, self.sampled_shape)
