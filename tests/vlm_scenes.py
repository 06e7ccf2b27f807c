"""Synthetic planning contexts for the VLM and semantic planner tests (no simulator, no mapping)."""

from __future__ import annotations

import math

import numpy as np

from conav.core.geometry import MapGeometry
from conav.core.interfaces import Frontier, Goal, MapSnapshot, PlanningContext, RobotState, TargetObject
from conav.core.types import Pose

CATEGORIES = ("chair", "table", "bed", "nightstand", "toilet", "sink", "sofa", "tv_monitor", "plant")
CATEGORY_COLORS = {
    "chair": (200, 60, 60),
    "table": (150, 100, 50),
    "bed": (60, 60, 200),
    "nightstand": (90, 90, 160),
    "toilet": (230, 230, 250),
    "sink": (200, 200, 230),
    "sofa": (60, 160, 60),
    "tv_monitor": (20, 20, 20),
    "plant": (40, 200, 40),
}


def make_snapshot(size_m: float = 24.0, resolution: float = 0.05) -> MapSnapshot:
    """A 480x480 team map with an explored 8 m x 6 m room (walls) centred on the origin."""
    g = MapGeometry.centred(0.0, 0.0, size_m, resolution)
    rows, cols = g.shape
    explored = np.zeros((rows, cols), bool)
    obstacle = np.zeros((rows, cols), bool)
    (r0,), (c0,) = (np.atleast_1d(v) for v in g.world_to_cell(-4.0, -3.0))
    (r1,), (c1,) = (np.atleast_1d(v) for v in g.world_to_cell(4.0, 3.0))
    explored[r0:r1, c0:c1] = True
    obstacle[r0:r1, c0] = obstacle[r0:r1, c1 - 1] = True
    obstacle[r0, c0:c1] = obstacle[r1 - 1, c0:c1] = True
    # doorways in the east and north walls, and an opening to the west
    mid_r, mid_c = (r0 + r1) // 2, (c0 + c1) // 2
    obstacle[mid_r - 10 : mid_r + 10, c1 - 1] = False
    obstacle[r1 - 1, mid_c - 10 : mid_c + 10] = False
    obstacle[mid_r - 15 : mid_r + 15, c0] = False
    floor = explored & ~obstacle
    topview = np.zeros((rows, cols, 3), np.uint8)
    topview[explored] = (170, 160, 150)
    topview[obstacle] = (110, 110, 110)
    category = np.full((rows, cols), -1, np.int16)
    snap = MapSnapshot(
        geometry=g,
        obstacle=obstacle,
        explored=explored,
        floor=floor,
        topview=topview,
        category=category,
        categories=CATEGORIES,
        targets=[],
        known_bbox=(int(r0), int(r1), int(c0), int(c1)),
    )
    return snap


def place_object(snap: MapSnapshot, name: str, x: float, y: float, half: float = 0.3) -> None:
    """Mark a square object of category ``name`` centred at (x, y) on the category and colour layers."""
    g = snap.geometry
    ra, ca = g.world_to_cell(x - half, y - half)
    rb, cb = g.world_to_cell(x + half, y + half)
    sl = (slice(int(ra), int(rb) + 1), slice(int(ca), int(cb) + 1))
    snap.category[sl] = CATEGORIES.index(name)
    snap.topview[sl] = CATEGORY_COLORS[name]
    snap.explored[sl] = True


def frontier_at(fid: int, snap: MapSnapshot, x0: float, y0: float, x1: float, y1: float) -> Frontier:
    """A straight frontier from (x0, y0) to (x1, y1), 5 cm cells."""
    g = snap.geometry
    n = max(2, int(math.hypot(x1 - x0, y1 - y0) / g.resolution) + 1)
    xs = np.linspace(x0, x1, n)
    ys = np.linspace(y0, y1, n)
    rr, cc = g.world_to_cell(xs, ys)
    cells = np.unique(np.stack([rr, cc], axis=1), axis=0).astype(np.int64)
    centroid = (float(cells[:, 0].mean()), float(cells[:, 1].mean()))
    mid = cells[len(cells) // 2]
    tx, ty = g.cell_to_world(mid[0], mid[1])
    return Frontier(
        id=fid,
        cells=cells,
        size=len(cells),
        centroid=centroid,
        target_cell=(int(mid[0]), int(mid[1])),
        target_xy=(float(tx), float(ty)),
    )


def make_context(
    num_robots: int = 2,
    num_frontiers: int = 3,
    step: int = 25,
    target: str = "bed",
    previous: list[Goal] | None = None,
    seed: int = 0,
) -> PlanningContext:
    """A context with ``num_robots`` robots in the room and up to 7 frontiers at its openings."""
    snap = make_snapshot()
    place_object(snap, "nightstand", 3.4, 2.4)
    place_object(snap, "chair", -3.3, -2.2)
    place_object(snap, "table", -3.3, -1.2, 0.4)
    specs = [
        (3.95, -0.45, 3.95, 0.45),  # east doorway
        (-0.45, 2.95, 0.45, 2.95),  # north doorway
        (-3.95, -0.7, -3.95, 0.7),  # west opening (largest)
        (2.0, -2.95, 2.6, -2.95),
        (-2.0, -2.95, -1.6, -2.95),
        (1.0, 2.95, 1.3, 2.95),
        (-1.5, 2.95, -1.2, 2.95),
    ]
    frontiers = [frontier_at(i, snap, *specs[i]) for i in range(min(num_frontiers, len(specs)))]
    robots = []
    for i in range(num_robots):
        pose = Pose(-1.0 + 1.0 * i, -0.5 + 0.3 * i, i * math.pi / 2)
        goal = previous[i] if previous is not None else None
        robots.append(RobotState(robot_id=i, pose=pose, goal=goal, path_length=2.0 * i))
    prev = None
    if previous is not None:
        from conav.core.interfaces import Assignment

        prev = Assignment(goals=list(previous), info={"source": "test"})
    return PlanningContext(
        step=step,
        target_category=target,
        map=snap,
        frontiers=frontiers,
        robots=robots,
        previous=prev,
        events={"periodic"},
        traversible=~snap.obstacle,
        rng=np.random.default_rng(seed),
    )


def add_target(ctx: PlanningContext, x: float, y: float) -> None:
    g = ctx.map.geometry
    r, c = g.world_to_cell(np.array([x, x + 0.1]), np.array([y, y + 0.1]))
    cells = np.stack([r, c], axis=1).astype(np.int64)
    ctx.map.targets.append(TargetObject(ctx.target_category, cells, (x, y), 3, 20, True, 0))
