"""Small cv2 drawing primitives for RGB uint8 images (Hershey fonts only, no font files).

All colours are RGB tuples; images are (H, W, 3) uint8 in RGB order (cv2 does not care about the order
of channels when drawing). Map images are drawn *north-up*: image x grows with map col (world x) and
image y grows as map row (world y) decreases, see :class:`MapView`.
"""

from __future__ import annotations

import colorsys
import math
from dataclasses import dataclass
from typing import TypeVar

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from conav.core.geometry import MapGeometry

Color = tuple[int, int, int]
_T = TypeVar("_T", bound=np.generic)

#: First robot colours: red and blue as the paper's Fig. 3 (Agent 0 red, Agent 1 blue), then others
#: chosen to stay apart from each other and from the map's greys and the frontier highlight.
_BASE_COLORS: tuple[Color, ...] = (
    (230, 40, 40),
    (40, 90, 240),
    (40, 180, 60),
    (250, 150, 0),
    (170, 60, 220),
    (0, 200, 200),
    (240, 90, 190),
    (150, 100, 40),
)

FONT = cv2.FONT_HERSHEY_SIMPLEX


def robot_colors(n: int) -> list[Color]:
    """``n`` distinct RGB colours, deterministic; the first 8 are a fixed palette, then golden-ratio hues."""
    out = list(_BASE_COLORS[: max(n, 0)])
    k = 0
    while len(out) < n:
        h = (0.11 + k * 0.618033988749895) % 1.0
        v = 0.95 if (k // 3) % 2 == 0 else 0.7
        r, g, b = colorsys.hsv_to_rgb(h, 0.85, v)
        out.append((int(r * 255), int(g * 255), int(b * 255)))
        k += 1
    return out


def text_size(text: str, scale: float, thickness: int | None = None) -> tuple[int, int, int]:
    """(width, height, baseline) in pixels of ``text`` drawn by :func:`draw_label`."""
    t = thickness if thickness is not None else _thickness(scale)
    (w, h), base = cv2.getTextSize(text, FONT, scale, t)
    return w, h, base


def _thickness(scale: float) -> int:
    return max(1, int(round(scale * 2.0)))


def draw_label(
    img: NDArray[np.uint8],
    text: str,
    org: tuple[int, int],
    color: Color = (255, 255, 255),
    scale: float = 0.5,
    bg: bool = True,
    bg_color: Color = (20, 20, 20),
    pad: int = 2,
) -> tuple[int, int, int, int]:
    """Draw ``text`` with its box's top-left corner at ``org`` = (x, y); returns the box (x0, y0, x1, y1).

    With ``bg`` a dark box is filled behind the text so it reads on any background. The box is
    shifted to stay inside the image where possible.
    """
    t = _thickness(scale)
    w, h, base = text_size(text, scale, t)
    bw, bh = w + 2 * pad, h + base + 2 * pad
    x0 = int(min(max(org[0], 0), max(img.shape[1] - bw, 0)))
    y0 = int(min(max(org[1], 0), max(img.shape[0] - bh, 0)))
    if bg:
        cv2.rectangle(img, (x0, y0), (x0 + bw - 1, y0 + bh - 1), bg_color, thickness=-1)
    cv2.putText(img, text, (x0 + pad, y0 + pad + h), FONT, scale, color, t, cv2.LINE_AA)
    return x0, y0, x0 + bw, y0 + bh


def draw_robot(
    img: NDArray[np.uint8],
    center_px: tuple[float, float],
    yaw_image_angle: float,
    color: Color,
    label: str | None = None,
    radius_px: int = 6,
    label_scale: float = 0.4,
) -> None:
    """A filled circle with a white rim, a heading tick and an optional label (e.g. "R0") behind it.

    ``yaw_image_angle`` is counter-clockwise from the image's +x axis as seen on screen; in a north-up
    map image that is the robot's world yaw.
    """
    cx, cy = float(center_px[0]), float(center_px[1])
    c = (int(round(cx)), int(round(cy)))
    r = max(int(radius_px), 2)
    tip = (
        int(round(cx + 2.2 * r * math.cos(yaw_image_angle))),
        int(round(cy - 2.2 * r * math.sin(yaw_image_angle))),
    )
    tw = max(2, r // 2)
    cv2.line(img, c, tip, (255, 255, 255), thickness=tw + 2, lineType=cv2.LINE_AA)
    cv2.line(img, c, tip, color, thickness=tw, lineType=cv2.LINE_AA)
    cv2.circle(img, c, r + 1, (255, 255, 255), thickness=-1, lineType=cv2.LINE_AA)
    cv2.circle(img, c, r, color, thickness=-1, lineType=cv2.LINE_AA)
    if label:
        # Opposite the heading tick, so the label never hides it.
        w, h, base = text_size(label, label_scale)
        lx = cx - (2.0 * r + w / 2 + 2) * math.cos(yaw_image_angle)
        ly = cy + (2.0 * r + h / 2 + 2) * math.sin(yaw_image_angle)
        org = (int(round(lx - w / 2 - 2)), int(round(ly - (h + base) / 2 - 2)))
        draw_label(img, label, org, color, label_scale)


def draw_marker_x(
    img: NDArray[np.uint8], center_px: tuple[float, float], color: Color, size_px: int = 5, thickness: int = 2
) -> None:
    """An X-shaped marker (used for goals)."""
    x, y = int(round(center_px[0])), int(round(center_px[1]))
    s = int(size_px)
    cv2.line(img, (x - s, y - s), (x + s, y + s), color, thickness, cv2.LINE_AA)
    cv2.line(img, (x - s, y + s), (x + s, y - s), color, thickness, cv2.LINE_AA)


def draw_dashed_line(
    img: NDArray[np.uint8],
    a: tuple[float, float],
    b: tuple[float, float],
    color: Color,
    thickness: int = 1,
    dash_px: int = 8,
) -> None:
    """A dashed line from ``a`` to ``b`` (dashes and gaps of ``dash_px``), e.g. a robot's assigned goal."""
    ax, ay, bx, by = float(a[0]), float(a[1]), float(b[0]), float(b[1])
    length = math.hypot(bx - ax, by - ay)
    n = max(1, int(length // (2 * dash_px)) + 1)
    t0 = np.arange(n) * (2.0 * dash_px) / max(length, 1e-9)
    t1 = np.minimum(t0 + dash_px / max(length, 1e-9), 1.0)
    keep = t0 < 1.0
    p0 = np.stack([ax + (bx - ax) * t0[keep], ay + (by - ay) * t0[keep]], axis=1)
    p1 = np.stack([ax + (bx - ax) * t1[keep], ay + (by - ay) * t1[keep]], axis=1)
    segs = np.rint(np.stack([p0, p1], axis=1)).astype(np.int32)
    cv2.polylines(img, list(segs), False, color, thickness, cv2.LINE_AA)


def draw_scale_bar(
    img: NDArray[np.uint8],
    metres_per_px: float,
    metres: float = 1.0,
    color: Color = (255, 255, 255),
    margin: int = 8,
) -> None:
    """A ``metres``-long bar with its length written above, in the bottom-left corner."""
    length = int(round(metres / metres_per_px))
    if length < 2 or length > img.shape[1] - 2 * margin:
        return
    y = img.shape[0] - margin
    x0, x1 = margin, margin + length
    cv2.rectangle(img, (x0 - 2, y - 4), (x1 + 2, y + 2), (20, 20, 20), thickness=-1)
    cv2.line(img, (x0, y - 1), (x1, y - 1), color, 2)
    cv2.line(img, (x0, y - 4), (x0, y + 2), color, 1)
    cv2.line(img, (x1, y - 4), (x1, y + 2), color, 1)
    text = f"{metres:g} m"
    _, h, base = text_size(text, 0.4)
    draw_label(img, text, (x0, y - 8 - h - base - 4), color, 0.4)


def to_north_up(array: NDArray[_T]) -> NDArray[_T]:
    """The map-frame array (row 0 = south) flipped so that row 0 is north, as humans read maps."""
    return np.flipud(array)


@dataclass(frozen=True)
class MapView:
    """How a window of the map is laid out in a north-up image: which cells, how many pixels per cell.

    ``crop`` = (row0, row1, col0, col1), inclusive-exclusive, in map cells; ``scale`` pixels per cell.
    Image pixel (x, y) of cell (row, col): x = (col - col0) * scale, y = (row1 - 1 - row) * scale.
    """

    geometry: MapGeometry
    crop: tuple[int, int, int, int]
    scale: int = 1

    @classmethod
    def full(cls, geometry: MapGeometry, scale: int = 1) -> MapView:
        return cls(geometry, (0, geometry.rows, 0, geometry.cols), scale)

    @property
    def shape(self) -> tuple[int, int]:
        """(height, width) of the image in pixels."""
        r0, r1, c0, c1 = self.crop
        return (r1 - r0) * self.scale, (c1 - c0) * self.scale

    @property
    def metres_per_px(self) -> float:
        return self.geometry.resolution / self.scale

    def cells_to_px(self, rows: ArrayLike, cols: ArrayLike) -> NDArray[np.float64]:
        """(N, 2) float pixel (x, y) of the centres of cells (rows, cols)."""
        r0, r1, c0, _ = self.crop
        r = np.asarray(rows, dtype=np.float64).ravel()
        c = np.asarray(cols, dtype=np.float64).ravel()
        s = float(self.scale)
        return np.stack([(c - c0 + 0.5) * s - 0.5, (r1 - 1 - r + 0.5) * s - 0.5], axis=1)

    def world_to_px(self, x: ArrayLike, y: ArrayLike) -> NDArray[np.float64]:
        """(N, 2) float pixel (x, y) of world points; continuous (not snapped to cell centres)."""
        g = self.geometry
        r0, r1, c0, _ = self.crop
        s = float(self.scale)
        fc = (np.asarray(x, dtype=np.float64).ravel() - g.origin_x) / g.resolution
        fr = (np.asarray(y, dtype=np.float64).ravel() - g.origin_y) / g.resolution
        return np.stack([(fc - c0) * s - 0.5, (r1 - fr) * s - 0.5], axis=1)

    def extract(self, layer: NDArray[_T]) -> NDArray[_T]:
        """The cropped map-frame layer, north-up, at one pixel per cell (a view, no copy)."""
        r0, r1, c0, c1 = self.crop
        return np.flipud(layer[r0:r1, c0:c1])


def map_to_image(
    rows: ArrayLike,
    cols: ArrayLike,
    geometry: MapGeometry,
    flip: bool = True,
    scale: int = 1,
    crop: tuple[int, int, int, int] | None = None,
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Integer image (x, y) of the top-left pixel of cells (rows, cols) in a map image.

    ``flip`` (north-up) puts map row ``rows-1`` at image row 0; without it image row = map row.
    ``crop`` = (row0, row1, col0, col1) selects the window drawn (default: the whole map).
    """
    r0, r1, c0, _ = crop if crop is not None else (0, geometry.rows, 0, geometry.cols)
    r = np.asarray(rows, dtype=np.int64)
    c = np.asarray(cols, dtype=np.int64)
    x = (c - c0) * scale
    y = (r1 - 1 - r) * scale if flip else (r - r0) * scale
    return x, y
