"""Visualisation: north-up geometry of drawn things, overlays, videos and summary images."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import imageio.v2 as imageio
import numpy as np
import pytest

from conav.core.geometry import MapGeometry
from conav.core.interfaces import Frontier, Goal, MapSnapshot, TargetObject
from conav.core.types import Episode, ObjectGoal, Pose, ViewPoint
from conav.viz import video as video_mod
from conav.viz.draw import MapView, draw_label, draw_robot, map_to_image, robot_colors, to_north_up
from conav.viz.plots import START_COLOR, render_episode_summary
from conav.viz.topview import (
    FRONTIER_COLOR,
    TARGET_COLOR,
    StableCrop,
    auto_crop,
    crop_box_for_world_bounds,
    render_topview,
)
from conav.viz.video import EpisodeRecorder, compose_frame, save_image

RES = 0.05
N = 200  # 10 m x 10 m map centred on the origin


def make_snapshot(targets: list[TargetObject] | None = None) -> MapSnapshot:
    g = MapGeometry.centred(0.0, 0.0, N * RES, RES)
    explored = np.zeros((N, N), dtype=bool)
    explored[40:160, 40:160] = True
    floor = explored.copy()
    obstacle = np.zeros((N, N), dtype=bool)
    obstacle[40:42, 40:160] = True
    topview = np.zeros((N, N, 3), dtype=np.uint8)
    topview[explored] = (150, 110, 70)
    category = np.full((N, N), -1, dtype=np.int16)
    return MapSnapshot(
        g, obstacle, explored, floor, topview, category, ("chair",), targets or [], (40, 160, 40, 160)
    )


def make_frontier(fid: int, row: int, col0: int, col1: int, g: MapGeometry) -> Frontier:
    cols = np.arange(col0, col1)
    cells = np.stack([np.full(cols.size, row), cols], axis=1).astype(np.int64)
    centre = (row, (col0 + col1) // 2)
    x, y = g.cell_to_world(*centre)
    return Frontier(fid, cells, cols.size, (float(row), float(centre[1])), centre, (float(x), float(y)))


def colour_mask(img: np.ndarray, color: tuple[int, int, int], tol: int = 25) -> np.ndarray:
    return np.abs(img.astype(np.int32) - np.array(color)).max(axis=2) <= tol


def plain(snapshot: MapSnapshot, **kw: object) -> np.ndarray:
    """Uncropped, untitled render: image pixels map 1:1 onto MapView.full(geometry, scale)."""
    args: dict[str, object] = {"crop": False, "title": False, "scale": 2}
    args.update(kw)
    return render_topview(snapshot, **args)  # type: ignore[arg-type]


# -- draw ------------------------------------------------------------------------------------------
def test_robot_colors_distinct_and_deterministic() -> None:
    for n in (1, 2, 8, 20):
        c = robot_colors(n)
        assert len(c) == n and len(set(c)) == n
        assert all(0 <= v <= 255 and isinstance(v, int) for rgb in c for v in rgb)
        assert c == robot_colors(n)
    eight = np.array(robot_colors(8), dtype=np.int32)
    d = np.abs(eight[:, None, :] - eight[None, :, :]).sum(axis=2)
    assert d[~np.eye(8, dtype=bool)].min() > 60  # visibly different, not merely unequal
    assert robot_colors(3)[:2] == robot_colors(8)[:2]


def test_map_to_image_is_north_up() -> None:
    g = MapGeometry(0.0, 0.0, RES, 10, 20)
    x, y = map_to_image([0, 9], [0, 19], g)
    assert list(y) == [9, 0] and list(x) == [0, 19]  # row 0 (south) at the bottom
    x, y = map_to_image([0, 9], [0, 19], g, flip=False)
    assert list(y) == [0, 9]
    x, y = map_to_image([9], [5], g, scale=3, crop=(5, 10, 2, 8))
    assert (int(x[0]), int(y[0])) == (9, 0)
    arr = np.arange(6).reshape(3, 2)
    assert to_north_up(arr)[0].tolist() == [4, 5]


def test_map_view_world_and_cell_pixels_agree() -> None:
    g = MapGeometry(-1.0, -2.0, RES, 40, 30)
    view = MapView(g, (5, 35, 3, 28), scale=3)
    rows, cols = np.array([5, 20, 34]), np.array([3, 10, 27])
    x, y = g.cell_to_world(rows, cols)
    np.testing.assert_allclose(view.world_to_px(x, y), view.cells_to_px(rows, cols), atol=1e-9)
    assert view.shape == (90, 75)
    assert view.cells_to_px([34], [3])[0, 1] < view.cells_to_px([5], [3])[0, 1]


def test_draw_label_and_robot_change_pixels() -> None:
    img = np.zeros((60, 120, 3), dtype=np.uint8)
    x0, y0, x1, y1 = draw_label(img, "F3", (10, 10), (255, 255, 0), 0.5)
    assert x1 > x0 and y1 > y0
    assert colour_mask(img[y0:y1, x0:x1], (255, 255, 0), tol=60).any()
    before = img.copy()
    draw_robot(img, (80, 30), 0.0, (230, 40, 40), "R0", 5)
    assert colour_mask(img[25:36, 75:86], (230, 40, 40), tol=5).sum() > 20
    # heading east: the tick extends to the right of the disc, not to the left
    right = colour_mask(img[28:33, 87:92], (230, 40, 40), tol=40).any()
    left = colour_mask(img[28:33, 68:73], (230, 40, 40), tol=40).any()
    assert right and not left
    assert not np.array_equal(before, img)


# -- top view --------------------------------------------------------------------------------------
def test_topview_shape_dtype_and_background() -> None:
    snap = make_snapshot()
    img = plain(snap, robot_poses=[Pose(0.0, 0.0, 0.0)])
    assert img.dtype == np.uint8 and img.shape == (N * 2, N * 2, 3)
    view = MapView.full(snap.geometry, 2)
    # unknown (north-west corner) is dark grey, explored free space is light, obstacle row is dark
    px = np.rint(view.cells_to_px([195, 100, 40], [5, 60, 100])).astype(int)
    unknown, free, obst = (img[y, x].astype(int) for x, y in px)
    assert 30 < unknown.mean() < 100 and free.mean() > 200 and obst.mean() < 40
    titled = render_topview(snap, [Pose(0.0, 0.0, 0.0)], target_category="chair", step=7)
    assert titled.ndim == 3 and titled.shape[2] == 3 and titled.dtype == np.uint8
    # the crop keeps the explored area but drops most of the unknown border
    assert titled.shape[1] < N * 2 and titled.shape[1] >= 120 * 2


def test_path_north_ends_higher_in_image() -> None:
    snap = make_snapshot()
    color = robot_colors(1)[0]
    path = [(-2.0, -1.5), (-2.0, 0.0), (-2.0, 2.0)]  # going north (+y)
    img = plain(snap, robot_poses=[Pose(2.0, -2.0, 0.0)], paths=[path])
    view = MapView.full(snap.geometry, 2)
    ys, xs = np.nonzero(colour_mask(img, color, tol=10))
    on_path = np.abs(xs - view.world_to_px([-2.0], [0.0])[0, 0]) <= 2
    assert on_path.sum() > 100
    (sx, sy), (nx, ny) = view.world_to_px([-2.0, -2.0], [-1.5, 2.0])
    assert ny < sy  # north is up
    assert abs(ys[on_path].min() - ny) <= 2 and abs(ys[on_path].max() - sy) <= 2
    # the path's pixels really sit at the expected place, in the robot's colour
    mid = np.rint(view.world_to_px([-2.0], [1.0])[0]).astype(int)
    assert colour_mask(img[mid[1] - 1 : mid[1] + 2, mid[0] - 1 : mid[0] + 2], color, tol=10).any()
    # a path going east moves right
    img2 = plain(snap, robot_poses=[Pose(2.0, -2.0, 0.0)], paths=[[(-2.0, 1.0), (1.0, 1.0)]])
    ys2, xs2 = np.nonzero(colour_mask(img2, color, tol=10))
    row = np.abs(ys2 - view.world_to_px([0.0], [1.0])[0, 1]) <= 2
    ex = view.world_to_px([-2.0, 1.0], [1.0, 1.0])[:, 0]
    assert abs(xs2[row].min() - ex[0]) <= 2 and abs(xs2[row].max() - ex[1]) <= 2


def test_robots_in_own_colours_at_their_poses() -> None:
    snap = make_snapshot()
    poses = [Pose(-1.0, 1.0, 0.0), Pose(1.5, -1.0, np.pi / 2)]
    img = plain(snap, robot_poses=poses)
    view = MapView.full(snap.geometry, 2)
    for pose, color in zip(poses, robot_colors(2), strict=True):
        x, y = np.rint(view.world_to_px([pose.x], [pose.y])[0]).astype(int)
        assert colour_mask(img[y - 1 : y + 2, x - 1 : x + 2], color, tol=5).all()


def test_frontier_cells_and_ids_are_drawn() -> None:
    snap = make_snapshot()
    g = snap.geometry
    pose = [Pose(0.0, 0.0, 0.0)]
    base = plain(snap, robot_poses=pose)
    f1 = plain(snap, robot_poses=pose, frontiers=[make_frontier(1, 150, 60, 90, g)])
    f7 = plain(snap, robot_poses=pose, frontiers=[make_frontier(7, 150, 60, 90, g)])
    view = MapView.full(g, 2)
    x, y = np.rint(view.cells_to_px([150], [65])[0]).astype(int)
    assert colour_mask(f1[y - 1 : y + 2, x - 1 : x + 2], FRONTIER_COLOR, tol=5).all()
    assert not colour_mask(base[y - 1 : y + 2, x - 1 : x + 2], FRONTIER_COLOR, tol=5).any()
    # the id label sits just below-right of the centroid: it differs from the background, and its text
    # depends on the id
    cx, cy = np.rint(view.cells_to_px([150], [75])[0]).astype(int)
    region = (slice(cy + 2, cy + 26), slice(cx + 2, cx + 40))
    assert np.abs(f1[region].astype(int) - base[region].astype(int)).max() > 100
    assert colour_mask(f1[region], FRONTIER_COLOR, tol=80).sum() > 5
    assert not np.array_equal(f1[region], f7[region])


def test_goal_line_in_robot_colour() -> None:
    snap = make_snapshot()
    color = robot_colors(1)[0]
    pose = Pose(-2.0, -2.0, np.pi)
    goal = Goal((2.0, 2.0), "frontier", 0)
    img = plain(snap, robot_poses=[pose], goals=[goal])
    none = plain(snap, robot_poses=[pose], goals=[None])
    view = MapView.full(snap.geometry, 2)
    t = np.linspace(0.2, 0.8, 40)  # points along the (dashed) line, away from the robot and the goal
    px = np.rint(view.world_to_px(-2.0 + 4.0 * t, -2.0 + 4.0 * t)).astype(int)

    def hits(im: np.ndarray) -> int:
        m = colour_mask(im, color, tol=60)
        return sum(bool(m[y - 1 : y + 2, x - 1 : x + 2].any()) for x, y in px)

    assert 12 <= hits(img) < 40  # dashed: on the line, with gaps
    assert hits(none) == 0


def test_target_highlighted_and_title_changes() -> None:
    g = make_snapshot().geometry
    cells = np.stack(np.meshgrid(np.arange(120, 126), np.arange(130, 136), indexing="ij"), -1).reshape(-1, 2)
    centre = tuple(float(v) for v in g.cell_to_world(122.5, 132.5))
    found = TargetObject("chair", cells.astype(np.int64), centre, 4, 80, True, 1)  # type: ignore[arg-type]
    maybe = TargetObject("chair", cells.astype(np.int64), centre, 1, 5, False, 0)  # type: ignore[arg-type]
    view = MapView.full(g, 2)
    x, y = np.rint(view.cells_to_px([122], [132])[0]).astype(int)
    img = plain(make_snapshot([found]), robot_poses=[Pose(0.0, 0.0, 0.0)], target_category="chair")
    assert colour_mask(img[y - 1 : y + 2, x - 1 : x + 2], TARGET_COLOR, tol=5).all()
    img_maybe = plain(make_snapshot([maybe]), robot_poses=[Pose(0.0, 0.0, 0.0)], target_category="chair")
    assert not colour_mask(img_maybe[y - 1 : y + 2, x - 1 : x + 2], TARGET_COLOR, tol=5).any()
    # other categories are not drawn as the target
    img_other = plain(make_snapshot([found]), robot_poses=[Pose(0.0, 0.0, 0.0)], target_category="bed")
    assert not colour_mask(img_other[y - 1 : y + 2, x - 1 : x + 2], TARGET_COLOR, tol=5).any()
    box = (0, N, 0, N)
    t_found = render_topview(make_snapshot([found]), [Pose(0, 0, 0)], target_category="chair", crop_box=box)
    t_maybe = render_topview(make_snapshot([maybe]), [Pose(0, 0, 0)], target_category="chair", crop_box=box)
    bar = t_found.shape[0] - N * 2
    assert bar > 10 and not np.array_equal(t_found[:bar], t_maybe[:bar])


def test_semantic_mode_shows_topview_colours() -> None:
    snap = make_snapshot()
    view = MapView.full(snap.geometry, 2)
    x, y = np.rint(view.cells_to_px([100], [100])[0]).astype(int)
    occ = plain(snap, robot_poses=[Pose(-3.0, -3.0, 0.0)])
    sem = plain(snap, robot_poses=[Pose(-3.0, -3.0, 0.0)], mode="semantic")
    blend = plain(snap, robot_poses=[Pose(-3.0, -3.0, 0.0)], mode="blend")
    assert sem[y, x].tolist() == [150, 110, 70]
    assert occ[y, x].tolist() != [150, 110, 70]
    assert all(min(a, b) <= c <= max(a, b) for a, b, c in zip(occ[y, x], sem[y, x], blend[y, x], strict=True))
    # unknown cells stay unknown grey in every mode
    assert sem[4, 4].tolist() == occ[4, 4].tolist()
    with pytest.raises(ValueError, match="mode"):
        plain(snap, robot_poses=[], mode="nope")


def test_crop_boxes() -> None:
    snap = make_snapshot()
    g = snap.geometry
    r0, r1, c0, c1 = auto_crop(snap, [(4.8, 4.8)], margin_cells=5)
    no_bbox = make_snapshot()
    no_bbox.known_bbox = None  # falls back to the explored layer's extent
    assert auto_crop(no_bbox, [(4.8, 4.8)], margin_cells=5) == (r0, r1, c0, c1)
    assert r1 == N and c1 == N and r0 <= 35 and c0 <= 35
    box = crop_box_for_world_bounds(g, -3.0, -3.0, 3.0, 3.0, margin_m=0.0)
    assert box == (40, 161, 40, 161)
    a = render_topview(snap, [Pose(0, 0, 0)], crop_box=box)
    b = render_topview(make_snapshot(), [Pose(1, 1, 1)], paths=[[(0, 0), (1, 1)]], crop_box=box)
    assert a.shape == b.shape
    sc = StableCrop(quantum=40)
    first = sc.update((50, 70, 50, 70), g)
    assert first == (40, 80, 40, 80)
    assert sc.update((60, 65, 60, 65), g) == first  # never shrinks
    assert sc.update((30, 70, 50, 130), g) == (0, 80, 40, 160)


# -- video -----------------------------------------------------------------------------------------
def frames(n: int, h: int = 101, w: int = 131) -> list[tuple[np.ndarray, list[np.ndarray]]]:
    rng = np.random.default_rng(0)
    out = []
    for i in range(n):
        top = np.full((h, w, 3), 40 + 10 * i, dtype=np.uint8)
        rgbs = [rng.integers(0, 255, (48, 64, 3), dtype=np.uint8) for _ in range(2)]
        out.append((top, rgbs))
    return out


def read_frames(path: Path) -> list[np.ndarray]:
    reader: Any = imageio.get_reader(path)
    try:
        return [np.asarray(f) for f in reader]
    finally:
        reader.close()


@pytest.mark.parametrize("suffix", [".mp4", ".gif"])
@pytest.mark.parametrize("stream", [True, False])
def test_video_written_and_readable(tmp_path: Path, suffix: str, stream: bool) -> None:
    path = tmp_path / f"ep{suffix}"
    rec = EpisodeRecorder(path if stream else None, fps=10)
    for top, rgbs in frames(7):
        rec.add_frame(top, rgbs)
    assert rec.frame_count == 7
    out = rec.save(path)
    assert out == path and out.exists()
    got = read_frames(out)
    assert len(got) == 7
    h, w = got[0].shape[:2]
    assert h % 2 == 0 and w % 2 == 0 and w > 131  # the robot views sit next to the top view
    assert all(f.shape[:2] == (h, w) for f in got)
    with pytest.raises(RuntimeError):
        rec.add_frame(*frames(1)[0])


def test_video_falls_back_to_gif_without_ffmpeg(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(video_mod, "ffmpeg_available", lambda: False)
    rec = EpisodeRecorder(tmp_path / "ep.mp4")
    for top, rgbs in frames(4):
        rec.add_frame(top, rgbs)
    out = rec.save()
    assert out == tmp_path / "ep.gif" and not (tmp_path / "ep.mp4").exists()
    assert len(read_frames(out)) == 4


def test_video_frames_of_other_sizes_are_fitted(tmp_path: Path) -> None:
    rec = EpisodeRecorder(tmp_path / "ep.gif", max_width=400)
    for i, (top, rgbs) in enumerate(frames(3)):
        rec.add_frame(np.pad(top, ((0, 30 * i), (0, 50 * i), (0, 0))), rgbs)
    got = read_frames(rec.save())
    assert len(got) == 3 and len({f.shape for f in got}) == 1


def test_bad_video_suffix(tmp_path: Path) -> None:
    from conav.core.errors import InputError

    with pytest.raises(InputError, match="suffix"):
        EpisodeRecorder(tmp_path / "ep.avi")


def test_compose_frame_borders_and_layouts() -> None:
    top = np.zeros((200, 150, 3), dtype=np.uint8)
    rgbs = [np.full((48, 64, 3), 128, dtype=np.uint8)] * 2
    side = compose_frame(top, rgbs)
    assert side.shape[0] == 200 and side.shape[1] > 150
    colors = robot_colors(2)
    assert colour_mask(side[150:200, 151:153], colors[1], tol=0).any()  # R1 below R0, blue border
    assert colour_mask(side[0:100, 151:153], colors[0], tol=0).any()
    above = compose_frame(top, rgbs, layout="top")
    assert above.shape[1] >= 150 and above.shape[0] > 200
    assert compose_frame(top, []).shape == top.shape


def test_save_image_roundtrip(tmp_path: Path) -> None:
    img = np.random.default_rng(1).integers(0, 255, (20, 30, 3), dtype=np.uint8)
    p = save_image(img, tmp_path / "sub" / "a.png")
    assert np.array_equal(imageio.imread(p), img)


# -- summary ---------------------------------------------------------------------------------------
def test_episode_summary() -> None:
    snap = make_snapshot()
    vps = [ViewPoint((2.0 + 0.4 * np.cos(a), 2.0 + 0.4 * np.sin(a), 0.0)) for a in np.linspace(0, 6, 12)]
    ep = Episode("e0", "s", (-2.0, -2.0, 0.0), 0.0, "chair", [ObjectGoal(1, "chair", (2.0, 2.0, 0.4), vps)])
    paths = [[(-2.0, -2.0), (1.6, 2.0)], [(-2.0, -2.0), (-2.0, 2.0)]]
    poses = [Pose(1.6, 2.0, 0.0), Pose(-2.0, 2.0, 1.0)]
    img = render_episode_summary(snap, paths, poses, ep, 0, {"success": True, "spl": 0.5}, steps=80)
    assert img.dtype == np.uint8 and img.ndim == 3
    assert colour_mask(img, START_COLOR, tol=0).sum() >= 49  # the start square
    for color in robot_colors(2):
        assert colour_mask(img, color, tol=10).sum() > 50
    fail = render_episode_summary(snap, paths, poses, ep, 0, {"success": False}, steps=80)
    assert fail.shape == img.shape and not np.array_equal(fail, img)


def test_far_and_non_finite_points_do_not_break_drawing() -> None:
    snap = make_snapshot()
    path = [(0.0, 0.0), (float("nan"), 1.0), (1e12, 3.0), (2.0, 2.0)]
    img = render_topview(snap, [Pose(1e9, -1e9, 0.0)], [path], [], [Goal((1e10, 5.0))], "chair", 3)
    assert img.dtype == np.uint8 and img.shape[2] == 3


def test_frontier_ids_can_be_left_out() -> None:
    snap = make_snapshot()
    f = make_frontier(4, 150, 60, 90, snap.geometry)
    with_ids = plain(snap, robot_poses=[], frontiers=[f])
    without = plain(snap, robot_poses=[], frontiers=[f], frontier_ids=False)
    view = MapView.full(snap.geometry, 2)
    cx, cy = np.rint(view.cells_to_px([150], [75])[0]).astype(int)
    region = (slice(cy + 4, cy + 26), slice(cx + 2, cx + 40))  # below the (grown) frontier cells
    assert not np.array_equal(with_ids[region], without[region])
    assert colour_mask(without[region], FRONTIER_COLOR, tol=5).sum() == 0
