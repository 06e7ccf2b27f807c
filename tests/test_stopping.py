"""Stopping cell next to a found target: distance, line of sight, reachability, nearest robot."""

from __future__ import annotations

import math

import numpy as np

from conav.core.geometry import MapGeometry
from conav.core.interfaces import MapSnapshot, RobotState, TargetObject
from conav.core.types import Pose
from conav.planning.geodesic import traversible_grid
from conav.planning.stopping import choose_stop_goal, line_of_sight

RES = 0.05


def make_snapshot(obstacle: np.ndarray, explored: np.ndarray | None = None) -> MapSnapshot:
    rows, cols = obstacle.shape
    explored = np.ones_like(obstacle) if explored is None else explored
    return MapSnapshot(
        geometry=MapGeometry(0.0, 0.0, RES, rows, cols),
        obstacle=obstacle,
        explored=explored,
        floor=explored & ~obstacle,
        topview=np.zeros((rows, cols, 3), np.uint8),
        category=np.full((rows, cols), -1, np.int16),
        categories=("chair",),
        known_bbox=(0, rows, 0, cols),
    )


def chair(r0: int, r1: int, c0: int, c1: int) -> TargetObject:
    rr, cc = np.mgrid[r0:r1, c0:c1]
    cells = np.stack([rr.ravel(), cc.ravel()], axis=1).astype(np.int64)
    centre = ((c0 + c1) / 2 * RES, (r0 + r1) / 2 * RES)
    return TargetObject("chair", cells, centre, frames=3, points=50, confirmed=True, found_by=0)


def robot_at(rid: int, x: float, y: float) -> RobotState:
    return RobotState(rid, Pose(x, y, 0.0))


def room(n: int = 120) -> np.ndarray:
    obstacle = np.zeros((n, n), bool)
    obstacle[0, :] = obstacle[-1, :] = obstacle[:, 0] = obstacle[:, -1] = True
    return obstacle


def cell_of(snap: MapSnapshot, xy: tuple[float, float]) -> tuple[int, int]:
    r, c = snap.geometry.world_to_cell(xy[0], xy[1])
    return int(r), int(c)


def distance_to_object(target: TargetObject, cell: tuple[int, int]) -> float:
    return float(np.hypot(*(target.cells - np.asarray(cell)).T).min() * RES)


def test_stop_cell_within_max_distance_reachable_and_preferring_the_band() -> None:
    obstacle = room()
    target = chair(58, 62, 58, 62)
    obstacle[58:62, 58:62] = True  # the chair is an obstacle too
    snap = make_snapshot(obstacle)
    trav = traversible_grid(snap, 0.2)
    for max_distance in (1.0, 0.6):
        out = choose_stop_goal(snap, target, [robot_at(0, 1.0, 1.0)], trav, max_distance)
        assert out is not None
        rid, goal = out
        assert rid == 0 and goal.kind == "target"
        cell = cell_of(snap, goal.xy)
        d = distance_to_object(target, cell)
        assert d <= max_distance + 1e-9
        assert trav[cell]
        if max_distance == 1.0:
            assert 0.45 <= d <= 0.85  # the band is a soft preference traded against travel
        # and on the robot's side of the object
        assert goal.xy[0] < 3.0 and goal.xy[1] < 3.0


def test_wall_between_kills_candidates_without_line_of_sight() -> None:
    obstacle = room()
    target = chair(58, 62, 58, 62)
    obstacle[58:62, 58:62] = True
    obstacle[30:90, 54] = True  # a wall 0.2 m west of the chair, long enough to hide it from the west
    snap = make_snapshot(obstacle)
    trav = traversible_grid(snap, 0.2)
    out = choose_stop_goal(snap, target, [robot_at(0, 1.0, 3.0)], trav, 1.0)
    assert out is not None
    cell = cell_of(snap, out[1].xy)
    assert cell[1] > 54  # east of the wall, though the robot comes from the west
    allowed = np.zeros_like(obstacle)
    allowed[target.cells[:, 0], target.cells[:, 1]] = True
    assert line_of_sight(obstacle, allowed, np.array([cell]), (60, 60))[0]
    # the same cell as seen from behind the wall: blocked
    assert not line_of_sight(obstacle, allowed, np.array([(60, 45)]), (60, 60))[0]


def test_none_when_the_object_is_walled_in() -> None:
    obstacle = room()
    target = chair(58, 62, 58, 62)
    obstacle[58:62, 58:62] = True
    # walls 0.45 m from the chair (closer ones could be furniture it stands on: see the next test)
    obstacle[49:72, 49] = obstacle[49:72, 71] = obstacle[49, 49:72] = obstacle[71, 49:72] = True
    snap = make_snapshot(obstacle)
    out = choose_stop_goal(snap, target, [robot_at(0, 1.0, 1.0)], traversible_grid(snap, 0.2), 1.0)
    assert out is None


def test_objects_above_other_furniture_are_looked_over() -> None:
    obstacle = room()
    tv = chair(100, 102, 50, 70)  # a TV against the north wall ...
    obstacle[100:102, 50:70] = True
    obstacle[102:, :] = True
    obstacle[95:100, 48:72] = True  # ... above a 0.25 m deep stand
    snap = make_snapshot(obstacle)
    trav = traversible_grid(snap, 0.2)
    out = choose_stop_goal(snap, tv, [robot_at(0, 3.0, 2.0)], trav, 1.0)
    assert out is not None
    cell = cell_of(snap, out[1].xy)
    assert cell[0] < 95 and distance_to_object(tv, cell) <= 1.0


def test_none_when_no_stop_cell_is_reachable() -> None:
    obstacle = room()
    target = chair(58, 62, 58, 62)
    obstacle[58:62, 58:62] = True
    obstacle[:, 30] = True  # the robot is cut off from the object's side of the room
    snap = make_snapshot(obstacle)
    out = choose_stop_goal(snap, target, [robot_at(0, 0.5, 3.0)], traversible_grid(snap, 0.2), 1.0)
    assert out is None


def test_nearest_robot_by_geodesic_distance_is_sent() -> None:
    obstacle = room()
    target = chair(58, 62, 58, 62)
    obstacle[58:62, 58:62] = True
    obstacle[40, 1:100] = True  # a wall south of the object, open at the east end
    snap = make_snapshot(obstacle)
    trav = traversible_grid(snap, 0.2)
    # robot 0 is 1.2 m away in a straight line but behind the wall; robot 1 is 2.5 m away in the open
    robots = [robot_at(0, 3.0, 1.8), robot_at(1, 3.0, 5.5)]
    out = choose_stop_goal(snap, target, robots, trav, 1.0)
    assert out is not None and out[0] == 1
    cell = cell_of(snap, out[1].xy)
    assert cell[0] > 40  # on the object's side of the wall
    # without the wall, robot 0 is nearer
    open_snap = make_snapshot(room())
    out2 = choose_stop_goal(open_snap, target, robots, traversible_grid(open_snap, 0.2), 1.0)
    assert out2 is not None and out2[0] == 0


def test_prefers_explored_cells() -> None:
    obstacle = room()
    target = chair(58, 62, 58, 62)
    obstacle[58:62, 58:62] = True
    explored = np.zeros_like(obstacle)
    explored[:, :60] = True  # the west half is known; the east half is not
    snap = make_snapshot(obstacle, explored)
    out = choose_stop_goal(snap, target, [robot_at(0, 3.0, 5.0)], traversible_grid(snap, 0.2), 1.0)
    assert out is not None
    assert snap.explored[cell_of(snap, out[1].xy)]


def test_robot_already_at_a_good_cell_stays() -> None:
    obstacle = room()
    target = chair(58, 62, 58, 62)
    obstacle[58:62, 58:62] = True
    snap = make_snapshot(obstacle)
    x, y = (60 + 0.5) * RES, (48 + 0.5) * RES  # 0.5 m south of the chair
    out = choose_stop_goal(snap, target, [robot_at(0, x, y)], traversible_grid(snap, 0.2), 1.0)
    assert out is not None
    assert math.hypot(out[1].xy[0] - x, out[1].xy[1] - y) < 0.08


def _passing_cells(snap: MapSnapshot, target: TargetObject, trav: np.ndarray, max_d: float) -> np.ndarray:
    """Every cell that passes as a stopping cell (free, reachable map, close enough, sees the object)."""
    rows, cols = snap.obstacle.shape
    rr, cc = np.mgrid[0:rows, 0:cols]
    cells = np.stack([rr.ravel(), cc.ravel()], axis=1)
    near = np.array([distance_to_object(target, (int(r), int(c))) for r, c in cells]) <= max_d
    own = np.zeros_like(snap.obstacle)
    own[target.cells[:, 0], target.cells[:, 1]] = True
    from conav.planning.geodesic import inflate

    ok = near & trav.ravel() & ~snap.obstacle.ravel() & ~own.ravel()
    sees = np.zeros(len(cells), bool)
    sees[ok] = line_of_sight(snap.obstacle, inflate(own, 2), cells[ok], (60, 60))
    return (ok & sees).reshape(rows, cols)


def test_stop_cell_lies_deep_inside_the_cells_that_see_the_object() -> None:
    """A robot whose steps err lands a few cm off its stopping cell: the cell is chosen with room
    around it, not on the edge of the wall's shadow that the robot reaches first."""
    from conav.planning.stopping import DEPTH_MARGIN_M

    obstacle = room()
    target = chair(58, 62, 58, 62)
    obstacle[58:62, 58:62] = True
    obstacle[30:90, 54] = True  # a wall west of the chair: the robot comes round its north end
    snap = make_snapshot(obstacle)
    trav = traversible_grid(snap, 0.2)
    out = choose_stop_goal(snap, target, [robot_at(0, 1.0, 5.0)], trav, 1.0)
    assert out is not None
    r, c = cell_of(snap, out[1].xy)
    passing = _passing_cells(snap, target, trav, 1.0)
    k = int(round(DEPTH_MARGIN_M / RES))
    dr, dc = np.mgrid[-k : k + 1, -k : k + 1]
    disk = dr**2 + dc**2 <= k * k
    assert passing[r + dr[disk], c + dc[disk]].all()


def test_overlooked_length_measures_the_furniture_a_view_crosses() -> None:
    """A TV on a 0.2 m deep stand against a wall: a view across the stand crosses its depth beyond
    the TV's own tolerance, a view from along the wall past the stand's end crosses none of it."""
    from conav.planning.stopping import overlooked_length

    obstacle = room()
    tv = chair(100, 102, 56, 64)
    obstacle[100:102, 56:64] = True
    obstacle[102:, :] = True
    obstacle[96:100, 50:70] = True  # the stand
    own = np.zeros_like(obstacle)
    own[tv.cells[:, 0], tv.cells[:, 1]] = True
    from conav.planning.geodesic import inflate

    own = inflate(own, 2)
    across = overlooked_length(obstacle, own, np.array([(85, 60)]), (101, 60))[0]
    past_the_end = overlooked_length(obstacle, own, np.array([(99, 40)]), (101, 60))[0]
    assert 1.5 < across < 2.5  # rows 96-97 (98-99 count as the TV's, within its tolerance)
    assert past_the_end == 0.0
    assert overlooked_length(obstacle, own, np.zeros((0, 2), np.int64), (101, 60)).shape == (0,)


def test_a_thin_object_is_approached_face_on() -> None:
    """A monitor-like object (0.8 m long, 0.1 m deep) in open space: the stopping cell lies off one of
    its broad faces, not beside its ends, even for a robot coming along its long axis; a compact object
    is approached from the robot's side."""
    obstacle = room()
    obstacle[59:61, 52:68] = True  # long along the columns (x)
    tv = chair(59, 61, 52, 68)
    snap = make_snapshot(obstacle)
    cx, cy = tv.centre_xy
    robot = robot_at(0, cx + 2.0, cy)  # 2 m off the object's end, on its long axis
    choice = choose_stop_goal(snap, tv, [robot], traversible_grid(snap, 0.0), max_distance=1.0)
    assert choice is not None
    gx, gy = choice[1].xy
    assert math.degrees(math.atan2(abs(gy - cy), abs(gx - cx))) > 45.0, (gx - cx, gy - cy)
    square = room()
    square[56:64, 56:64] = True
    blob = chair(56, 64, 56, 64)
    snap = make_snapshot(square)
    choice = choose_stop_goal(snap, blob, [robot], traversible_grid(snap, 0.0), max_distance=1.0)
    assert choice is not None and choice[1].xy[0] > blob.centre_xy[0] + 0.3


def test_sight_lines_pass_over_furniture_lower_than_the_camera() -> None:
    """A monitor at the back of a 0.6 m deep desk, seen from the front: the desk (0.75 m) is lower
    than the sight line from a 0.88 m camera to the monitor's upper part, a 1.5 m partition is not."""
    obstacle = room()
    obstacle[60:62, 52:68] = True  # the monitor, at the back
    obstacle[48:60, 50:70] = True  # the desk in front of it (towards lower rows)
    obstacle[62:64, :] = True  # the wall behind both
    tv = chair(60, 62, 52, 68)
    top = np.full(obstacle.shape, -1, np.int16)
    z0 = -0.05
    layer = lambda h: int(round((h - z0) / RES)) - 1  # noqa: E731 - top of the layer at h
    top[48:60, 50:70] = layer(0.75)
    top[60:62, 52:68] = layer(1.2)
    top[62:64, :] = layer(2.0)
    snap = make_snapshot(obstacle)
    snap.top_layer, snap.layer_z0 = top, z0
    robot = robot_at(0, tv.centre_xy[0], tv.centre_xy[1] - 2.5)
    trav = traversible_grid(snap, 0.0)
    assert choose_stop_goal(snap, tv, [robot], trav, max_distance=1.4, camera_height=0.88) is not None
    gx, gy = choose_stop_goal(snap, tv, [robot], trav, 1.4, 0.88)[1].xy  # type: ignore[index]
    assert gy < tv.centre_xy[1] - 0.6  # in front of the desk, facing the screen
    # no heights (or no camera height): the desk blocks every frontal view, as before
    front = [c for c in [choose_stop_goal(make_snapshot(obstacle), tv, [robot], trav, 1.4, 0.88)] if c]
    assert not front or front[0][1].xy[1] > tv.centre_xy[1] - 0.6
    top[48:60, 50:70] = layer(1.5)  # a tall partition instead of a desk
    tall = choose_stop_goal(snap, tv, [robot], trav, 1.4, 0.88)
    assert tall is None or tall[1].xy[1] > tv.centre_xy[1] - 0.6
