"""Ray-casting RGB-D + instance renderer for :class:`conav.sim.scene.Scene`.

The default backend is Embree (via ``embreex``) on the CPU. Embree releases the GIL, so one frame is
split into row bands cast from a small thread pool. Depth is metric z-depth: rays are cast with
optical-frame directions of unit z, so the hit parameter ``t`` is the z-depth itself.
"""

from __future__ import annotations

import abc
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from conav.core.errors import InputError
from conav.core.geometry import camera_rotation, pixel_rays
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

    @abc.abstractmethod
    def cast(
        self, origins: NDArray[np.floating], directions: NDArray[np.floating]
    ) -> tuple[NDArray[np.float32], NDArray[np.int64]]:
        """First hits of rays: ``t`` (in units of ``|direction|``, inf on a miss) and face index (-1 on a
        miss)."""

    def close(self) -> None:  # noqa: B027 - optional hook
        """Release threads."""


#: faces with an edge longer than this (metres) are split before the BVH is built: huge floor and
#: ceiling triangles make every ray visit many BVH nodes
MAX_EDGE = 2.0


def split_large_faces(
    scene: Scene, max_edge: float
) -> tuple[NDArray[np.float32], NDArray[np.int32], NDArray[np.int64]]:
    """Vertices and faces with long edges split (each pass halves every edge of the long faces), and
    the original face of every output face."""
    v = scene.vertices.astype(np.float64)
    f = scene.faces.astype(np.int64)
    origin = np.arange(len(f), dtype=np.int64)
    verts = [v]
    n_verts = len(v)
    for _ in range(16):
        allv = np.concatenate(verts) if len(verts) > 1 else verts[0]
        tri = allv[f]
        edge = np.linalg.norm(tri[:, [1, 2, 0]] - tri, axis=2).max(axis=1)
        big = edge > max_edge
        if not big.any():
            break
        fb = f[big]
        tb = tri[big]
        mids = np.stack([(tb[:, 0] + tb[:, 1]), (tb[:, 1] + tb[:, 2]), (tb[:, 2] + tb[:, 0])], axis=1) / 2
        m = n_verts + np.arange(3 * len(fb)).reshape(-1, 3)
        verts.append(mids.reshape(-1, 3))
        n_verts += 3 * len(fb)
        a, b, c = fb[:, 0], fb[:, 1], fb[:, 2]
        ab, bc, ca = m[:, 0], m[:, 1], m[:, 2]
        children = np.stack(
            [
                np.stack([a, ab, ca], 1),
                np.stack([ab, b, bc], 1),
                np.stack([ca, bc, c], 1),
                np.stack([ab, bc, ca], 1),
            ],
            axis=1,
        ).reshape(-1, 3)
        f = np.concatenate([f[~big], children])
        origin = np.concatenate([origin[~big], np.repeat(origin[big], 4)])
    allv = np.concatenate(verts) if len(verts) > 1 else verts[0]
    return (
        np.ascontiguousarray(allv, dtype=np.float32),
        np.ascontiguousarray(f, dtype=np.int32),
        origin,
    )


def face_shading(scene: Scene) -> NDArray[np.float32]:
    """Per-face shaded colour (F, 3) float32 in [0, 255]: ambient + diffuse with a two-sided normal."""
    v = scene.vertices.astype(np.float64)
    f = scene.faces
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    norm = np.linalg.norm(n, axis=1)
    n = n / np.maximum(norm, 1e-12)[:, None]
    shade = AMBIENT + (1.0 - AMBIENT) * np.abs(n @ LIGHT_DIR)
    return (scene.face_color.astype(np.float64) * shade[:, None]).astype(np.float32)


class EmbreeRenderer(Renderer):
    """Embree CPU backend. ``threads`` row bands are cast concurrently."""

    def __init__(self, scene: Scene, threads: int = 2) -> None:
        from embreex import rtcore_scene
        from embreex.mesh_construction import TriangleMesh

        super().__init__(scene, threads)
        vertices, faces, self._prim_face = split_large_faces(scene, MAX_EDGE)
        self._scene = rtcore_scene.EmbreeScene()
        self._mesh = TriangleMesh(self._scene, vertices, faces)
        # lookup tables by embree primitive, with one extra entry at the end so that a miss (-1) maps
        # to it: packed RGBX colour, instance id, original face index
        color = np.zeros((len(faces) + 1, 4), np.uint8)
        color[:-1, :3] = np.clip(np.rint(face_shading(scene)), 0, 255).astype(np.uint8)[self._prim_face]
        self._color_lut = color.view(np.uint32).ravel()
        self._instance_lut = np.concatenate(
            [scene.face_instance.astype(np.int32)[self._prim_face], np.zeros(1, np.int32)]
        )
        self._face_lut = np.concatenate([self._prim_face.astype(np.int64), np.full(1, -1, np.int64)])
        self._pool = ThreadPoolExecutor(self.threads) if self.threads > 1 else None
        self._rays: dict[CameraIntrinsics, NDArray[np.float32]] = {}
        self._buffers: dict[CameraIntrinsics, NDArray[np.float32]] = {}
        # buffers are reused across frames; one frame at a time per renderer
        self._lock = threading.Lock()

    # ------------------------------------------------------------------ rays
    def _optical_rays(self, intrinsics: CameraIntrinsics) -> NDArray[np.float32]:
        rays = self._rays.get(intrinsics)
        if rays is None:
            rays = pixel_rays(intrinsics).astype(np.float32)
            self._rays[intrinsics] = rays
            self._buffers[intrinsics] = np.empty_like(rays)
        return rays

    def _run(
        self, origins: NDArray[np.float32], directions: NDArray[np.float32]
    ) -> tuple[NDArray[np.float32], NDArray[np.int32]]:
        out = self._scene.run(origins, directions, None, "INTERSECT", 1)
        return out["tfar"], out["primID"]

    def _bands(self, n: int) -> list[tuple[int, int]]:
        # a few more bands than threads, so that cheap (near floor) and expensive bands balance out
        k = 1 if self.threads == 1 else 4 * self.threads
        edges = np.linspace(0, n, k + 1).astype(int)
        return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:], strict=True) if b > a]

    # ---------------------------------------------------------------- render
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
        fz = self.scene.floor_z if floor_z is None else floor_z
        cam = np.array([pose.x, pose.y, fz + camera_height], dtype=np.float32)
        rot = camera_rotation(pose.yaw, pitch).T.astype(np.float32)
        h, w = intrinsics.height, intrinsics.width
        rgb = np.empty((h * w, 3), np.uint8)
        depth = np.empty(h * w, np.float32)
        instance = np.empty(h * w, np.int32)
        with self._lock:
            rays = self._optical_rays(intrinsics)
            dirs = self._buffers[intrinsics]
            origins = np.broadcast_to(cam, dirs.shape)

            def band(rows: tuple[int, int]) -> None:
                a, b = rows[0] * w, rows[1] * w
                np.matmul(rays[a:b], rot, out=dirs[a:b])
                t, prim = self._run(origins[a:b], dirs[a:b])
                # a miss has t = 1e37: beyond any max_depth, and (below) black
                d = depth[a:b]
                np.copyto(d, t)
                np.putmask(d, (t < min_depth) | (t > max_depth), np.float32(0.0))
                np.take(self._instance_lut, prim, out=instance[a:b])
                base = np.take(self._color_lut, prim).view(np.uint8).reshape(-1, 4)[:, :3]
                # brightness falloff with distance, in fixed point (/256)
                f = t * np.float32(FALLOFF)
                f += np.float32(1.0)
                np.divide(np.float32(256.0), f, out=f)
                shaded = base * f.astype(np.uint16)[:, None]
                shaded >>= 8
                rgb[a:b] = shaded

            bands = self._bands(h)
            if self._pool is None or len(bands) == 1:
                for rows in bands:
                    band(rows)
            else:
                for fut in [self._pool.submit(band, rows) for rows in bands]:
                    fut.result()
        return RenderResult(rgb.reshape(h, w, 3), depth.reshape(h, w), instance.reshape(h, w))

    # ------------------------------------------------------------------ cast
    def cast(
        self, origins: NDArray[np.floating], directions: NDArray[np.floating]
    ) -> tuple[NDArray[np.float32], NDArray[np.int64]]:
        o = np.ascontiguousarray(np.asarray(origins, dtype=np.float32).reshape(-1, 3))
        d = np.ascontiguousarray(np.asarray(directions, dtype=np.float32).reshape(-1, 3))
        if len(o) != len(d):
            raise InputError(f"renderer.cast: {len(o)} origins but {len(d)} directions")
        n = len(o)
        if n == 0:
            return np.zeros(0, np.float32), np.zeros(0, np.int64)
        t = np.empty(n, np.float32)
        prim = np.empty(n, np.int64)

        def chunk(span: tuple[int, int]) -> None:
            a, b = span
            tt, pp = self._run(o[a:b], d[a:b])
            t[a:b] = np.where(pp >= 0, tt, np.float32(np.inf))
            prim[a:b] = self._face_lut[pp]

        spans = self._bands(n) if n >= 4096 else [(0, n)]
        if self._pool is None or len(spans) == 1:
            for s in spans:
                chunk(s)
        else:
            for fut in [self._pool.submit(chunk, s) for s in spans]:
                fut.result()
        return t, prim

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None


BACKENDS = ("embree", "gl", "auto")


def make_renderer(scene: Scene, backend: str = "auto", threads: int = 2) -> Renderer:
    """Renderer of ``scene`` with the named backend: ``embree``, ``gl`` (OpenGL rasteriser, see
    :mod:`conav.sim.render_gl`) or ``auto`` (``gl`` when a headless GL context can be created in this
    process and the mesh is not too large for it, see ``render_gl.prefer_gl``; else ``embree``)."""
    if backend == "embree":
        return EmbreeRenderer(scene, threads=threads)
    if backend in ("gl", "auto"):
        from conav.sim import render_gl

        if backend == "gl" or render_gl.prefer_gl(scene):
            return render_gl.GLRenderer(scene, threads=threads)
        return EmbreeRenderer(scene, threads=threads)
    raise InputError(f"renderer: unknown backend {backend!r} (known: {', '.join(BACKENDS)})")
