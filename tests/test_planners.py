"""Classical global planners on small synthetic maps: de-confliction, choices, fallbacks, determinism."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from conav.core.config import TeamConfig
from conav.core.geometry import MapGeometry
from conav.core.interfaces import (
    Assignment,
    Frontier,
    GlobalPlanner,
    Goal,
    MapSnapshot,
    PlanningContext,
    RobotState,
)
from conav.core.types import Pose
from conav.planning.classical import assign_by_scores
from conav.planning.geodesic import traversible_grid
from conav.planning.registry import PLANNERS

RES = 0.05
FRONTIER_PLANNERS = ("greedy", "cost_utility", "hungarian")


def make_snapshot(obstacle: np.ndarray, explored: np.ndarray | None = None) -> MapSnapshot:
    rows, cols = obstacle.shape
    explored = np.ones_like(obstacle) if explored is None else explored
    rr, cc = np.nonzero(explored)
    bbox = (int(rr.min()), int(rr.max()) + 1, int(cc.min()), int(cc.max()) + 1) if len(rr) else None
    return MapSnapshot(
        geometry=MapGeometry(0.0, 0.0, RES, rows, cols),
        obstacle=obstacle,
        explored=explored,
        floor=explored & ~obstacle,
        topview=np.zeros((rows, cols, 3), np.uint8),
        category=np.full((rows, cols), -1, np.int16),
        categories=(),
        known_bbox=bbox,
    )


def frontier(fid: int, cell: tuple[int, int], size: int = 20) -> Frontier:
    x, y = (cell[1] + 0.5) * RES, (cell[0] + 0.5) * RES
    cells = np.array([cell], dtype=np.int64)
    return Frontier(fid, cells, size, (float(cell[0]), float(cell[1])), cell, (x, y))


def robot_at(rid: int, cell: tuple[int, int]) -> RobotState:
    return RobotState(rid, Pose((cell[1] + 0.5) * RES, (cell[0] + 0.5) * RES, 0.0))


def context(
    snap: MapSnapshot,
    frontiers: list[Frontier],
    robots: list[RobotState],
    seed: int = 0,
    events: set[str] | None = None,
    previous: Assignment | None = None,
) -> PlanningContext:
    return PlanningContext(
        step=0,
        target_category="chair",
        map=snap,
        frontiers=frontiers,
        robots=robots,
        previous=previous,
        events={"start"} if events is None else events,
        traversible=traversible_grid(snap, 0.2),
        rng=np.random.default_rng(seed),
    )


def config(name: str, robots: int = 2, cu_lambda: float = 1.0) -> TeamConfig:
    cfg = TeamConfig(robots=robots)
    cfg.planner.name = name
    cfg.planner.cu_lambda = cu_lambda
    return cfg


def open_room(n: int = 100) -> np.ndarray:
    obstacle = np.zeros((n, n), bool)
    obstacle[0, :] = obstacle[-1, :] = obstacle[:, 0] = obstacle[:, -1] = True
    return obstacle


def cell_of(snap: MapSnapshot, xy: tuple[float, float]) -> tuple[int, int]:
    r, c = snap.geometry.world_to_cell(xy[0], xy[1])
    return int(r), int(c)


# --------------------------------------------------------------------------- assign_by_scores
def brute_force(scores: np.ndarray) -> tuple[int, float]:
    """Most feasible pairs, then the largest total, over every partial injective assignment."""
    rows, cols = scores.shape
    best = (0, 0.0)
    for perm in itertools.permutations(range(cols + rows), rows):
        pairs = [(r, c) for r, c in enumerate(perm) if c < cols and np.isfinite(scores[r, c])]
        value = (len(pairs), sum(float(scores[r, c]) for r, c in pairs))
        if value[0] > best[0] or (value[0] == best[0] and value[1] > best[1] + 1e-12):
            best = value
    return best


def test_optimal_assignment_matches_brute_force() -> None:
    rng = np.random.default_rng(3)
    for _ in range(60):
        rows, cols = int(rng.integers(1, 4)), int(rng.integers(1, 5))
        scores = rng.normal(size=(rows, cols))
        scores[rng.random((rows, cols)) < 0.25] = -np.inf
        chosen = assign_by_scores(scores, "optimal")
        used = [c for c in chosen if c is not None]
        assert len(used) == len(set(used))
        got = (len(used), sum(float(scores[r, c]) for r, c in enumerate(chosen) if c is not None))
        want = brute_force(scores)
        assert got[0] == want[0]
        assert got[1] == pytest.approx(want[1], abs=1e-9)


def test_greedy_assignment_takes_best_pair_first_and_differs_from_optimal() -> None:
    scores = np.array([[10.0, 9.0], [9.0, 0.0]])
    assert assign_by_scores(scores, "greedy") == [0, 1]
    assert assign_by_scores(scores, "optimal") == [1, 0]


def test_assignment_never_uses_infeasible_pairs() -> None:
    scores = np.array([[-np.inf, 1.0], [-np.inf, 2.0], [-np.inf, -np.inf]])
    for method in ("greedy", "optimal"):
        chosen = assign_by_scores(scores, method)
        assert chosen == [None, 1, None]


# --------------------------------------------------------------------------- planners
def make_planner(cfg: TeamConfig) -> GlobalPlanner:
    # straight from the registry: importing conav.planning.classical registered the planners
    return PLANNERS.get(cfg.planner.name)(cfg)


def test_registry_has_classical_planners() -> None:
    for name in ("greedy", "cost_utility", "hungarian", "random", "random_explored", "nearest"):
        assert name in PLANNERS
        assert make_planner(config(name)).name == name


@pytest.mark.parametrize("name", FRONTIER_PLANNERS)
def test_robots_never_share_a_frontier_while_enough_exist(name: str) -> None:
    snap = make_snapshot(open_room())
    frontiers = [
        frontier(i, c, size=10 + 5 * i) for i, c in enumerate([(10, 10), (12, 14), (80, 80), (50, 90)])
    ]
    # all three robots close to the same two frontiers
    robots = [robot_at(0, (20, 20)), robot_at(1, (22, 24)), robot_at(2, (26, 26))]
    out = make_planner(config(name, robots=3)).assign(context(snap, frontiers, robots))
    ids = [g.frontier_id for g in out.goals]
    assert all(g.kind == "frontier" for g in out.goals)
    assert len(set(ids)) == 3
    assert out.info["planner"] == name
    assert "fallback" not in out.info


def test_random_planner_gives_distinct_goals() -> None:
    snap = make_snapshot(open_room())
    robots = [robot_at(0, (50, 50)), robot_at(1, (50, 50))]
    out = make_planner(config("random")).assign(context(snap, [frontier(0, (10, 10))], robots))
    assert all(g.kind == "sample" for g in out.goals)
    assert out.goals[0].xy != out.goals[1].xy


def test_greedy_picks_geodesically_nearest() -> None:
    obstacle = open_room()
    obstacle[40, 1:90] = True  # a wall with a gap at the east end
    snap = make_snapshot(obstacle)
    # frontier 0 is 0.75 m away in a straight line but behind the wall; frontier 1 is 2 m away in the open
    frontiers = [frontier(0, (45, 20)), frontier(1, (30, 60))]
    robots = [robot_at(0, (30, 20))]
    out = make_planner(config("greedy", robots=1)).assign(context(snap, frontiers, robots))
    assert out.goals[0].frontier_id == 1
    costs = out.info["costs_m"]
    assert costs[0][0] > 4.0 and costs[0][1] == pytest.approx(2.0, abs=0.15)


def test_greedy_orders_robots_by_globally_smallest_distance() -> None:
    snap = make_snapshot(open_room())
    # robot 1 is closest to frontier 0 and gets it, although robot 0 also has frontier 0 as its nearest
    frontiers = [frontier(0, (50, 50)), frontier(1, (50, 80))]
    robots = [robot_at(0, (50, 30)), robot_at(1, (50, 59))]
    out = make_planner(config("greedy")).assign(context(snap, frontiers, robots))
    assert [g.frontier_id for g in out.goals] == [1, 0]


def test_cost_utility_trade_off_flips_with_lambda() -> None:
    snap = make_snapshot(open_room(160))
    # big frontier 5 m away (U = 5 m), small one 1 m away (U = 0.5 m): big wins iff lambda < 1.125
    frontiers = [frontier(0, (20, 120), size=100), frontier(1, (20, 40), size=10)]
    robots = [robot_at(0, (20, 20))]
    low = make_planner(config("cost_utility", 1, cu_lambda=0.5)).assign(context(snap, frontiers, robots))
    high = make_planner(config("cost_utility", 1, cu_lambda=2.0)).assign(context(snap, frontiers, robots))
    assert low.goals[0].frontier_id == 0
    assert high.goals[0].frontier_id == 1


def test_hungarian_beats_greedy_on_total_score() -> None:
    snap = make_snapshot(open_room(200))
    # robot 0 sits next to frontier 0; robot 1 is far from both. Greedy gives robot 0 frontier 0, then
    # robot 1 frontier 1 far away; the optimum sends robot 0 to frontier 1 (close to it as well).
    frontiers = [frontier(0, (100, 100), size=20), frontier(1, (100, 125), size=20)]
    robots = [robot_at(0, (100, 110)), robot_at(1, (100, 10))]
    greedy = make_planner(config("cost_utility")).assign(context(snap, frontiers, robots))
    optimal = make_planner(config("hungarian")).assign(context(snap, frontiers, robots))

    def total(a: Assignment) -> float:
        return sum(-a.info["costs_m"][i][g.frontier_id] for i, g in enumerate(a.goals))

    assert [g.frontier_id for g in greedy.goals] == [0, 1]
    assert [g.frontier_id for g in optimal.goals] == [1, 0]
    assert total(optimal) > total(greedy) + 0.5


@pytest.mark.parametrize("name", FRONTIER_PLANNERS)
def test_no_frontiers_three_robots_sample_explored_free_space(name: str) -> None:
    obstacle = open_room()
    explored = np.zeros_like(obstacle)
    explored[20:70, 20:70] = True
    snap = make_snapshot(obstacle, explored)
    robots = [robot_at(i, (40 + 3 * i, 40)) for i in range(3)]
    out = make_planner(config(name, robots=3)).assign(context(snap, [], robots, seed=5))
    assert len(out.goals) == 3
    assert out.info["fallback"] == "no_frontiers"
    for g in out.goals:
        assert g.kind == "sample"
        r, c = cell_of(snap, g.xy)
        assert snap.explored[r, c] and not snap.obstacle[r, c]
    assert len({g.xy for g in out.goals}) == 3


@pytest.mark.parametrize("name", FRONTIER_PLANNERS)
def test_one_frontier_three_robots_share_it(name: str) -> None:
    snap = make_snapshot(open_room())
    robots = [robot_at(i, (30 + 10 * i, 30)) for i in range(3)]
    out = make_planner(config(name, robots=3)).assign(context(snap, [frontier(7, (70, 70))], robots))
    assert [g.frontier_id for g in out.goals] == [7, 7, 7]
    assert out.info["fallback"] == "shared_frontier"
    assert len(out.info["robot_fallback"]) == 2


@pytest.mark.parametrize("name", (*FRONTIER_PLANNERS, "nearest"))
def test_unreachable_frontier_is_skipped(name: str) -> None:
    obstacle = open_room()
    obstacle[5:25, 5] = obstacle[5:25, 25] = obstacle[5, 5:26] = obstacle[25, 5:26] = True  # closed box
    snap = make_snapshot(obstacle)
    frontiers = [frontier(0, (15, 15), size=200), frontier(1, (80, 80), size=5)]  # 0 inside the box
    robots = [robot_at(0, (30, 30))]
    out = make_planner(config(name, robots=1)).assign(context(snap, frontiers, robots))
    assert out.goals[0].frontier_id == 1
    assert out.info["costs_m"][0][0] is None


def test_frontier_planner_falls_back_when_all_frontiers_unreachable() -> None:
    obstacle = open_room()
    obstacle[5:25, 5] = obstacle[5:25, 25] = obstacle[5, 5:26] = obstacle[25, 5:26] = True
    snap = make_snapshot(obstacle)
    robots = [robot_at(0, (60, 60)), robot_at(1, (62, 60))]
    out = make_planner(config("greedy")).assign(context(snap, [frontier(0, (15, 15))], robots))
    assert out.info["fallback"] == "no_reachable_frontier"
    assert all(g.kind == "sample" for g in out.goals)


def test_stuck_robot_is_not_sent_back_to_its_frontier() -> None:
    snap = make_snapshot(open_room())
    frontiers = [frontier(0, (50, 62)), frontier(1, (50, 90))]
    robot = robot_at(0, (50, 50))
    first = make_planner(config("greedy", 1)).assign(context(snap, frontiers, [robot]))
    assert first.goals[0].frontier_id == 0
    robot.goal, robot.stuck = first.goals[0], True
    again = make_planner(config("greedy", 1)).assign(context(snap, frontiers, [robot], events={"stuck"}))
    assert again.goals[0].frontier_id == 1


@pytest.mark.parametrize("name", FRONTIER_PLANNERS)
def test_previous_frontier_is_kept_unless_clearly_worse(name: str) -> None:
    snap = make_snapshot(open_room(160))
    frontiers = [frontier(0, (80, 140), size=20), frontier(1, (80, 30), size=20)]  # 3.0 m and 2.5 m
    robots = [robot_at(0, (80, 80))]
    fresh = make_planner(config(name, 1)).assign(context(snap, frontiers, robots))
    assert fresh.goals[0].frontier_id == 1
    # robot 0 was going to a point 0.3 m from frontier 0's target: it keeps going there
    previous = Assignment([Goal(((140 + 0.5) * RES, (86 + 0.5) * RES), kind="frontier", frontier_id=9)])
    kept = make_planner(config(name, 1)).assign(
        context(snap, frontiers, robots, events={"vanished"}, previous=previous)
    )
    assert kept.goals[0].frontier_id == 0
    cfg = config(name, 1)
    cfg.planner.options["keep_bonus"] = 0.0
    unkept = make_planner(cfg).assign(
        context(snap, frontiers, robots, events={"vanished"}, previous=previous)
    )
    assert unkept.goals[0].frontier_id == 1


@pytest.mark.parametrize("name", FRONTIER_PLANNERS)
def test_frontier_the_robot_stands_at_is_not_given_again(name: str) -> None:
    snap = make_snapshot(open_room())
    frontiers = [frontier(0, (50, 52)), frontier(1, (50, 90))]  # 0 is 0.1 m from the robot
    out = make_planner(config(name, 1)).assign(context(snap, frontiers, [robot_at(0, (50, 50))]))
    assert out.goals[0].frontier_id == 1
    # ... unless it is the only one
    only = make_planner(config(name, 1)).assign(context(snap, frontiers[:1], [robot_at(0, (50, 50))]))
    assert only.goals[0].frontier_id == 0


@pytest.mark.parametrize("name", ("random", "random_explored", *FRONTIER_PLANNERS))
def test_deterministic_with_seeded_rng(name: str) -> None:
    obstacle = open_room()
    explored = np.zeros_like(obstacle)
    explored[10:90, 10:60] = True
    snap = make_snapshot(obstacle, explored)
    robots = [robot_at(0, (30, 30)), robot_at(1, (40, 40))]
    frontiers = [] if name in FRONTIER_PLANNERS else [frontier(0, (50, 50))]
    a = make_planner(config(name)).assign(context(snap, frontiers, robots, seed=11))
    b = make_planner(config(name)).assign(context(snap, frontiers, robots, seed=11))
    c = make_planner(config(name)).assign(context(snap, frontiers, robots, seed=12))
    assert [g.xy for g in a.goals] == [g.xy for g in b.goals]
    assert [g.xy for g in a.goals] != [g.xy for g in c.goals]


def test_random_samples_stay_in_the_robots_component() -> None:
    obstacle = np.zeros((120, 120), bool)
    obstacle[20:60, 20] = obstacle[20:60, 60] = obstacle[20, 20:61] = obstacle[60, 20:61] = True
    snap = make_snapshot(obstacle)
    robots = [robot_at(0, (40, 40))]
    planner = make_planner(config("random", 1))
    for seed in range(10):
        goal = planner.assign(context(snap, [], robots, seed=seed)).goals[0]
        r, c = cell_of(snap, goal.xy)
        assert 20 < r < 60 and 20 < c < 60


def test_random_keeps_goal_between_periodic_replans() -> None:
    snap = make_snapshot(open_room())
    robots = [robot_at(0, (30, 30)), robot_at(1, (60, 60))]
    planner = make_planner(config("random"))
    first = planner.assign(context(snap, [], robots, seed=1))
    # another robot reached its goal: robot 0 (not at its goal) keeps it, robot 1 (at it) gets a new one
    robots[1] = RobotState(1, Pose(first.goals[1].xy[0], first.goals[1].xy[1], 0.0))
    second = planner.assign(context(snap, [], robots, seed=2, events={"reached"}, previous=first))
    assert second.goals[0] == first.goals[0]
    assert second.goals[1] != first.goals[1]
    assert second.info["kept"] == [0]
    third = planner.assign(context(snap, [], robots, seed=3, events={"periodic"}, previous=second))
    assert third.goals[0] != first.goals[0]
    assert third.info["kept"] == []


def test_distance_costs_are_metres() -> None:
    snap = make_snapshot(open_room())
    out = make_planner(config("greedy", 1)).assign(
        context(snap, [frontier(0, (50, 90))], [robot_at(0, (50, 30))])
    )
    assert out.info["costs_m"][0][0] == pytest.approx(3.0, abs=0.1)
    assert math.isclose(out.goals[0].xy[0], 90.5 * RES)


# --------------------------------------------------------------------------- geodesic helpers
def test_distance_field_metres_crop_and_walls() -> None:
    from conav.planning.geodesic import compute_field, crop_box, distance_from

    trav = np.ones((100, 100), bool)
    full = distance_from(trav, (50, 50), RES)
    assert full[50, 70] == pytest.approx(1.0, abs=0.03)
    assert full[50 + 14, 50 + 14] == pytest.approx(14 * math.sqrt(2) * RES, rel=0.05)
    trav[40, 10:90] = False  # a wall with both ends open
    box = crop_box(trav.shape, (30, 60, 30, 70), margin=5, include=[(50, 50)])
    cropped = compute_field(trav, (50, 50), RES, box)
    assert box == (25, 65, 25, 75)
    # the crop cuts the way around the wall: the cell behind it is unreachable inside the crop
    assert math.isinf(cropped.value((35, 50)))
    assert math.isinf(cropped.value((90, 90)))  # outside the crop
    around = compute_field(trav, (50, 50), RES)
    assert 4.0 < around.value((35, 50)) < 6.0
    narrow = compute_field(trav, (50, 50), RES, max_dist=1.0)
    assert math.isfinite(narrow.value((50, 65))) and math.isinf(narrow.value((50, 90)))


def test_clearance_slows_paths_near_walls_only() -> None:
    from conav.planning.geodesic import compute_field

    trav = np.ones((60, 60), bool)
    trav[:, :5] = False
    plain = compute_field(trav, (30, 40), RES)
    slow = compute_field(trav, (30, 40), RES, clearance=0.25)
    assert slow.value((30, 30)) == pytest.approx(plain.value((30, 30)), abs=1e-6)  # open floor
    assert slow.value((30, 6)) > plain.value((30, 6)) + 0.05  # next to the wall


def _rooms_grid(rng: np.random.Generator, shape: tuple[int, int]) -> np.ndarray:
    """A traversible grid with random walls (horizontal and vertical runs) and blobs."""
    trav = np.ones(shape, bool)
    for _ in range(12):
        r, c = int(rng.integers(0, shape[0])), int(rng.integers(0, shape[1]))
        length = int(rng.integers(10, 60))
        if rng.random() < 0.5:
            trav[r, c : c + length] = False
        else:
            trav[r : r + length, c] = False
    for _ in range(20):
        r, c = int(rng.integers(0, shape[0] - 4)), int(rng.integers(0, shape[1] - 4))
        trav[r : r + 4, c : c + 4] = False
    return trav


def test_banded_march_of_a_window_is_the_march_of_the_whole_crop() -> None:
    """A march with a band covers only the window the band can reach; its values are bit for bit those
    of marching the whole crop, with and without the clearance speed (which is computed on the whole crop)."""
    from conav.planning import geodesic

    rng = np.random.default_rng(5)
    windowed = 0
    for k in range(24):
        trav = _rooms_grid(rng, (150, 190))
        n = int(rng.integers(1, 4))
        src = np.stack([rng.integers(40, 110, n), rng.integers(40, 150, n)], axis=1).astype(np.int64)
        trav[src[:, 0], src[:, 1]] = True
        band = float(rng.uniform(0.5, 2.5))
        clearance = 0.25 if k % 2 else 0.0
        whole = geodesic._march(trav, src, RES, band, clearance, window=False)
        part = geodesic._march(trav, src, RES, band, clearance)
        windowed += geodesic._band_window(trav.shape, src, RES, band) is not None
        assert np.array_equal(whole, part), (k, band, clearance)
        assert np.isfinite(whole).sum() > 10
    assert windowed >= 20  # the window was smaller than the crop, so the test compared something


def test_open_around_frees_the_robot_but_not_obstacles() -> None:
    from conav.planning.geodesic import inflate, open_around

    obstacle = np.zeros((30, 30), bool)
    obstacle[15, 18] = True
    trav = ~inflate(obstacle, 4)
    assert not trav[15, 15]
    opened = open_around(trav, obstacle, (15, 15), 4)
    assert opened[15, 15] and opened[15, 17] and not opened[15, 18]
    assert not trav[15, 15]  # the input is left alone


def test_field_cache_reuses_until_the_map_changes() -> None:
    from conav.planning.geodesic import FieldCache

    trav = np.ones((80, 80), bool)
    cache = FieldCache()
    a = cache.get(trav, (10, 10), RES)
    assert cache.get(trav, (10, 10), RES) is a
    trav[40, :] = False
    b = cache.get(trav, (10, 10), RES)
    assert b is not a and math.isinf(b.value((70, 10)))
    assert (cache.hits, cache.misses) == (1, 2)


def test_coarse_field_close_to_fine_and_keeps_walls() -> None:
    from conav.planning.geodesic import compute_field, inflate

    obstacle = np.zeros((120, 120), bool)
    obstacle[60, :100] = True  # a thin wall, open at the east end
    trav = ~inflate(obstacle, 4)
    fine = compute_field(trav, (20, 20), RES)
    coarse = compute_field(trav, (20, 20), RES, scale=2)
    both = np.isfinite(fine.values) & np.isfinite(coarse.values)
    assert both.sum() > 0.9 * np.isfinite(fine.values).sum()
    assert np.abs(fine.values[both] - coarse.values[both]).max() < 0.25
    assert np.isinf(coarse.values[~trav]).all()  # blocked cells stay blocked
    # the way round the wall is kept (no short cut through it)
    assert coarse.value((80, 20)) > 8.0


def test_boxed_in_robot_is_planned_for_on_a_tighter_margin() -> None:
    obstacle = open_room()
    obstacle[49:52, 1:99] = True
    obstacle[49:52, 46:54] = False  # a 0.4 m gap: shut by the 0.2 m inflation, open to a 0.15 m one
    snap = make_snapshot(obstacle)
    out = make_planner(config("greedy", 1)).assign(
        context(snap, [frontier(0, (80, 50))], [robot_at(0, (20, 50))])
    )
    assert out.goals[0].frontier_id == 0
    assert out.info["fallback"] == "squeezed"
    assert 2.5 < out.info["costs_m"][0][0] < 3.5
