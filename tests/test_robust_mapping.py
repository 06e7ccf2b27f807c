"""Mapping that survives noisy depth: free-space evidence clears false obstacles, real walls stay,
the outlier filter drops isolated and flying points, and depth holes leave no frontiers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from conav.core.config import FrontierConfig, MapConfig
from conav.core.geometry import MapGeometry
from conav.core.types import Pose
from conav.mapping.freespace import MIN_HIT_WEIGHT, range_weighted_hits
from conav.mapping.frontiers import extract_frontiers
from conav.mapping.team_map import TeamMap
from mapping_frames import K_DEFAULT, Box, Room, observation, render

GEO = MapGeometry.centred(0.0, 0.0, 24.0, 0.05)
PITCH = -math.radians(30)
ROOM = Room(x0=-10.0, x1=3.025, y0=-10.0, y1=10.0)
POSE = Pose(0.0, 0.0, 0.0)


def cell(x: float, y: float) -> tuple[int, int]:
    r, c = GEO.world_to_cell(x, y)
    return int(r), int(c)


def ghost_frame(room: Room = ROOM) -> np.ndarray:
    """Depth of the room with a fake 20 x 8 pixel blob 1 m ahead, 0.3 m above the floor (as flying
    pixels or noise make): the centre rays point 30 degrees down."""
    depth, _, _ = render(room, POSE, PITCH)
    depth[236:244, 310:330] = 1.0 / math.cos(PITCH)
    return depth


def test_later_views_clear_a_false_obstacle() -> None:
    cfg = MapConfig()
    tm = TeamMap(GEO, cfg, 1)
    tm.update(observation(ghost_frame(), pitch=PITCH), [], "chair")
    r, c = cell(1.0, 0.0)
    ghost = tm.obstacle[r - 3 : r + 4, c - 3 : c + 4]
    assert ghost.any()  # the ghost is first mapped as an obstacle
    clean, _, _ = render(ROOM, POSE, PITCH)
    tm.update(observation(clean, pitch=PITCH), [], "chair")
    assert tm.obstacle[r - 3 : r + 4, c - 3 : c + 4].any()  # one miss does not outweigh a hit
    for _ in range(2):
        tm.update(observation(clean, pitch=PITCH), [], "chair")
    assert not tm.obstacle[r - 3 : r + 4, c - 3 : c + 4].any()
    assert tm.obstacle[cell(3.0, 0.0)]  # the wall stays
    # without free-space evidence the map never forgets
    old = TeamMap(GEO, MapConfig(free_space_evidence=False), 1)
    old.update(observation(ghost_frame(), pitch=PITCH), [], "chair")
    for _ in range(3):
        old.update(observation(clean, pitch=PITCH), [], "chair")
    assert old.obstacle[r - 3 : r + 4, c - 3 : c + 4].any()


def test_a_real_obstacle_survives_many_views_and_noise() -> None:
    room = Room(
        x0=-10.0, x1=3.025, y0=-10.0, y1=10.0, boxes=[Box((1.5, -0.3, 0.0), (1.8, 0.3, 0.6), 2, (9, 9, 9))]
    )
    tm = TeamMap(GEO, MapConfig(), 1)
    rng = np.random.default_rng(0)
    for k in range(12):
        pose = Pose(-0.2 * (k % 3), 0.1 * (k % 4) - 0.15, 0.05 * (k % 5) - 0.1)
        depth, _, _ = render(room, pose, PITCH)
        depth = depth + rng.normal(0, 0.01, depth.shape).astype(np.float32) * (depth > 0)
        tm.update(observation(depth, pose=pose, pitch=PITCH), [], "chair")
        assert tm.obstacle[cell(1.55, 0.0)] and tm.obstacle[cell(1.55, 0.2)]
    assert tm.logodds.reshape(GEO.shape)[cell(1.55, 0.0)] >= MapConfig().logodds_max - 1e-6


def test_seen_through_cells_are_explored_floor_despite_holes() -> None:
    depth, _, _ = render(ROOM, POSE, PITCH)
    holes = depth.copy()
    holes[:, ::3] = 0.0  # every third column returns nothing
    holes[300:, 100:540:2] = 0.0
    maps = {}
    for evidence in (True, False):
        tm = TeamMap(GEO, MapConfig(free_space_evidence=evidence), 1, footprint_radius=0.18)
        tm.update(observation(holes, pitch=PITCH), [], "chair")
        maps[evidence] = tm
    # the cells between the robot and the wall, ahead of the blind cone, are all seen
    r0, c0 = cell(1.0, -0.3)
    r1, c1 = cell(2.8, 0.3)
    assert maps[True].explored[r0:r1, c0:c1].all() and maps[True].floor[r0:r1, c0:c1].all()
    assert not maps[False].explored[r0:r1, c0:c1].all()
    # the holes add no frontier: the frontiers are those of the hole-free frame (its field of view)
    whole = TeamMap(GEO, MapConfig(), 1, footprint_radius=0.18)
    whole.update(observation(depth, pitch=PITCH), [], "chair")
    cfg = FrontierConfig()
    with_holes = sum(f.size for f in extract_frontiers(maps[True].snapshot(), cfg))
    without = sum(f.size for f in extract_frontiers(whole.snapshot(), cfg))
    assert with_holes <= without * 1.1 + 5


@pytest.mark.parametrize("edges", ["flying", "span"])
def test_outlier_filter_drops_isolated_points_and_flying_pixels(edges: str) -> None:
    depth, _, _ = render(ROOM, POSE, PITCH)
    noisy = depth.copy()
    # three isolated points and a vertical streak of flying pixels between the camera and the wall
    for v, u in ((230, 100), (250, 500), (220, 320)):
        noisy[v, u] = noisy[v, u] * 0.6
    col = slice(400, 402)
    if edges == "span":  # "span" drops every pixel at a depth edge, even a smooth streak
        noisy[180:300, col] = noisy[180:300, col] * np.linspace(0.5, 0.95, 120, dtype=np.float32)[:, None]
    else:  # flying pixels as a sensor makes them: random mixtures of the two depths, no two alike
        mix = np.random.default_rng(3).uniform(0.5, 0.95, (120, 2)).astype(np.float32)
        noisy[180:300, col] = noisy[180:300, col] * mix
    plain = TeamMap(GEO, MapConfig(free_space_evidence=False), 1)
    filt = TeamMap(GEO, MapConfig(free_space_evidence=False, outlier_filter=True, outlier_edges=edges), 1)
    clean = TeamMap(GEO, MapConfig(free_space_evidence=False), 1)
    for tm, d in ((plain, noisy), (filt, noisy), (clean, depth)):
        tm.update(observation(d, pitch=PITCH), [], "chair")
    extra_plain = plain.obstacle & ~clean.obstacle
    extra_filt = filt.obstacle & ~clean.obstacle
    assert extra_plain.sum() >= 3
    assert extra_filt.sum() == 0
    # the wall is kept (a few edge cells may go)
    assert filt.obstacle.sum() >= 0.9 * clean.obstacle.sum()


def test_frame_cost_does_not_depend_on_the_map() -> None:
    """The free-space scan touches only cells within the camera range of the robot."""
    tm = TeamMap(GEO, MapConfig(), 1)
    depth, _, _ = render(ROOM, POSE, PITCH)
    tm.update(observation(depth, pitch=PITCH), [], "chair")
    changed = np.argwhere(tm.explored)
    x, y = GEO.cell_to_world(changed[:, 0], changed[:, 1])
    assert float(np.hypot(x, y).max()) < 5.5
    assert K_DEFAULT.width == 640


def test_bumps_in_space_seen_free_need_to_repeat() -> None:
    """A collision ahead of a robot in space the camera saw free many times (a scrape along a wall to
    its side) does not wall it in; in unseen space, or repeated, it is an obstacle."""
    clean, _, _ = render(ROOM, POSE, PITCH)
    tm = TeamMap(GEO, MapConfig(), 1)
    for _ in range(6):
        tm.update(observation(clean, pitch=PITCH), [], "chair")
    ahead = Pose(1.0, 0.0, 0.0)  # robot centre 1 m ahead: the patch lies 1.18-1.28 m from the start
    r, c = cell(1.22, 0.0)
    assert tm.floor[r, c] and not tm.obstacle[r, c]
    tm.mark_collision(ahead, 0.18, 0.25)
    assert not tm.obstacle[r, c]
    tm.mark_collision(ahead, 0.18, 0.25)
    assert tm.obstacle[r, c]
    fresh = TeamMap(GEO, MapConfig(), 1)
    fresh.mark_collision(ahead, 0.18, 0.25)
    assert fresh.obstacle[r, c]
    # without free-space evidence a bump is an obstacle for good
    old = TeamMap(GEO, MapConfig(free_space_evidence=False), 1)
    for _ in range(6):
        old.update(observation(clean, pitch=PITCH), [], "chair")
    old.mark_collision(ahead, 0.18, 0.25)
    assert old.obstacle[r, c]


def test_depth_noise_in_front_of_a_wall_is_no_obstacle_with_the_filter() -> None:
    depth, _, _ = render(ROOM, POSE, PITCH)
    # a thin spray: 5 % of the wall's pixels (3 m away) come back 4.5 cm short, into the cell in front
    spray = (np.random.default_rng(5).random(depth.shape) < 0.05) & (depth > 2.5)
    noisy = np.where(spray, depth * np.float32(0.985), depth).astype(np.float32)
    maps = {}
    for share in (0.0, 0.1):
        cfg = MapConfig(outlier_filter=True, outlier_front_share=share, outlier_edges="flying")
        tm = TeamMap(GEO, cfg, 1)
        tm.update(observation(noisy, pitch=PITCH), [], "chair")
        maps[share] = tm
    r0, c0 = cell(2.97, -0.4)
    r1, c1 = cell(2.99, 0.4)
    front = (slice(min(r0, r1), max(r0, r1) + 1), slice(c0, c1 + 1))
    thick, thin = int(maps[0.0].obstacle[front].sum()), int(maps[0.1].obstacle[front].sum())
    assert thick >= 10, thick  # without the rule the spray thickens the wall
    assert thin <= thick // 5, (thin, thick)
    for tm in maps.values():
        assert tm.obstacle[cell(3.0, 0.0)]  # the wall itself stays


def test_far_hits_weigh_less_than_near_ones() -> None:
    cells = np.array([7, 5, 5, 7], dtype=np.int64)
    x = np.array([3.0, 1.0, 3.0, 6.0])
    y = np.zeros(4)
    unique, weights = range_weighted_hits(cells, x, y, Pose(0.0, 0.0, 0.0), 1.5)
    assert unique.tolist() == [5, 7]
    assert weights.tolist() == pytest.approx([1.0, 0.25])  # each cell by its nearest point
    far = range_weighted_hits(np.array([9]), np.array([20.0]), np.zeros(1), Pose(0.0, 0.0, 0.0), 1.5)[1]
    assert far.tolist() == pytest.approx([MIN_HIT_WEIGHT])
    assert range_weighted_hits(cells, x, y, Pose(0.0, 0.0, 0.0), 0.0)[1].tolist() == [1.0, 1.0]
    # with the filter a far hit does not flip a cell that misses made free
    cfg = MapConfig(outlier_filter=True)
    tm = TeamMap(GEO, cfg, 1)
    flat = np.array([GEO.cols * 10 + 10])
    none = np.empty(0, np.int64)

    def frame(hits: np.ndarray, free: np.ndarray, weights: np.ndarray | None = None) -> None:
        tm._order += 1  # as update() counts frames
        tm._evidence(hits, free, weights)

    for _ in range(3):
        frame(none, flat)
    assert tm.logodds[flat[0]] == pytest.approx(3 * cfg.logodds_miss)
    frame(flat, none, np.array([0.25], np.float32))
    assert not tm.obstacle.reshape(-1)[flat[0]]
    frame(flat, none)  # without weights (the filter off) any hit makes an obstacle
    assert tm.obstacle.reshape(-1)[flat[0]]
