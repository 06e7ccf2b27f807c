"""Episode videos: the top view next to each robot's RGB view (as the paper's Fig. 3), as MP4 or GIF.

Frames are streamed to the encoder as they arrive (MP4 through imageio-ffmpeg, into the final file or
a temporary one), so memory stays flat over long episodes. Without ffmpeg, frames are kept as
palette images (one byte per pixel) and written as a GIF at the end.
"""

from __future__ import annotations

import shutil
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import cv2
import imageio.v2 as imageio
import numpy as np
from numpy.typing import NDArray
from PIL import Image

from conav.core.errors import InputError
from conav.viz.draw import Color, draw_label, robot_colors

BACKGROUND: Color = (15, 15, 15)
VIDEO_SUFFIXES = (".mp4", ".gif")


def save_image(img: NDArray[np.uint8], path: Path | str) -> Path:
    """Write an RGB (or grey) uint8 image as PNG (or whatever the suffix says); creates parent folders."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(np.ascontiguousarray(img)).save(p)
    return p


def ffmpeg_available() -> bool:
    try:
        import imageio_ffmpeg

        return Path(imageio_ffmpeg.get_ffmpeg_exe()).exists()
    except Exception:  # noqa: BLE001 - any failure to find the binary means "no ffmpeg"
        return False


def _resize_to_height(img: NDArray[np.uint8], height: int) -> NDArray[np.uint8]:
    h, w = img.shape[:2]
    if h == height:
        return img
    return _resize(img, max(1, int(round(w * height / h))), height)


def _as_rgb(img: NDArray[Any]) -> NDArray[np.uint8]:
    a = np.asarray(img)
    if a.ndim == 2:
        a = np.repeat(a[:, :, None], 3, axis=2)
    if a.shape[2] == 4:
        a = a[:, :, :3]
    return np.ascontiguousarray(a, dtype=np.uint8)


def robot_tile(
    rgb: NDArray[np.uint8], height: int, color: Color, label: str, border: int = 3
) -> NDArray[np.uint8]:
    """A robot's RGB view scaled to ``height`` (border included) with a coloured border and its label."""
    inner = _resize_to_height(_as_rgb(rgb), max(height - 2 * border, 1))
    tile = np.empty((inner.shape[0] + 2 * border, inner.shape[1] + 2 * border, 3), dtype=np.uint8)
    tile[...] = color
    tile[border:-border, border:-border] = inner
    draw_label(tile, label, (border + 2, border + 2), color, 0.5)
    return tile


def compose_frame(
    topview: NDArray[np.uint8],
    robot_rgbs: Sequence[NDArray[np.uint8]],
    colors: Sequence[Color] | None = None,
    layout: str = "side",
) -> NDArray[np.uint8]:
    """One video frame: the top view and the robots' views, each view labelled R<i> in the robot's colour.

    ``side``: the views in columns of at most two to the right of the top view, as tall as it together.
    ``top``: the views in a row above the top view (the paper's Fig. 3), as wide as it together.
    """
    top = _as_rgb(topview)
    n = len(robot_rgbs)
    cols = list(colors) if colors is not None else robot_colors(n)
    if n == 0:
        return top
    if layout == "side":
        per_col = 1 if n == 1 else 2
        tile_h = top.shape[0] // per_col
        tiles = [robot_tile(rgb, tile_h, cols[i % len(cols)], f"R{i}") for i, rgb in enumerate(robot_rgbs)]
        columns = []
        for k in range(0, n, per_col):
            group = tiles[k : k + per_col]
            w = max(t.shape[1] for t in group)
            col = np.empty((top.shape[0], w, 3), dtype=np.uint8)
            col[...] = BACKGROUND
            y = 0
            for t in group:
                col[y : y + t.shape[0], : t.shape[1]] = t
                y += t.shape[0]
            columns.append(col)
        return np.concatenate([top, *columns], axis=1)
    if layout == "top":
        aspects = [r.shape[1] / r.shape[0] for r in robot_rgbs]
        tile_h = max(int(top.shape[1] / max(sum(aspects), 1e-6)), 8)
        tiles = [robot_tile(rgb, tile_h, cols[i % len(cols)], f"R{i}") for i, rgb in enumerate(robot_rgbs)]
        row = np.concatenate(tiles, axis=1)
        w = max(row.shape[1], top.shape[1])
        out = np.empty((row.shape[0] + top.shape[0], w, 3), dtype=np.uint8)
        out[...] = BACKGROUND
        out[: row.shape[0], : row.shape[1]] = row
        x0 = (w - top.shape[1]) // 2
        out[row.shape[0] :, x0 : x0 + top.shape[1]] = top
        return out
    raise ValueError(f"unknown layout {layout!r}; expected 'side' or 'top'")


def fit_frame(img: NDArray[np.uint8], width: int, height: int) -> NDArray[np.uint8]:
    """``img`` scaled to fit (width, height) keeping its aspect, centred on a dark canvas of that size."""
    h, w = img.shape[:2]
    if (w, h) == (width, height):
        return img
    s = min(width / w, height / h)
    nw, nh = max(1, min(width, int(round(w * s)))), max(1, min(height, int(round(h * s))))
    if (nw, nh) != (w, h):
        img = _resize(img, nw, nh)
    out = np.empty((height, width, 3), dtype=np.uint8)
    out[...] = BACKGROUND
    y0, x0 = (height - nh) // 2, (width - nw) // 2
    out[y0 : y0 + nh, x0 : x0 + nw] = img
    return out


def _resize(img: NDArray[np.uint8], width: int, height: int) -> NDArray[np.uint8]:
    """Area averaging for strong reductions (no aliasing), bilinear otherwise (much faster)."""
    strong = width < img.shape[1] / 2
    interp = cv2.INTER_AREA if strong else cv2.INTER_LINEAR
    return np.asarray(cv2.resize(img, (width, height), interpolation=interp), dtype=np.uint8)


def _even_size(w: int, h: int, scale: float) -> tuple[int, int]:
    """Frame size (width, height) for a frame (w, h) scaled by ``scale``, rounded up to even numbers."""
    return max(2, -(-int(round(w * scale)) // 2) * 2), max(2, -(-int(round(h * scale)) // 2) * 2)


def _check_suffix(path: Path) -> str:
    suffix = path.suffix.lower()
    if suffix not in VIDEO_SUFFIXES:
        raise InputError(f"video path {path}: unsupported suffix {path.suffix!r}; use .mp4 or .gif")
    return suffix


class _GifFrames:
    """Palette frames kept in memory (1 byte per pixel) until the GIF is written."""

    def __init__(self) -> None:
        self.frames: list[Image.Image] = []

    def append(self, frame: NDArray[np.uint8]) -> None:
        self.frames.append(Image.fromarray(frame).quantize(colors=256, method=Image.Quantize.FASTOCTREE))

    def write(self, path: Path, fps: float) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        first, rest = self.frames[0], self.frames[1:]
        duration = max(int(round(1000.0 / fps)), 20)
        first.save(path, save_all=True, append_images=rest, duration=duration, loop=0, optimize=False)


class EpisodeRecorder:
    """Collects composed frames of an episode and writes them as MP4 or GIF.

    With ``path`` known up front, MP4 frames go straight into that file; otherwise into a temporary
    MP4 that :meth:`save` moves (or converts to GIF). The first frame fixes the frame size (at most
    ``max_width`` wide, even dimensions); later frames of another size are fitted into it, so keep the
    top view's crop fixed (see ``topview.crop_box_for_world_bounds``) for a steady picture.
    """

    def __init__(
        self,
        path: Path | str | None = None,
        fps: float = 10.0,
        max_width: int = 1280,
        gif_max_width: int = 800,
        colors: Sequence[Color] | None = None,
        layout: str = "side",
    ) -> None:
        self.path = Path(path) if path is not None else None
        if self.path is not None:
            _check_suffix(self.path)
        self.fps = float(fps)
        self.max_width = int(max_width)
        self.gif_max_width = int(gif_max_width)
        self.colors = list(colors) if colors is not None else None
        self.layout = layout
        self.frame_count = 0
        self._size: tuple[int, int] | None = None  # (width, height)
        self._writer: Any = None
        self._stream_path: Path | None = None
        self._tmpdir: tempfile.TemporaryDirectory[str] | None = None
        self._gif: _GifFrames | None = None
        self._closed = False

    # -- frames -----------------------------------------------------------------------------------
    def add_frame(self, topview_img: NDArray[np.uint8], robot_rgbs: Sequence[NDArray[np.uint8]] = ()) -> None:
        """Compose the top view with the robots' RGB views and append the frame."""
        if self._closed:
            raise RuntimeError("EpisodeRecorder.add_frame after save()")
        frame = compose_frame(topview_img, robot_rgbs, self.colors, self.layout)
        if self._size is None:
            self._start(frame)
        assert self._size is not None
        frame = fit_frame(frame, *self._size)
        if self._gif is not None:
            self._gif.append(frame)
        else:
            self._writer.append_data(frame)
        self.frame_count += 1

    def _start(self, frame: NDArray[np.uint8]) -> None:
        want_gif = self.path is not None and self.path.suffix.lower() == ".gif"
        limit = self.gif_max_width if want_gif else self.max_width
        h, w = frame.shape[:2]
        s = min(1.0, limit / w)
        self._size = _even_size(w, h, s)
        if not want_gif and ffmpeg_available():
            if self.path is not None:
                self._stream_path = self.path
            else:
                self._tmpdir = tempfile.TemporaryDirectory(prefix="conav_video_")
                self._stream_path = Path(self._tmpdir.name) / "episode.mp4"
            try:
                self._stream_path.parent.mkdir(parents=True, exist_ok=True)
                self._writer = _open_mp4(self._stream_path, self.fps)
                return
            except Exception:  # noqa: BLE001 - an unusable ffmpeg falls back to GIF
                self._writer = None
        if w * s > self.gif_max_width:  # GIF frames stay small: they are all held in memory
            self._size = _even_size(w, h, self.gif_max_width / w)
        self._gif = _GifFrames()

    # -- output -----------------------------------------------------------------------------------
    def save(self, path: Path | str | None = None) -> Path:
        """Finish the video at ``path`` (default: the constructor's path) and return the path written.

        An .mp4 request becomes a .gif next to it when ffmpeg is unavailable.
        """
        target = Path(path) if path is not None else self.path
        if target is None:
            raise ValueError("EpisodeRecorder.save needs a path (none was given to the constructor)")
        suffix = _check_suffix(target)
        if self.frame_count == 0:
            raise ValueError("EpisodeRecorder.save: no frames were added")
        if self._closed:
            raise RuntimeError("EpisodeRecorder.save called twice")
        self._closed = True
        target.parent.mkdir(parents=True, exist_ok=True)
        try:
            if self._gif is not None:
                out = target if suffix == ".gif" else target.with_suffix(".gif")
                self._gif.write(out, self.fps)
                self._gif = None
                return out
            self._writer.close()
            self._writer = None
            assert self._stream_path is not None
            if suffix == ".mp4":
                if self._stream_path.resolve() != target.resolve():
                    shutil.move(str(self._stream_path), str(target))
                return target
            gif = _GifFrames()
            reader: Any = imageio.get_reader(self._stream_path, format="FFMPEG")
            with reader:
                for frame in reader:
                    gif.append(fit_frame(np.asarray(frame, dtype=np.uint8), *self._gif_size()))
            gif.write(target, self.fps)
            return target
        finally:
            self._cleanup()

    def _gif_size(self) -> tuple[int, int]:
        assert self._size is not None
        w, h = self._size
        return _even_size(w, h, min(1.0, self.gif_max_width / w))

    def close(self) -> None:
        """Drop everything without writing (e.g. after an error)."""
        if self._writer is not None:
            self._writer.close()
            self._writer = None
        self._gif = None
        self._closed = True
        self._cleanup()

    def _cleanup(self) -> None:
        if self._tmpdir is not None:
            self._tmpdir.cleanup()
            self._tmpdir = None

    def __enter__(self) -> EpisodeRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        if not self._closed:
            self.close()


def _open_mp4(path: Path, fps: float) -> Any:
    return imageio.get_writer(
        path,
        format="FFMPEG",
        mode="I",
        fps=fps,
        codec="libx264",
        pixelformat="yuv420p",
        macro_block_size=1,
        ffmpeg_log_level="error",
        quality=7,
        output_params=["-preset", "veryfast"],
    )
