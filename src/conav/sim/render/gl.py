"""Rasterising RGB-D + instance renderer on OpenGL (``moderngl``, headless EGL; Mesa llvmpipe on CPU).

It produces the same frames as :class:`conav.sim.render.embree.EmbreeRenderer` up to triangle-edge ties:
pixel (u, v) is sampled at its centre, which is the ray through the integer pixel coordinates of
conav's convention. Depth is the camera-frame z written from a varying into an R32F attachment (not
the non-linear depth buffer), so it is exact at the pixel centre; instance ids go to an R32I
attachment; rgb is the per-face shaded colour times the same fixed-point distance falloff as Embree.
Textured faces are drawn by a second program that fetches the nearest texel of an integer texture at the
perspective-correct interpolated texture coordinates (the rule of :mod:`conav.sim.render.textures`), one draw
batch per texture.

The projection maps the optical frame (y down) straight to GL window coordinates, so GL's first
(bottom) row in memory is image row 0 and no flip is needed on readback. Faces are two-sided (no
back-face culling, as the ray caster); only whole floor-plan tiles of faces that lie outside the view
frustum are skipped. Generic ray casts (:meth:`GLRenderer.cast`, :meth:`GLRenderer.cast_colors`) go to an
Embree renderer built on first use.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import threading
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from conav.core.errors import InputError
from conav.core.geometry import camera_rotation
from conav.core.types import CameraIntrinsics, Pose
from conav.sim.render.base import (
    FALLOFF,
    PendingFrame,
    Renderer,
    RenderResult,
    face_shade_fixed,
    face_shading,
)
from conav.sim.render.embree import EmbreeRenderer
from conav.sim.render.gl_shaders import FLAT_FRAGMENT, FLAT_VERTEX, TEXTURED_FRAGMENT, TEXTURED_VERTEX
from conav.sim.scene import Scene

if TYPE_CHECKING:
    import moderngl

#: clip planes (metres); the valid depth range is applied per fragment, independently of these
NEAR = 0.02
FAR = 100.0
#: ``make_renderer(backend="auto")`` uses GL only up to this many faces: llvmpipe transforms and
#: sets up triangles on one thread, so per-frame cost grows with the visible faces, while Embree's
#: grows with the pixels (measured crossover: ~100k faces at 320x240, ~300k at 640x480)
AUTO_MAX_FACES = 150_000
#: side (metres) of the floor-plan tiles whose faces are drawn or skipped together (frustum culling)
CHUNK = 2.0


def _import_moderngl() -> Any:
    try:
        import moderngl
    except ImportError as exc:  # pragma: no cover - depends on the installation
        raise InputError(
            "renderer backend 'gl' needs the Python package 'moderngl' (pip install moderngl)"
        ) from exc
    return moderngl


@functools.cache
def _gl_flush_function() -> Any:
    """``glFlush`` of the GL dispatch library (moderngl has no flush of its own), or None without one."""
    for name in ("libOpenGL.so.0", "libGL.so.1"):
        with contextlib.suppress(OSError, AttributeError):
            return ctypes.CDLL(name).glFlush
    return None  # pragma: no cover - every Mesa installation has one of them


def _flush() -> None:
    """Hand the draws issued so far to the rasteriser threads now (the current context's ``glFlush``),
    so that a frame rasterises while the caller works; without it they start at the read-back."""
    gl_flush = _gl_flush_function()
    if gl_flush is not None:
        gl_flush()


def create_context() -> moderngl.Context:
    """A headless OpenGL >= 3.3 context (EGL). Raises InputError when none can be created."""
    mgl = _import_moderngl()
    try:
        return mgl.create_standalone_context(backend="egl", require=330)
    except Exception as exc:
        raise InputError(f"renderer backend 'gl': cannot create a headless EGL context ({exc})") from exc


def projection(intrinsics: CameraIntrinsics, near: float = NEAR, far: float = FAR) -> NDArray[np.float64]:
    """Optical frame -> clip space such that pixel (u, v) covers window coordinates [u, u+1) x [v, v+1)
    with its centre (u + 0.5, v + 0.5) on the ray through (u, v) of the pinhole model."""
    w, h = intrinsics.width, intrinsics.height
    p = np.zeros((4, 4))
    p[0, 0] = 2.0 * intrinsics.fx / w
    p[0, 2] = (2.0 * intrinsics.cx + 1.0) / w - 1.0
    p[1, 1] = 2.0 * intrinsics.fy / h
    p[1, 2] = (2.0 * intrinsics.cy + 1.0) / h - 1.0
    p[2, 2] = (far + near) / (far - near)
    p[2, 3] = -2.0 * far * near / (far - near)
    p[3, 2] = 1.0
    return p


def chunk_faces(
    tri: NDArray[np.float64], size: float = CHUNK
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]:
    """Group faces (F, 3, 3) by the floor-plan tile of their centroid: the face order that makes every
    tile contiguous, the first face of each tile and the tiles' bounding boxes (lo, hi)."""
    key = np.floor(tri.mean(axis=1)[:, :2] / size).astype(np.int64)
    _, tile = np.unique(key, axis=0, return_inverse=True)
    tile = tile.reshape(-1)
    order = np.argsort(tile, kind="stable")
    starts = np.concatenate([[0], np.cumsum(np.bincount(tile))[:-1]]).astype(np.int64)
    ordered = tri[order]
    lo = np.minimum.reduceat(ordered.min(axis=1), starts, axis=0)
    hi = np.maximum.reduceat(ordered.max(axis=1), starts, axis=0)
    return order.astype(np.int64), starts, lo, hi


def frustum_visible(
    lo: NDArray[np.float64],
    hi: NDArray[np.float64],
    cam: NDArray[np.float64],
    rot: NDArray[np.float64],
    intrinsics: CameraIntrinsics,
) -> NDArray[np.bool_]:
    """Conservative test of boxes (N, 3) against the view frustum of the image (with half a pixel of
    margin on every side) of a camera at ``cam`` with optical axes ``rot`` (columns)."""
    k = intrinsics
    a0, a1 = (-0.5 - k.cx) / k.fx, (k.width - 0.5 - k.cx) / k.fx
    b0, b1 = (-0.5 - k.cy) / k.fy, (k.height - 0.5 - k.cy) / k.fy
    # inward normals in the optical frame: x >= a0 z, x <= a1 z, y >= b0 z, y <= b1 z, z >= 0
    normals = np.array([[1.0, 0.0, -a0], [-1.0, 0.0, a1], [0.0, 1.0, -b0], [0.0, -1.0, b1], [0.0, 0.0, 1.0]])
    nw = normals @ rot.T
    corner = np.where(nw[None] > 0, hi[:, None], lo[:, None])  # the box corner farthest inside
    dist = np.einsum("npk,pk->np", corner - cam, nw)
    return np.asarray((dist >= -1e-3).all(axis=1))


class _Target:
    """Framebuffer of one image size: rgb (RGBA8UI), z-depth (R32F), instance (R32I), depth buffer."""

    def __init__(self, ctx: moderngl.Context, width: int, height: int) -> None:
        size = (width, height)
        self.rbs = [
            ctx.renderbuffer(size, 4, dtype="u1"),
            ctx.renderbuffer(size, 1, dtype="f4"),
            ctx.renderbuffer(size, 1, dtype="i4"),
        ]
        self.zbuf = ctx.depth_renderbuffer(size)
        self.fbo = ctx.framebuffer(color_attachments=self.rbs, depth_attachment=self.zbuf)

    def release(self) -> None:
        self.fbo.release()
        for rb in self.rbs:
            rb.release()
        self.zbuf.release()


class _Batch:
    """Faces drawn together (one program, one texture or none), grouped into floor-plan tiles."""

    vao: moderngl.VertexArray

    def __init__(
        self,
        texture: moderngl.Texture | None,
        first_face: int,
        tri: NDArray[np.float64],
        order: NDArray[np.int64],
    ) -> None:
        self.texture = texture
        local, starts, self.lo, self.hi = chunk_faces(tri)
        self.order = order[local]
        self.start = first_face + starts
        self.end = first_face + np.append(starts[1:], len(local))


class GLRenderer(Renderer):
    """OpenGL rasteriser with its own headless context; ``threads`` is used by :meth:`cast` only."""

    def __init__(self, scene: Scene, threads: int = 2) -> None:
        super().__init__(scene, threads)
        self._embree: EmbreeRenderer | None = None
        self._lock = threading.RLock()
        self._ctx = create_context()
        self._targets: dict[tuple[int, int], _Target] = {}
        self._closed = False
        self._in_flight: PendingFrame | None = None
        self._buffers: list[Any] = []
        self._batches: list[_Batch] = []
        with self._ctx:
            self._progs = [
                self._ctx.program(vertex_shader=FLAT_VERTEX, fragment_shader=FLAT_FRAGMENT),
                self._ctx.program(vertex_shader=TEXTURED_VERTEX, fragment_shader=TEXTURED_FRAGMENT),
            ]
            for prog in self._progs:
                self._uniform(prog, "falloff").value = float(np.float32(FALLOFF))
            self._uniform(self._progs[1], "tex").value = 0
            self._u = [
                {n: self._uniform(prog, n) for n in ("world_to_cam", "proj", "min_depth", "max_depth")}
                for prog in self._progs
            ]
            tri = scene.vertices.astype(np.float64)[scene.faces]
            tex_of = scene.face_texture if scene.face_texture is not None else np.full(len(tri), -1)
            plain = np.flatnonzero(tex_of < 0)
            if len(plain):
                batch = _Batch(None, 0, tri[plain], plain)
                # the buffer holds the faces in tile order
                vbo = self._ctx.buffer(self._vertex_data(scene, batch.order).tobytes())
                batch.vao = self._ctx.vertex_array(
                    self._progs[0], [(vbo, "3f4 1i4 1u4", "in_pos", "in_inst", "in_col")]
                )
                self._buffers += [vbo, batch.vao]
                self._batches.append(batch)
            if scene.textured:
                self._add_textured(scene, tri, tex_of)

    def _add_textured(self, scene: Scene, tri: NDArray[np.float64], tex_of: NDArray[np.integer]) -> None:
        """One VBO for all textured faces, one batch (and GL texture) per texture (context current)."""
        mgl = _import_moderngl()
        limit = int(self._ctx.info.get("GL_MAX_TEXTURE_SIZE", 16384))
        groups: list[tuple[int, NDArray[np.int64]]] = []
        ordered: list[NDArray[np.int64]] = []
        first = 0
        for k in np.unique(tex_of[tex_of >= 0]).tolist():
            img = scene.textures[int(k)]
            if max(img.shape[:2]) > limit:
                raise InputError(
                    f"renderer backend 'gl': texture {k} of {scene.scene_id} is "
                    f"{img.shape[1]}x{img.shape[0]}, over this GL's limit of {limit}; use the embree backend"
                )
            faces = np.flatnonzero(tex_of == k)
            groups.append((int(k), faces))
        vbo = self._ctx.buffer(reserve=max(1, sum(len(f) for _, f in groups) * 3 * 28))
        vao = self._ctx.vertex_array(
            self._progs[1], [(vbo, "3f4 1i4 2f4 1u4", "in_pos", "in_inst", "in_uv", "in_shade")]
        )
        self._buffers += [vbo, vao]
        for k, faces in groups:
            img = np.ascontiguousarray(scene.textures[k])
            texture = self._ctx.texture(
                (img.shape[1], img.shape[0]), 3, img.tobytes(), dtype="u1", alignment=1
            )
            texture.filter = (mgl.NEAREST, mgl.NEAREST)
            self._buffers.append(texture)
            batch = _Batch(texture, first, tri[faces], faces)
            batch.vao = vao
            ordered.append(batch.order)
            self._batches.append(batch)
            first += len(faces)
        vbo.write(self._textured_vertex_data(scene, np.concatenate(ordered)).tobytes())

    @staticmethod
    def _uniform(prog: moderngl.Program, name: str) -> moderngl.Uniform:
        u = prog[name]
        if not isinstance(u, _import_moderngl().Uniform):
            raise RuntimeError(f"GL program: {name!r} is not a uniform")
        return u

    @staticmethod
    def _vertex_data(scene: Scene, order: NDArray[np.int64]) -> NDArray[np.void]:
        """De-indexed mesh of the faces in ``order``: three vertices per face, each with the face's
        instance and packed colour."""
        rgb = np.clip(np.rint(face_shading(scene)), 0, 255).astype(np.uint32)
        packed = rgb[:, 0] | (rgb[:, 1] << 8) | (rgb[:, 2] << 16)
        dt = np.dtype([("pos", np.float32, 3), ("inst", np.int32), ("col", np.uint32)])
        data = np.empty((len(order), 3), dt)
        data["pos"] = scene.vertices.astype(np.float32)[scene.faces[order]]
        data["inst"] = scene.face_instance.astype(np.int32)[order, None]
        data["col"] = packed[order, None]
        return data.ravel()

    @staticmethod
    def _textured_vertex_data(scene: Scene, order: NDArray[np.int64]) -> NDArray[np.void]:
        """As :meth:`_vertex_data` for textured faces: corner texture coordinates and the face's
        fixed-point shade instead of a colour."""
        assert scene.face_uv is not None
        dt = np.dtype(
            [("pos", np.float32, 3), ("inst", np.int32), ("uv", np.float32, 2), ("shade", np.uint32)]
        )
        data = np.empty((len(order), 3), dt)
        data["pos"] = scene.vertices.astype(np.float32)[scene.faces[order]]
        data["inst"] = scene.face_instance.astype(np.int32)[order, None]
        data["uv"] = scene.face_uv[order]
        data["shade"] = face_shade_fixed(scene)[order, None]
        return data.ravel()

    def _target(self, intrinsics: CameraIntrinsics) -> _Target:
        key = (intrinsics.width, intrinsics.height)
        target = self._targets.get(key)
        if target is None:
            target = _Target(self._ctx, *key)
            self._targets[key] = target
        return target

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
        return self.begin(pose, camera_height, pitch, intrinsics, min_depth, max_depth, floor_z).result()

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
        """Issue the frame's draws and let llvmpipe's threads rasterise it while the caller goes on; its
        read-back waits for them. One frame is in flight at a time: a frame begun before the last one was
        taken reads that one back first (the same framebuffer is drawn into)."""
        fz = self.scene.floor_z if floor_z is None else floor_z
        cam = np.array([pose.x, pose.y, fz + camera_height])
        rot = camera_rotation(pose.yaw, pitch)
        rot_t = rot.T
        ranges = [
            self._draw_ranges(batch, frustum_visible(batch.lo, batch.hi, cam, rot, intrinsics))
            for batch in self._batches
        ]
        view = np.eye(4)
        view[:3, :3] = rot_t
        view[:3, 3] = -rot_t @ cam
        # GL uniforms are column-major
        view_bytes = view.T.astype(np.float32).tobytes()
        proj_bytes = projection(intrinsics).T.astype(np.float32).tobytes()
        with self._lock:
            if self._closed:
                raise InputError("renderer: render() after close()")
            if self._in_flight is not None:
                self._in_flight.result()
            with self._ctx:
                self._draw(intrinsics, view_bytes, proj_bytes, min_depth, max_depth, ranges)
                _flush()
            frame = PendingFrame(lambda: self._read_back(intrinsics))
            self._in_flight = frame
        return frame

    def _read_back(self, intrinsics: CameraIntrinsics) -> RenderResult:
        """The frame in the framebuffer of ``intrinsics`` (waits for its rasterisation)."""
        h, w = intrinsics.height, intrinsics.width
        rgb = np.empty((h, w, 3), np.uint8)
        depth = np.empty((h, w), np.float32)
        instance = np.empty((h, w), np.int32)
        with self._lock:
            if self._closed:
                raise InputError("renderer: a frame read back after close()")
            self._in_flight = None
            with self._ctx:
                fbo = self._target(intrinsics).fbo
                fbo.read_into(rgb, components=3, attachment=0, alignment=1, dtype="u1")
                fbo.read_into(depth, components=1, attachment=1, alignment=1, dtype="f4")
                fbo.read_into(instance, components=1, attachment=2, alignment=1, dtype="i4")
        return RenderResult(rgb, depth, instance)

    @staticmethod
    def _draw_ranges(batch: _Batch, visible: NDArray[np.bool_]) -> list[tuple[int, int]]:
        """(first vertex, vertex count) of the runs of consecutive visible tiles of ``batch``."""
        idx = np.flatnonzero(visible)
        if len(idx) == 0:
            return []
        breaks = np.flatnonzero(np.diff(idx) > 1)
        first = idx[np.concatenate([[0], breaks + 1])]
        last = idx[np.concatenate([breaks, [len(idx) - 1]])]
        starts = 3 * batch.start[first]
        ends = 3 * batch.end[last]
        return [(int(a), int(b - a)) for a, b in zip(starts, ends, strict=True)]

    def _draw(
        self,
        intrinsics: CameraIntrinsics,
        view_bytes: bytes,
        proj_bytes: bytes,
        min_depth: float,
        max_depth: float,
        ranges: list[list[tuple[int, int]]],
    ) -> None:
        """Draw into the framebuffer of ``intrinsics`` (context current, lock held)."""
        w, h = intrinsics.width, intrinsics.height
        target = self._target(intrinsics)
        fbo = target.fbo
        fbo.use()
        fbo.viewport = (0, 0, w, h)
        fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        self._ctx.enable_only(self._ctx.DEPTH_TEST)
        # the textured program is used only by textured scenes
        for u in self._u[: 2 if self.scene.textured else 1]:
            u["world_to_cam"].write(view_bytes)
            u["proj"].write(proj_bytes)
            u["min_depth"].value = float(np.float32(min_depth))
            u["max_depth"].value = float(np.float32(max_depth))
        for batch, runs in zip(self._batches, ranges, strict=True):
            if not runs:
                continue
            if batch.texture is not None:
                batch.texture.use(location=0)
            for first, count in runs:
                batch.vao.render(vertices=count, first=first)

    def _caster(self) -> EmbreeRenderer:
        with self._lock:
            if self._embree is None:
                self._embree = EmbreeRenderer(self.scene, threads=self.threads)
            return self._embree

    def cast(
        self, origins: NDArray[np.floating], directions: NDArray[np.floating]
    ) -> tuple[NDArray[np.float32], NDArray[np.int64]]:
        return self._caster().cast(origins, directions)

    def cast_colors(
        self, origins: NDArray[np.floating], directions: NDArray[np.floating]
    ) -> tuple[NDArray[np.float32], NDArray[np.int64], NDArray[np.uint8]]:
        return self._caster().cast_colors(origins, directions)

    def close(self) -> None:
        with self._lock:
            if self._embree is not None:
                self._embree.close()
                self._embree = None
            if not self._closed:
                with self._ctx:
                    for target in self._targets.values():
                        target.release()
                    self._targets.clear()
                    for obj in reversed(self._buffers):
                        obj.release()
                    self._buffers.clear()
                    self._batches.clear()
                    for prog in self._progs:
                        prog.release()
                self._closed = True
                self._ctx.release()

    def __del__(self) -> None:
        # an unclosed renderer would otherwise keep its context and framebuffers alive
        if getattr(self, "_closed", True) is False:
            with contextlib.suppress(Exception):
                self.close()


_GL_AVAILABLE: bool | None = None
_PROBE_LOCK = threading.Lock()


def prefer_gl(scene: Scene) -> bool:
    """Whether ``make_renderer(backend="auto")`` should rasterise ``scene`` with GL."""
    return len(scene.faces) <= AUTO_MAX_FACES and gl_available()


def gl_available() -> bool:
    """Whether a headless GL context can be created in this process (probed once, then cached)."""
    global _GL_AVAILABLE
    with _PROBE_LOCK:
        if _GL_AVAILABLE is None:
            try:
                ctx = create_context()
            except InputError:
                _GL_AVAILABLE = False
            else:
                ctx.release()
                _GL_AVAILABLE = True
        return _GL_AVAILABLE
