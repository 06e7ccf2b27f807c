"""Static summary image of one episode: final team map, every robot's path, start, stop, goal view points."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from conav.core.interfaces import MapSnapshot
from conav.core.types import Episode, Pose
from conav.viz.draw import Color, MapView, draw_label, robot_colors, text_size
from conav.viz.topview import TITLE_BG, add_title, auto_crop, render_topview

VIEW_POINT_COLOR: Color = (0, 200, 120)
GOAL_COLOR: Color = (0, 150, 90)
START_COLOR: Color = (255, 255, 255)
SUCCESS_COLOR: Color = (0, 220, 0)
FAILURE_COLOR: Color = (255, 40, 40)


def render_episode_summary(
    snapshot: MapSnapshot,
    paths: Sequence[Sequence[tuple[float, float]]],
    final_poses: Sequence[Pose],
    episode: Episode | None = None,
    stop_robot: int | None = None,
    metrics: Mapping[str, Any] | None = None,
    steps: int | None = None,
    scale: int = 2,
    mode: str = "occupancy",
    colors: Sequence[Color] | None = None,
) -> NDArray[np.uint8]:
    """(H, W, 3) uint8 north-up summary: final map, paths, start (white square), stop point, view points.

    The goals' view points and object positions are ground truth, drawn lightly so they do not read as
    something the robots knew. ``metrics`` (e.g. success, spl, dtg) go into the title line; a legend row
    is added below the map.
    """
    g = snapshot.geometry
    cols = list(colors) if colors is not None else robot_colors(max(len(final_poses), len(paths)))
    extra: list[tuple[float, float]] = [(p.x, p.y) for p in final_poses]
    for path in paths:
        extra.extend((float(x), float(y)) for x, y in path[:: max(1, len(path) // 50)] if path)
    vp = np.zeros((0, 2))
    if episode is not None:
        vp = episode.view_point_xy
        extra.extend((float(x), float(y)) for x, y in vp)
        extra.append((episode.start_position[0], episode.start_position[1]))
    box = auto_crop(snapshot, extra, margin_cells=16)
    view = MapView(g, box, int(scale))
    category = episode.object_category if episode is not None else ""
    img = render_topview(
        snapshot,
        final_poses,
        paths,
        [],
        [],
        category,
        crop_box=box,
        scale=scale,
        mode=mode,
        colors=cols,
        title=False,
    )
    if episode is not None:
        _draw_ground_truth(img, view, episode, vp)
        s = view.world_to_px([episode.start_position[0]], [episode.start_position[1]])[0]
        _draw_square(img, (s[0], s[1]), 4 + view.scale, START_COLOR)
    success = bool(metrics.get("success")) if metrics else None
    if stop_robot is not None and 0 <= stop_robot < len(final_poses):
        p = final_poses[stop_robot]
        sp = view.world_to_px([p.x], [p.y])[0]
        ring = SUCCESS_COLOR if success else FAILURE_COLOR
        c = (int(round(sp[0])), int(round(sp[1])))
        cv2.circle(img, c, 9 + 2 * view.scale, (0, 0, 0), 3, cv2.LINE_AA)
        cv2.circle(img, c, 9 + 2 * view.scale, ring, 2, cv2.LINE_AA)
    stop_color = None if stop_robot is None else (SUCCESS_COLOR if success else FAILURE_COLOR)
    img = _with_legend(img, cols[: len(final_poses)], stop_color, episode is not None)
    return add_title(img, _summary_title(category, stop_robot, metrics, steps))


def _draw_ground_truth(
    img: NDArray[np.uint8], view: MapView, episode: Episode, vp: NDArray[np.float64]
) -> None:
    """View points as light dots and goal objects as small diamonds, blended at 50 %."""
    overlay = img.copy()
    if len(vp):
        px = np.rint(view.world_to_px(vp[:, 0], vp[:, 1])).astype(np.int64)
        h, w = img.shape[:2]
        keep = (px[:, 0] >= 0) & (px[:, 0] < w) & (px[:, 1] >= 0) & (px[:, 1] < h)
        for x, y in px[keep][:: max(1, int(keep.sum()) // 2000)]:
            cv2.circle(overlay, (int(x), int(y)), max(1, view.scale), VIEW_POINT_COLOR, -1)
    for goal in episode.goals:
        gp = view.world_to_px([goal.position[0]], [goal.position[1]])[0]
        d = 4 + view.scale
        pts = np.array([[gp[0], gp[1] - d], [gp[0] + d, gp[1]], [gp[0], gp[1] + d], [gp[0] - d, gp[1]]])
        cv2.fillConvexPoly(overlay, np.rint(pts).astype(np.int32), GOAL_COLOR, cv2.LINE_AA)
    cv2.addWeighted(overlay, 0.5, img, 0.5, 0.0, dst=img)


def _draw_square(img: NDArray[np.uint8], centre: tuple[float, float], half: int, color: Color) -> None:
    x, y = int(round(centre[0])), int(round(centre[1]))
    cv2.rectangle(img, (x - half - 1, y - half - 1), (x + half + 1, y + half + 1), (0, 0, 0), -1)
    cv2.rectangle(img, (x - half, y - half), (x + half, y + half), color, -1)


def _summary_title(
    category: str, stop_robot: int | None, metrics: Mapping[str, Any] | None, steps: int | None
) -> str:
    parts = []
    if category:
        parts.append(f"target: {category}")
    if metrics:
        if "success" in metrics:
            parts.append("SUCCESS" if metrics["success"] else "failure")
        for key in ("spl", "dtg"):
            v = metrics.get(key)
            if isinstance(v, (int, float)):
                parts.append(f"{key.upper()} {v:.2f}")
        if metrics.get("failure"):
            parts.append(str(metrics["failure"]))
    if steps is not None:
        parts.append(f"{steps} steps")
    parts.append(f"stop: R{stop_robot}" if stop_robot is not None else "no stop")
    return "  |  ".join(parts)


def _with_legend(
    img: NDArray[np.uint8], colors: Sequence[Color], stop_color: Color | None, has_truth: bool
) -> NDArray[np.uint8]:
    """``img`` with a legend row below: robot path colours, start, stop, view points."""
    entries: list[tuple[str, Color]] = [(f"R{i} path", c) for i, c in enumerate(colors)]
    if has_truth:
        entries += [("start", START_COLOR), ("goal view points", VIEW_POINT_COLOR)]
    if stop_color is not None:
        entries.append(("stop", stop_color))
    scale = 0.4
    _, th, base = text_size("Rg", scale)
    row_h = th + base + 10
    # Lay the entries out left to right, wrapping to new rows as needed.
    rows: list[list[tuple[str, Color, int]]] = [[]]
    x = 6
    for text, color in entries:
        w = 14 + text_size(text, scale)[0] + 14
        if x + w > img.shape[1] and rows[-1]:
            rows.append([])
            x = 6
        rows[-1].append((text, color, x))
        x += w
    out = np.empty((img.shape[0] + row_h * len(rows), img.shape[1], 3), dtype=np.uint8)
    out[: img.shape[0]] = img
    out[img.shape[0] :] = TITLE_BG
    for k, row in enumerate(rows):
        y = img.shape[0] + k * row_h
        for text, color, x0 in row:
            cv2.rectangle(out, (x0, y + 5), (x0 + 10, y + row_h - 5), color, -1)
            draw_label(out, text, (x0 + 13, y + 3), (230, 230, 230), scale, bg=False)
    return out
