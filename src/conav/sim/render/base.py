"""What every renderer backend shares: the frame type, the renderer interface and the shading rule.

Shading (both backends, bit for bit where they hit the same surface point): a face's base colour is its
``face_color``, or for a textured face the texel at the hit's texture coordinates (nearest texel, wrapping;
see :mod:`conav.sim.render.textures`), times a per-face fixed-point shade (ambient + two-sided diffuse under a
fixed light), times a fixed-point brightness falloff with z-depth.
"""

from __future__ import annotations

import abc
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from conav.core.errors import InputError
from conav.core.types import CameraIntrinsics, Pose
from conav.sim.scene import Scene

#: fixed light direction used for shading (world frame, z up); unit length
LIGHT_DIR: NDArray[np.float64] = np.array([0.35, 0.55, 0.76]) / np.linalg.norm([0.35, 0.55, 0.76])
AMBIENT = 0.35
#: brightness factor 1 / (1 + FALLOFF * depth): mild darkening with distance
FALLOFF = 0.06


@dataclass
class RenderResult:
    """One camera frame: rgb (H, W, 3) uint8, z-depth (H, W) float32 metres (0 = invalid), instance ids
    (H, W) int32 (0 where nothing was hit)."""

    rgb: NDArray[np.uint8]
    depth: NDArray[np.float32]
    instance: NDArray[np.int32]


class PendingFrame:
    """A frame that a renderer has begun: :meth:`result` waits for it and returns it (the same frame every
    call)."""

    def __init__(self, finish: Callable[[], RenderResult]) -> None:
        self._finish: Callable[[], RenderResult] | None = finish
        self._frame: RenderResult | None = None

    def result(self) -> RenderResult:
        if self._frame is None:
            assert self._finish is not None
            finish, self._finish = self._finish, None
            self._frame = finish()
        return self._frame


class Renderer(abc.ABC):
    """Renders camera frames of one scene and casts arbitrary rays against it."""

    def __init__(self, scene: Scene, threads: int = 2) -> None:
        scene.validate(scene.scene_id)
        if threads < 1:
            raise InputError(f"renderer: threads must be >= 1, got {threads}")
        self.scene = scene
        self.threads = int(threads)

    @abc.abstractmethod
    def render(
        self,
        pose: Pose,
        camera_height: float,
        pitch: float,
        intrinsics: CameraIntrinsics,
        min_depth: float = 0.5,
        max_depth: float = 5.0,
        floor_z: float | None = None,
    ) -> RenderResult:
        """Frame of a camera at (pose.x, pose.y, floor_z + camera_height) looking along pose.yaw, pitch."""

    def begin(
        self,
        pose: Pose,
        camera_height: float,
        pitch: float,
        intrinsics: CameraIntrinsics,
        min_depth: float = 0.5,
        max_depth: float = 5.0,
        floor_z: float | None = None,
    ) -> PendingFrame:
        """Start the frame of :meth:`render` and return it pending, so that the caller can work while it
        is made (a backend that renders in the background overrides this; here it is made at once)."""
        frame = self.render(pose, camera_height, pitch, intrinsics, min_depth, max_depth, floor_z)
        return PendingFrame(lambda: frame)

    @abc.abstractmethod
    def cast(
        self, origins: NDArray[np.floating], directions: NDArray[np.floating]
    ) -> tuple[NDArray[np.float32], NDArray[np.int64]]:
        """First hits of rays: ``t`` (in units of ``|direction|``, inf on a miss) and face index (-1 on a
        miss)."""

    def cast_colors(
        self, origins: NDArray[np.floating], directions: NDArray[np.floating]
    ) -> tuple[NDArray[np.float32], NDArray[np.int64], NDArray[np.uint8]]:
        """As :meth:`cast`, plus the unshaded surface colour (N, 3) at each hit: the texel of a textured
        face, else the face colour (black on a miss). This default knows face colours only; the
        backends sample textures."""
        t, face = self.cast(origins, directions)
        rgb = np.zeros((len(face), 3), np.uint8)
        hit = face >= 0
        rgb[hit] = self.scene.face_color[face[hit]]
        return t, face, rgb

    def close(self) -> None:  # noqa: B027 - optional hook
        """Release threads."""


def face_shade(scene: Scene) -> NDArray[np.float64]:
    """Per-face shade factor (F,) in [AMBIENT, 1]: ambient + diffuse with a two-sided normal."""
    v = scene.vertices.astype(np.float64)
    f = scene.faces
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    norm = np.linalg.norm(n, axis=1)
    n = n / np.maximum(norm, 1e-12)[:, None]
    return np.asarray(AMBIENT + (1.0 - AMBIENT) * np.abs(n @ LIGHT_DIR))


def face_shading(scene: Scene) -> NDArray[np.float32]:
    """Per-face shaded colour (F, 3) float32 in [0, 255] of the plain face colours."""
    return (scene.face_color.astype(np.float64) * face_shade(scene)[:, None]).astype(np.float32)


def face_shade_fixed(scene: Scene) -> NDArray[np.uint32]:
    """Per-face shade in fixed point (/256), applied to texels as ``(texel * shade) >> 8``."""
    return np.clip(np.rint(face_shade(scene) * 256.0), 0, 256).astype(np.uint32)
