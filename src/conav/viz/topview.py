"""North-up top-view image of the team map: explored space, obstacles, paths, robots, frontiers, targets.

The base layers are coloured at one pixel per cell on the cropped window only, then scaled up with
nearest-neighbour; vector overlays (paths, lines, robots, labels) are drawn at the output resolution.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np
from numpy.typing import NDArray

from conav.core.geometry import MapGeometry, fit_span
from conav.core.interfaces import Frontier, Goal, MapSnapshot, TargetObject
from conav.core.types import Pose
from conav.viz.draw import (
    Color,
    MapView,
    draw_dashed_line,
    draw_label,
    draw_marker_x,
    draw_robot,
    draw_scale_bar,
    robot_colors,
    text_size,
)

UNKNOWN_COLOR: Color = (60, 60, 60)
SEEN_COLOR: Color = (190, 190, 185)  # explored, not floor, not obstacle (e.g. seen surfaces)
FREE_COLOR: Color = (232, 232, 228)
OBSTACLE_COLOR: Color = (22, 22, 28)
FRONTIER_COLOR: Color = (255, 215, 0)
TARGET_COLOR: Color = (0, 255, 140)
CANDIDATE_COLOR: Color = (120, 170, 130)
TITLE_BG: Color = (15, 15, 15)

_PALETTE = np.array([UNKNOWN_COLOR, SEEN_COLOR, FREE_COLOR, OBSTACLE_COLOR], dtype=np.uint8)
_PX_LIMIT = 16000.0
MODES = ("occupancy", "semantic", "blend")
CropBox = tuple[int, int, int, int]


def auto_crop(
    snapshot: MapSnapshot,
    extra_xy: Sequence[tuple[float, float]] = (),
    margin_cells: int = 20,
    min_cells: int = 160,
) -> CropBox:
    """Window (row0, row1, col0, col1) around the explored area and the given world points, with margin.

    The window is at least ``min_cells`` on each side (clipped to the map) so early frames are not tiny.
    """
    g = snapshot.geometry
    boxes: list[CropBox] = []
    if snapshot.known_bbox is not None:
        boxes.append(snapshot.known_bbox)
    else:
        rows = np.flatnonzero(snapshot.explored.any(axis=1))
        cols = np.flatnonzero(snapshot.explored.any(axis=0))
        if rows.size:
            boxes.append((int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1))
    if len(extra_xy):
        xy = np.asarray(extra_xy, dtype=np.float64).reshape(-1, 2)
        r, c = g.world_to_cell(xy[:, 0], xy[:, 1])
        boxes.append((int(r.min()), int(r.max()) + 1, int(c.min()), int(c.max()) + 1))
    if not boxes:
        return (0, g.rows, 0, g.cols)
    r0 = min(b[0] for b in boxes) - margin_cells
    r1 = max(b[1] for b in boxes) + margin_cells
    c0 = min(b[2] for b in boxes) - margin_cells
    c1 = max(b[3] for b in boxes) + margin_cells
    r0, r1 = fit_span(r0, r1, min_cells, g.rows)
    c0, c1 = fit_span(c0, c1, min_cells, g.cols)
    return r0, r1, c0, c1


def crop_box_for_world_bounds(
    geometry: MapGeometry, xmin: float, ymin: float, xmax: float, ymax: float, margin_m: float = 0.5
) -> CropBox:
    """Fixed window covering a world rectangle (e.g. a scene's bounds), for a stable crop over a video."""
    r0, c0 = geometry.world_to_cell(xmin - margin_m, ymin - margin_m)
    r1, c1 = geometry.world_to_cell(xmax + margin_m, ymax + margin_m)
    return (
        int(np.clip(r0, 0, geometry.rows - 1)),
        int(np.clip(r1 + 1, 1, geometry.rows)),
        int(np.clip(c0, 0, geometry.cols - 1)),
        int(np.clip(c1 + 1, 1, geometry.cols)),
    )


class StableCrop:
    """A crop window that only grows, in steps of ``quantum`` cells, so a video's framing changes rarely."""

    def __init__(self, quantum: int = 40) -> None:
        self.quantum = quantum
        self.box: CropBox | None = None

    def update(self, box: CropBox, geometry: MapGeometry) -> CropBox:
        q = self.quantum
        r0, r1, c0, c1 = box
        r0, c0 = (r0 // q) * q, (c0 // q) * q
        r1, c1 = -(-r1 // q) * q, -(-c1 // q) * q
        if self.box is not None:
            r0, r1 = min(r0, self.box[0]), max(r1, self.box[1])
            c0, c1 = min(c0, self.box[2]), max(c1, self.box[3])
        self.box = (max(r0, 0), min(r1, geometry.rows), max(c0, 0), min(c1, geometry.cols))
        return self.box


def base_image(
    snapshot: MapSnapshot, view: MapView, mode: str = "occupancy", alpha: float = 0.5
) -> NDArray[np.uint8]:
    """The coloured map layers of the window at one pixel per cell, north-up, (h, w, 3) uint8.

    ``occupancy``: unknown / seen / free / obstacle greys. ``semantic``: the colour top-view where a
    colour is known, occupancy colours elsewhere. ``blend``: occupancy and top-view mixed by ``alpha``.
    """
    if mode not in MODES:
        raise ValueError(f"unknown top-view mode {mode!r}; expected one of {MODES}")
    explored = view.extract(snapshot.explored)
    code = explored.view(np.uint8) + (explored & view.extract(snapshot.floor)).view(np.uint8)
    np.putmask(code, view.extract(snapshot.obstacle), 3)
    img = np.take(_PALETTE, code, axis=0)
    if mode == "occupancy":
        return img
    top = np.ascontiguousarray(view.extract(snapshot.topview))
    has_colour = (cv2.max(cv2.max(top[..., 0], top[..., 1]), top[..., 2]) > 0).view(np.uint8)
    src = top if mode == "semantic" else cv2.addWeighted(img, 1.0 - alpha, top, alpha, 0.0)
    cv2.copyTo(src, has_colour, img)
    return img


def paint_cells(
    img: NDArray[np.uint8], view: MapView, cells: NDArray[np.int64], color: Color, grow: int = 0
) -> None:
    """Colour map cells (N, 2) (row, col) in a one-pixel-per-cell north-up image of ``view``'s window.

    ``grow`` > 0 also colours the cells within that many cells (a square), to make thin sets visible.
    """
    if cells.size == 0:
        return
    r0, r1, c0, c1 = view.crop
    r = np.asarray(cells[:, 0], dtype=np.int64)
    c = np.asarray(cells[:, 1], dtype=np.int64)
    if grow > 0:
        d = np.arange(-grow, grow + 1)
        dr, dc = np.meshgrid(d, d, indexing="ij")
        r = (r[:, None] + dr.ravel()[None, :]).ravel()
        c = (c[:, None] + dc.ravel()[None, :]).ravel()
    keep = (r >= r0) & (r < r1) & (c >= c0) & (c < c1)
    img[r1 - 1 - r[keep], c[keep] - c0] = color


def render_topview(
    snapshot: MapSnapshot,
    robot_poses: Sequence[Pose],
    paths: Sequence[Sequence[tuple[float, float]]] = (),
    frontiers: Sequence[Frontier] = (),
    goals: Sequence[Goal | None] = (),
    target_category: str = "",
    step: int = 0,
    crop: bool = True,
    scale: int = 2,
    *,
    crop_box: CropBox | None = None,
    mode: str = "occupancy",
    colors: Sequence[Color] | None = None,
    title: bool = True,
    extra_title: str = "",
    frontier_ids: bool = True,
) -> NDArray[np.uint8]:
    """North-up (H, W, 3) uint8 image of the team map with everything a human needs to follow an episode.

    ``crop_box`` fixes the window (see :func:`crop_box_for_world_bounds`, :class:`StableCrop`); else with
    ``crop`` the window is the explored area and the robots plus a margin; else the whole map.
    ``paths`` are world (x, y) polylines, one per robot; ``goals`` one per robot (None = no goal).
    ``title`` adds the strip "step | target | found" above the map (``extra_title`` appended to it);
    without it the image is exactly the window, pixel-aligned with ``MapView(geometry, box, scale)``.
    """
    g = snapshot.geometry
    n = len(robot_poses)
    cols = list(colors) if colors is not None else robot_colors(n)
    if crop_box is not None:
        box = crop_box
    elif crop:
        box = auto_crop(snapshot, [(p.x, p.y) for p in robot_poses])
    else:
        box = (0, g.rows, 0, g.cols)
    view = MapView(g, box, int(scale))

    small = base_image(snapshot, view, mode)
    for f in frontiers:
        paint_cells(small, view, f.cells, FRONTIER_COLOR, grow=1)
    targets = [t for t in snapshot.targets if not target_category or t.category == target_category]
    for t in targets:
        paint_cells(small, view, t.cells, TARGET_COLOR if t.confirmed else CANDIDATE_COLOR)
    if view.scale != 1:
        big = cv2.resize(small, None, fx=view.scale, fy=view.scale, interpolation=cv2.INTER_NEAREST)
        img = np.asarray(big, dtype=np.uint8)
    else:
        img = small.copy()

    lw = max(1, view.scale)
    for i, path in enumerate(paths):
        if len(path) >= 2:
            px = _safe_px(view.world_to_px(*np.asarray(path, dtype=np.float64).reshape(-1, 2).T))
            if len(px) >= 2:
                cv2.polylines(img, [px.reshape(-1, 1, 2)], False, cols[i % len(cols)], lw, cv2.LINE_AA)
    robot_px = np.clip(
        view.world_to_px([p.x for p in robot_poses], [p.y for p in robot_poses]), -_PX_LIMIT, _PX_LIMIT
    )
    for i, goal in enumerate(goals[:n]):
        if goal is None:
            continue
        gp = np.clip(view.world_to_px([goal.xy[0]], [goal.xy[1]])[0], -_PX_LIMIT, _PX_LIMIT)
        a = (int(round(robot_px[i, 0])), int(round(robot_px[i, 1])))
        b = (int(round(gp[0])), int(round(gp[1])))
        draw_dashed_line(img, a, b, cols[i % len(cols)], lw, dash_px=4 + 2 * view.scale)
        draw_marker_x(img, (gp[0], gp[1]), (255, 255, 255), size_px=3 + view.scale, thickness=lw + 2)
        draw_marker_x(img, (gp[0], gp[1]), cols[i % len(cols)], size_px=3 + view.scale, thickness=lw)
    label_scale = 0.35 + 0.05 * view.scale
    for f in frontiers if frontier_ids else ():
        fp = view.cells_to_px([f.centroid[0]], [f.centroid[1]])[0]
        draw_label(img, f"F{f.id}", (int(fp[0]) + 3, int(fp[1]) + 3), FRONTIER_COLOR, label_scale)
    for t in targets:
        _draw_target(img, view, t)
    for i, p in enumerate(robot_poses):
        draw_robot(
            img,
            (robot_px[i, 0], robot_px[i, 1]),
            p.yaw,
            cols[i % len(cols)],
            f"R{i}",
            radius_px=3 + 2 * view.scale,
            label_scale=label_scale,
        )
    draw_scale_bar(img, view.metres_per_px, 1.0)
    if not title:
        return img
    return add_title(img, _title_text(step, target_category, targets, extra_title))


def _safe_px(px: NDArray[np.float64]) -> NDArray[np.int32]:
    """Finite pixel points, clipped to a range cv2's fixed-point drawing handles."""
    px = px[np.isfinite(px).all(axis=1)]
    return np.rint(np.clip(px, -_PX_LIMIT, _PX_LIMIT)).astype(np.int32)


def _draw_target(img: NDArray[np.uint8], view: MapView, t: TargetObject) -> None:
    p = view.world_to_px([t.centre_xy[0]], [t.centre_xy[1]])[0]
    c = (int(round(p[0])), int(round(p[1])))
    if t.confirmed:
        rad = 6 + 3 * view.scale
        cv2.circle(img, c, rad + 2, (0, 0, 0), 2, cv2.LINE_AA)
        cv2.circle(img, c, rad, TARGET_COLOR, 2, cv2.LINE_AA)
        draw_label(img, t.category, (c[0] + rad + 2, c[1] - rad), TARGET_COLOR, 0.35 + 0.05 * view.scale)
    else:
        cv2.circle(img, c, 4 + 2 * view.scale, CANDIDATE_COLOR, 1, cv2.LINE_AA)


def _title_text(step: int, category: str, targets: Sequence[TargetObject], extra: str) -> str:
    found = [t for t in targets if t.confirmed]
    state = f"found by R{found[0].found_by}" if found else "searching"
    parts = [f"step {step}"]
    if category:
        parts.append(f"target: {category}")
    parts.append(state)
    if extra:
        parts.append(extra)
    return "  |  ".join(parts)


def add_title(img: NDArray[np.uint8], text: str) -> NDArray[np.uint8]:
    """``img`` with a dark title strip above it; the text is shrunk to fit the width."""
    scale = 0.5
    w, _, _ = text_size(text, scale)
    while w > img.shape[1] - 8 and scale > 0.3:
        scale -= 0.05
        w, _, _ = text_size(text, scale)
    _, h, base = text_size("Step", 0.5)  # same strip height whatever the text, for steady videos
    bar = h + base + 10
    out = np.empty((img.shape[0] + bar, img.shape[1], 3), dtype=np.uint8)
    out[:bar] = TITLE_BG
    out[bar:] = img
    draw_label(out, text, (4, 3), (255, 255, 255), scale, bg=False)
    return out
