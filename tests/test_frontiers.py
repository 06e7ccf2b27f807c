from __future__ import annotations

import numpy as np

from conav.core.config import FrontierConfig
from conav.core.geometry import MapGeometry
from conav.core.interfaces import MapSnapshot
from conav.mapping.frontiers import extract_frontiers

GEO = MapGeometry(0.0, 0.0, 0.05, 100, 100)
CFG = FrontierConfig(min_size=8, obstacle_dilation=3, max_frontiers=6)


def snapshot(explored: np.ndarray, floor: np.ndarray, obstacle: np.ndarray) -> MapSnapshot:
    rows, cols = np.nonzero(explored)
    bbox = (int(rows.min()), int(rows.max()) + 1, int(cols.min()), int(cols.max()) + 1) if len(rows) else None
    return MapSnapshot(
        geometry=GEO,
        obstacle=obstacle,
        explored=explored,
        floor=floor,
        topview=np.zeros(GEO.shape + (3,), np.uint8),
        category=np.full(GEO.shape, -1, np.int16),
        categories=("chair",),
        known_bbox=bbox,
    )


def walled_room(openings: list[tuple[str, int, int]]) -> MapSnapshot:
    """Room rows/cols 20..59, walls on its border ring, floor inside; openings (side, start, stop)."""
    explored = np.zeros(GEO.shape, bool)
    explored[20:60, 20:60] = True
    obstacle = np.zeros(GEO.shape, bool)
    obstacle[20, 20:60] = obstacle[59, 20:60] = True
    obstacle[20:60, 20] = obstacle[20:60, 59] = True
    for side, a, b in openings:
        if side == "east":
            obstacle[a:b, 59] = False
        elif side == "north":
            obstacle[59, a:b] = False
        elif side == "west":
            obstacle[a:b, 20] = False
        else:
            obstacle[20, a:b] = False
    floor = explored & ~obstacle
    return snapshot(explored, floor, obstacle)


def test_one_opening_gives_one_frontier_at_the_opening() -> None:
    snap = walled_room([("east", 30, 51)])
    fr = extract_frontiers(snap, CFG)
    assert len(fr) == 1
    f = fr[0]
    assert f.id == 0
    assert np.all(f.cells[:, 1] == 59)
    # wall ends at rows 29 and 51 are dilated by 3 cells: rows 33..47 remain
    assert sorted(f.cells[:, 0].tolist()) == list(range(33, 48))
    assert f.size == 15 == len(f.cells)
    assert abs(f.centroid[0] - 40.0) < 1e-9 and abs(f.centroid[1] - 59.0) < 1e-9
    assert f.target_cell == (40, 59)
    x, y = GEO.cell_to_world(40, 59)
    assert f.target_xy == (float(x), float(y))


def test_two_openings_two_frontiers_largest_first() -> None:
    snap = walled_room([("east", 30, 45), ("north", 25, 50)])
    fr = extract_frontiers(snap, CFG)
    assert [f.id for f in fr] == [0, 1]
    assert [f.size for f in fr] == [19, 9]
    assert np.all(fr[0].cells[:, 0] == 59)  # north wall opening is the larger
    assert np.all(fr[1].cells[:, 1] == 59)


def test_min_size_threshold() -> None:
    cfg0 = FrontierConfig(min_size=8, obstacle_dilation=0)
    assert [f.size for f in extract_frontiers(walled_room([("east", 30, 38)]), cfg0)] == [8]
    assert extract_frontiers(walled_room([("east", 30, 37)]), cfg0) == []


def test_obstacles_near_the_boundary_suppress_frontiers() -> None:
    snap = walled_room([("east", 30, 51)])
    snap.obstacle[30:51, 57] = True  # a sofa along the opening, 2 cells inside
    snap.floor[30:51, 57] = False
    assert extract_frontiers(snap, CFG) == []
    cfg1 = FrontierConfig(min_size=8, obstacle_dilation=1)
    assert len(extract_frontiers(snap, cfg1)) == 1


def test_cap_keeps_the_largest() -> None:
    snap = walled_room([("east", 25, 41), ("north", 25, 56), ("west", 30, 51), ("south", 30, 48)])
    sizes_all = [f.size for f in extract_frontiers(snap, CFG)]
    assert sizes_all == [25, 15, 12, 10]
    capped = extract_frontiers(snap, CFG, max_frontiers=2)
    assert [f.size for f in capped] == sizes_all[:2]
    assert [f.id for f in capped] == [0, 1]
    cfg2 = FrontierConfig(min_size=8, obstacle_dilation=3, max_frontiers=3)
    assert [f.size for f in extract_frontiers(snap, cfg2)] == sizes_all[:3]


def test_target_cell_is_reachable_and_near_the_cluster() -> None:
    snap = walled_room([("east", 30, 51)])
    free = snap.floor & ~snap.obstacle
    cols = np.arange(100)[None, :]
    trav = free & (cols <= 55)
    island = np.zeros_like(trav)
    island[38:43, 57:59] = True  # traversible, nearer the frontier, but cut off from the robot
    trav |= island
    fr = extract_frontiers(snap, CFG, traversible=trav, robot_cells=[(40, 40)])
    assert len(fr) == 1
    r, c = fr[0].target_cell
    assert trav[r, c] and c == 55 and r == 40
    # without robots, any traversible cell counts: the island wins
    fr = extract_frontiers(snap, CFG, traversible=trav)
    assert fr[0].target_cell == (40, 58)
    # a robot standing in the inflated band next to the main area still seeds it
    assert not trav[25, 56]
    fr = extract_frontiers(snap, CFG, traversible=trav, robot_cells=[(25, 56)])
    assert fr[0].target_cell == (40, 55)
    # a robot outside any traversible component nearby reaches nothing
    fr = extract_frontiers(snap, CFG, traversible=trav, robot_cells=[(80, 80)])
    assert fr[0].target_cell == (40, 59)
    # nothing reachable nearby: the cluster's own cell nearest its centroid
    none = np.zeros_like(trav)
    fr = extract_frontiers(snap, CFG, traversible=none, robot_cells=[(40, 40)])
    assert fr[0].target_cell == (40, 59)


def test_small_enclosed_holes_are_not_frontiers() -> None:
    explored = np.zeros(GEO.shape, bool)
    explored[10:90, 10:90] = True
    obstacle = np.zeros(GEO.shape, bool)
    obstacle[10, 10:90] = obstacle[89, 10:90] = obstacle[10:90, 10] = obstacle[10:90, 89] = True
    explored[45:52, 45:52] = False  # a blind spot (e.g. under the robot at the start)
    floor = explored & ~obstacle
    snap = snapshot(explored, floor, obstacle)
    assert extract_frontiers(snap, CFG) == []
    ring = extract_frontiers(snap, CFG, max_hole_cells=0)
    assert len(ring) == 1 and ring[0].size == 28
    big = extract_frontiers(snap, CFG, max_hole_cells=40)  # the hole has 49 cells
    assert len(big) == 1
    # an enclosed unknown room of 25 x 25 cells (1.56 m^2) stays a frontier by default
    explored[45:52, 45:52] = True
    explored[30:55, 30:55] = False
    snap = snapshot(explored, explored & ~obstacle, obstacle)
    (room,) = extract_frontiers(snap, CFG)
    assert room.size == 100  # the ring of free cells 4-touching it (corners excluded)


def test_empty_map_has_no_frontiers() -> None:
    z = np.zeros(GEO.shape, bool)
    assert extract_frontiers(snapshot(z, z, z), CFG) == []


def test_room_open_to_unknown_at_the_map_edge() -> None:
    explored = np.zeros(GEO.shape, bool)
    explored[0:30, 0:30] = True  # touching the map border: no unknown beyond it
    floor = explored.copy()
    fr = extract_frontiers(snapshot(explored, floor, np.zeros_like(explored)), CFG)
    assert len(fr) == 1
    cells = {tuple(c) for c in fr[0].cells.tolist()}
    assert cells == {(29, c) for c in range(30)} | {(r, 29) for r in range(30)}
