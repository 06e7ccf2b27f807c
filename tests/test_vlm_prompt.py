"""Visual and textual prompts of the VLM planner: layout, orientation, overlays, modes, N-robot text."""

from __future__ import annotations

import io
import math
import re
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from conav.core.config import VlmConfig
from conav.core.errors import InputError
from conav.planning.vlm.prompt import (
    build_messages,
    compass,
    fill,
    load_sections,
    repair_messages,
    robot_distances,
    text_only,
)
from conav.planning.vlm.visual_prompt import (
    FREE_COLOR,
    FRONTIER_COLOR,
    TARGET_COLOR,
    render_arrays,
    render_visual_prompt,
    select_frontiers,
)
from vlm_scenes import CATEGORY_COLORS, add_target, make_context

PLACEHOLDER = re.compile(r"\{[a-z_]+\}")


def colour_mask(img: np.ndarray, colour: tuple[int, int, int]) -> np.ndarray:
    return np.all(img == np.array(colour, dtype=np.uint8), axis=-1)


def arrays(ctx, **cfg):  # type: ignore[no-untyped-def]
    config = VlmConfig(**cfg)
    frontiers = select_frontiers(ctx.frontiers, 6)
    out, canvas, _ = render_arrays(ctx, frontiers, config)
    return out, canvas


# --------------------------------------------------------------------------- visual prompt
def test_one_image_per_frontier_north_up_with_objects_in_place() -> None:
    ctx = make_context(2, 3)
    out, canvas = arrays(ctx)
    assert [label for label, _, _ in out] == ["frontier_0", "frontier_1", "frontier_2"]
    img = out[0][2]
    h, w = img.shape[:2]
    assert max(h, w) == 512
    # the nightstand stands at (3.4, 2.4): north-east of the room -> top-right of the image
    ys, xs = np.nonzero(colour_mask(img, CATEGORY_COLORS["nightstand"]))
    assert len(ys) > 50
    assert ys.mean() < h / 2 and xs.mean() > w / 2
    # the chair at (-3.3, -2.2): south-west -> bottom-left
    ys, xs = np.nonzero(colour_mask(img, CATEGORY_COLORS["chair"]))
    assert ys.mean() > h / 2 and xs.mean() < w / 2
    # unknown space outside the room is black
    assert (img[h // 2, 2] == 0).all()


def test_highlighted_frontier_is_where_it_is() -> None:
    ctx = make_context(2, 3)
    out, canvas = arrays(ctx)
    centres = []
    for label, fid, img in out:
        red = colour_mask(img[40:], FRONTIER_COLOR)  # below the id box
        ys, xs = np.nonzero(red)
        assert len(ys) > 20, label
        centres.append((xs.mean(), ys.mean() + 40))
        f = next(f for f in ctx.frontiers if f.id == fid)
        px, py = canvas.cell_px(*f.centroid)
        assert abs(xs.mean() - px) < 15 and abs(ys.mean() + 40 - py) < 15
    east, north, west = centres
    assert east[0] > north[0] > west[0]
    assert north[1] < east[1]


def test_frontier_id_in_top_left_corner() -> None:
    ctx = make_context(2, 3)
    out, _ = arrays(ctx)
    for _, _, img in out:
        corner = img[:30, :140]
        assert colour_mask(corner, (255, 255, 255)).sum() > 500
        assert colour_mask(corner, FRONTIER_COLOR).sum() > 50
    # the labels differ (different ids drawn)
    assert not np.array_equal(out[0][2][:30, :140], out[1][2][:30, :140])


def test_robots_drawn_with_heading_ticks() -> None:
    ctx = make_context(3, 3)  # robot i has yaw i * 90 deg: east, north, west
    out, canvas = arrays(ctx)
    img = out[0][2]
    radius = max(8, int(round(0.022 * 512)))
    for robot in ctx.robots:
        px, py = canvas.world_px(robot.pose.x, robot.pose.y)
        cx, cy = int(round(px)), int(round(py))
        ring = img[cy - radius + 3 : cy + radius - 2, cx - radius + 3 : cx + radius - 2]
        assert colour_mask(ring, (255, 255, 255)).mean() > 0.4  # white disc
        dx, dy = math.cos(robot.pose.yaw), -math.sin(robot.pose.yaw)
        ahead = img[int(round(cy + dy * radius * 1.6)), int(round(cx + dx * radius * 1.6))]
        behind = img[int(round(cy - dy * radius * 1.6)), int(round(cx - dx * radius * 1.6))]
        assert ahead.max() < 60, robot.robot_id  # the black tick
        assert behind.min() > 60, robot.robot_id


def test_obstacle_map_shows_geometry_only() -> None:
    ctx = make_context(2, 3)
    sem, canvas = arrays(ctx, map_mode="semantic")
    obs, _ = arrays(ctx, map_mode="obstacle")
    px, py = canvas.world_px(0.5, 1.5)  # open floor, away from robots and labels
    assert tuple(obs[0][2][int(py), int(px)]) == FREE_COLOR
    assert tuple(sem[0][2][int(py), int(px)]) == (170, 160, 150)
    assert colour_mask(obs[0][2], CATEGORY_COLORS["nightstand"]).sum() == 0
    assert sem[0][2].shape == obs[0][2].shape  # same layout


def test_composite_has_all_frontiers_on_one_image() -> None:
    ctx = make_context(2, 5)
    out, canvas = arrays(ctx, image_mode="composite")
    assert len(out) == 1 and out[0][1] is None
    img = out[0][2]
    red = colour_mask(img, FRONTIER_COLOR)
    for f in ctx.frontiers:
        px, py = canvas.cell_px(*f.centroid)
        win = red[max(0, int(py) - 8) : int(py) + 8, max(0, int(px) - 8) : int(px) + 8]
        assert win.any(), f.id


def test_target_drawn_and_image_size_configurable() -> None:
    ctx = make_context(2, 3)
    add_target(ctx, 2.0, -1.5)
    out, canvas = arrays(ctx, max_image_px=256)
    img = out[0][2]
    assert max(img.shape[:2]) == 256
    ys, xs = np.nonzero(colour_mask(img, TARGET_COLOR))
    px, py = canvas.world_px(2.0, -1.5)
    assert len(ys) > 0 and abs(xs.mean() - px) < 8 and abs(ys.mean() - py) < 8


def test_cap_keeps_largest_frontiers() -> None:
    ctx = make_context(2, 7)
    smallest = min(ctx.frontiers, key=lambda f: (f.size, -f.id))
    visual = render_visual_prompt(ctx, VlmConfig(), max_frontiers=6)
    assert len(visual.images) == 6
    assert smallest.id not in [f.id for f in visual.frontiers]
    assert [f.id for f in visual.frontiers] == sorted(f.id for f in visual.frontiers)


@pytest.mark.parametrize("fmt", ["png", "jpeg"])
def test_encoding_is_valid_and_deterministic(fmt: str) -> None:
    ctx = make_context(2, 3)
    a = render_visual_prompt(ctx, VlmConfig(image_format=fmt))
    b = render_visual_prompt(ctx, VlmConfig(image_format=fmt))
    assert [im.data for im in a.images] == [im.data for im in b.images]
    for im in a.images:
        pil = Image.open(io.BytesIO(im.data))
        assert pil.format == fmt.upper() and pil.size == (im.width, im.height)
        assert im.data_url().startswith(f"data:image/{fmt};base64,")
    assert 0.5 <= a.scale_bar_m <= 5.0
    assert a.metres_per_pixel == pytest.approx(0.05 * (a.crop[3] - a.crop[2]) / 512, rel=0.01)


def test_bad_modes_are_input_errors() -> None:
    ctx = make_context(2, 3)
    for field, value in (("map_mode", "depth"), ("image_mode", "grid"), ("image_format", "gif")):
        with pytest.raises(InputError, match=f"vlm.{field}"):
            render_visual_prompt(ctx, VlmConfig(**{field: value}))


# --------------------------------------------------------------------------- textual prompt
def test_prompt_file_is_packaged_with_all_sections() -> None:
    sections = load_sections()
    for name in ("system", "user", "repair", "map:semantic", "map:obstacle", "images:per_frontier"):
        assert sections[name].strip()
    pyproject = (Path(__file__).resolve().parents[1] / "pyproject.toml").read_text()
    assert "planning/vlm/prompt.md" in pyproject
    with pytest.raises(KeyError, match="no_such"):
        fill("a {no_such} b", {})
    assert fill('{"robot_0": 1} {x}', {"x": "y"}) == '{"robot_0": 1} y'


@pytest.mark.parametrize("n", [1, 2, 3])
def test_text_is_written_for_n_robots(n: int) -> None:
    ctx = make_context(n, 4)
    visual = render_visual_prompt(ctx, VlmConfig())
    msgs = build_messages(ctx, visual, robot_distances(ctx, visual.frontiers))
    system = msgs[0]["content"]
    user = msgs[1]["content"][0]["text"]
    for text in (system, user):
        assert not PLACEHOLDER.search(text), PLACEHOLDER.search(text)
        assert not re.search(r"\btwo robots?\b", text, re.IGNORECASE)
        if n != 2:
            assert "2 robots" not in text
    team = "1 robot" if n == 1 else f"{n} robots"
    assert f"team of {team}" in system
    assert f"Robots ({n}):" in user
    for i in range(n):
        assert f'"robot_{i}": "frontier_<id>"' in system
        assert f"- robot_{i} (R{i}): at x=" in user
    assert f'"robot_{n}"' not in system
    for f in visual.frontiers:
        assert f"- frontier_{f.id}: {f.size} cells" in user
    assert "Find a bed" in system
    # images follow the text, each after its label
    parts = msgs[1]["content"][1:]
    assert [p["type"] for p in parts] == ["text", "image_url"] * len(visual.images)
    assert parts[0]["text"] == f"frontier_{visual.frontiers[0].id}:"


def test_robot_state_and_distances_in_text() -> None:
    from conav.core.interfaces import Goal

    ctx = make_context(2, 3, previous=[Goal((3.9, 0.0), "frontier", 0), Goal((0.0, 2.9), "frontier", 1)])
    ctx.robots[1].stuck = True
    ctx.robots[0].reached_goal = True
    visual = render_visual_prompt(ctx, VlmConfig())
    dist = robot_distances(ctx, visual.frontiers)
    assert dist.shape == (2, 3) and np.isfinite(dist).all()
    # the west opening is closer to robot 0 (x=-1) than to robot 1 (x=0)
    west = [f.id for f in visual.frontiers].index(2)
    assert dist[0, west] < dist[1, west]
    user = build_messages(ctx, visual, dist)[1]["content"][0]["text"]
    assert "current goal (frontier) at x=3.90 m, y=0.00 m, reached" in user
    assert "it is stuck" in user
    assert f"robot_0 {dist[0, west]:.1f} m" in user
    assert "heading east" in user and "heading north" in user


def test_map_and_image_descriptions_follow_modes() -> None:
    ctx = make_context(2, 3)
    for map_mode, image_mode, phrase in (
        ("semantic", "per_frontier", "colour top-view map"),
        ("obstacle", "composite", "only geometry"),
    ):
        visual = render_visual_prompt(ctx, VlmConfig(map_mode=map_mode, image_mode=image_mode))
        system = build_messages(ctx, visual, robot_distances(ctx, visual.frontiers))[0]["content"]
        assert phrase in system
        assert ("one map image with all candidate frontiers" in system) == (image_mode == "composite")


def test_repair_quotes_error_and_logs_drop_images() -> None:
    ctx = make_context(2, 3)
    visual = render_visual_prompt(ctx, VlmConfig())
    msgs = build_messages(ctx, visual, robot_distances(ctx, visual.frontiers))
    rep = repair_messages(msgs, "oops", "missing robot_1", 2, [0, 1, 2])
    assert rep[:2] == msgs and rep[2] == {"role": "assistant", "content": "oops"}
    assert (
        "missing robot_1" in rep[3]["content"] and "frontier_0, frontier_1, frontier_2" in rep[3]["content"]
    )
    assert not PLACEHOLDER.search(rep[3]["content"])
    assert "base64" not in str(text_only(rep))


def test_compass() -> None:
    assert [compass(a) for a in (0.0, math.pi / 2, math.pi, -math.pi / 2, math.pi / 4)] == [
        "east",
        "north",
        "west",
        "south",
        "north-east",
    ]


def test_robots_at_one_spot_are_drawn_apart() -> None:
    from conav.core.types import Pose

    ctx = make_context(3, 3)
    apart, canvas = arrays(ctx)
    radius = max(8, int(round(0.022 * 512)))

    def white_near(img: np.ndarray, x: float, y: float, r: float) -> int:
        ys, xs = np.nonzero(colour_mask(img, (255, 255, 255)))
        return int((np.hypot(xs - x, ys - y) <= r).sum())

    px0, py0 = canvas.world_px(ctx.robots[0].pose.x, ctx.robots[0].pose.y)
    one_disc = white_near(apart[0][2], px0, py0, radius)
    assert one_disc > 80
    for robot in ctx.robots:
        robot.pose = Pose(0.5, 1.5, 0.0)
    together, canvas = arrays(ctx)
    px, py = canvas.world_px(0.5, 1.5)
    assert white_near(together[0][2], px, py, radius) < 1.3 * one_disc
    # three whole discs around the spot, not one on top of the other
    assert white_near(together[0][2], px, py, 4 * radius) > 2.6 * one_disc
