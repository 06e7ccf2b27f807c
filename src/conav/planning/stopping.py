"""Where to stop next to a found target object, and which robot goes there.

A stopping cell must be reachable, within ``max_distance`` of the object's cells, and see the object:
the straight segment from the cell to the object's centre crosses only explored cells and no obstacle
cell other than the object's own (grown by a small tolerance, since an object's obstacle footprint is
usually a little larger than its detected cells), or, where the map keeps heights, only obstacles lower
than the sight line from the camera to the object's upper part (a desk under a monitor, a chair's seat:
``line_of_sight_over``; such views cost ``LOW_OVERLOOK_WEIGHT`` per metre over them). When no cell passes,
obstacles within 0.3 m of the object are allowed on the segment too: furniture the object stands on or
next to (a TV stand, a table under a plant) is lower than the camera, which looks over it. This tier
cannot tell such furniture from a wall right behind the object, so it may pick a cell behind a thin
wall; the robots' travel costs favour the side they came from, and views across less of such furniture cost
less (``OVERLOOK_WEIGHT``). A thin object (a monitor, a tv, a picture-like panel: its cells are much
longer than wide) shows almost nothing edge-on, so cells off its broad faces cost up to
``EDGE_ON_WEIGHT`` more (``edge_on_cost``). Among the cells that pass, the planner prefers
cells 0.5-0.8 m from the object (close enough for the success radius of view points, far enough not
to bump into it), in explored space, deep inside the region of cells that pass (every cell within
``DEPTH_MARGIN_M`` passes too: a robot whose steps err lands a few cm off its cell and must still be
where the object is in view), that a robot reaches soonest; that robot is the one sent.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import cv2
import numpy as np
from numpy.typing import NDArray

from conav.core.geometry import MapGeometry
from conav.core.interfaces import Goal, MapSnapshot, RobotState, TargetObject
from conav.planning.geodesic import compute_field, crop_box, disk, inflate, open_around, radius_cells

#: preferred band of distances (m) from the object's nearest cell
PREFERRED_DISTANCE = (0.5, 0.8)
#: cost (m of travel) per metre outside the preferred band
BAND_WEIGHT = 2.0
#: cost (m of travel) of a stopping cell in unexplored space (it may hide furniture)
UNKNOWN_PENALTY = 0.5
#: obstacle cells within this many cells of the object's cells count as the object for line of sight
OBJECT_TOLERANCE_CELLS = 2
#: when no cell sees the object past other obstacles, obstacles this close (m) to it may be looked over
SUPPORT_TOLERANCE_M = 0.3
#: robots may stand in an inflated obstacle margin (after a collision): cells this close are opened
OPEN_RADIUS_M = 0.2
#: a stopping cell should have every cell within this radius (m) pass as well
DEPTH_MARGIN_M = 0.15
#: cost (m of travel) of a stopping cell closer than DEPTH_MARGIN_M to the edge of the passing cells
EDGE_PENALTY = 1.0
#: cost (m of travel) per metre of sight line over furniture next to the object (second tier): a view
#: past the furniture's side beats one over its top, which sees little of the object
OVERLOOK_WEIGHT = 4.0
#: the sight line aims this far (m) below the object's top; obstacles this far (m) below it are seen over
AIM_BELOW_TOP_M = 0.15
OVER_MARGIN_M = 0.05
#: the same for a sight line over furniture known (from heights) to be lower than it
LOW_OVERLOOK_WEIGHT = 1.0
#: cost (m of travel) of a stopping cell seeing a thin object exactly edge-on (less off the long axis)
EDGE_ON_WEIGHT = 2.0
#: an object is thin when its cells' spread along its long axis is this many times the spread across
THIN_ASPECT = 2.5
#: and at least this long (m): small blobs have no reliable axis
THIN_MIN_LENGTH_M = 0.3


def line_of_sight(
    obstacle: NDArray[np.bool_],
    allowed: NDArray[np.bool_],
    starts: NDArray[np.int64],
    end: tuple[int, int],
) -> NDArray[np.bool_]:
    """For (N, 2) start cells: does the segment to ``end`` avoid obstacle cells outside ``allowed``?

    The segment between cell centres is sampled every half cell (all starts at once).
    """
    if len(starts) == 0:
        return np.zeros(0, dtype=bool)
    rr, cc = _segment_cells(obstacle.shape, starts, end)
    blocked = obstacle[rr, cc] & ~allowed[rr, cc]
    return np.asarray(~blocked.any(axis=1), dtype=bool)


def _segment_cells(
    shape: tuple[int, ...], starts: NDArray[np.int64], end: tuple[int, int]
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """(N, M) rows and columns of the cells under the segments from ``starts`` to ``end``, sampled
    every half cell (M samples per segment, the same for all)."""
    s = starts.astype(np.float64) + 0.5
    e = np.asarray(end, dtype=np.float64) + 0.5
    n = int(np.ceil(np.hypot(*(s - e).T).max() * 2)) + 2
    t = np.linspace(0.0, 1.0, n)
    pts = s[:, None, :] + t[None, :, None] * (e - s)[:, None, :]
    rr = np.clip(np.floor(pts[..., 0]).astype(np.int64), 0, shape[0] - 1)
    cc = np.clip(np.floor(pts[..., 1]).astype(np.int64), 0, shape[1] - 1)
    return rr, cc


def line_of_sight_over(
    obstacle: NDArray[np.bool_],
    top: NDArray[np.float64],
    opaque: NDArray[np.bool_],
    allowed: NDArray[np.bool_],
    starts: NDArray[np.int64],
    end: tuple[int, int],
    camera_height: float,
    aim_height: float,
) -> NDArray[np.bool_]:
    """As ``line_of_sight``, in 3D: the sight line rises (or falls) from ``camera_height`` at the start
    cell to ``aim_height`` at ``end``; an obstacle cell blocks it only when its ``top`` (m) reaches the
    line (within ``OVER_MARGIN_M``). ``opaque`` cells (unknown space) block whatever their height."""
    if len(starts) == 0:
        return np.zeros(0, dtype=bool)
    rr, cc = _segment_cells(obstacle.shape, starts, end)
    t = np.linspace(0.0, 1.0, rr.shape[1])[None, :]
    line = camera_height + t * (aim_height - camera_height)
    tall = obstacle[rr, cc] & (top[rr, cc] >= line - OVER_MARGIN_M)
    blocked = (tall | opaque[rr, cc]) & ~allowed[rr, cc]
    return np.asarray(~blocked.any(axis=1), dtype=bool)


def overlooked_length(
    obstacle: NDArray[np.bool_],
    own: NDArray[np.bool_],
    starts: NDArray[np.int64],
    end: tuple[int, int],
) -> NDArray[np.float64]:
    """For (N, 2) start cells: length (in cells) of the segment to ``end`` over obstacle cells that
    are not ``own`` (the object's): furniture the camera has to look over."""
    if len(starts) == 0:
        return np.zeros(0, dtype=np.float64)
    rr, cc = _segment_cells(obstacle.shape, starts, end)
    over = obstacle[rr, cc] & ~own[rr, cc]
    length = np.hypot(*(starts.astype(np.float64) - np.asarray(end, dtype=np.float64)).T)
    return np.asarray(over.sum(axis=1) * length / max(rr.shape[1] - 1, 1), dtype=np.float64)


def choose_stop_goal(
    snapshot: MapSnapshot,
    target: TargetObject,
    robots: Sequence[RobotState],
    traversible: NDArray[np.bool_],
    max_distance: float = 1.0,
    camera_height: float | None = None,
) -> tuple[int, Goal] | None:
    """(robot id, stopping goal of kind "target") for the robot that reaches a good stopping cell first.

    ``camera_height`` (m) enables the sight lines over low furniture (with a map that keeps heights).

    None when no reachable cell with a view of the object is known yet (the team then keeps exploring
    or moves closer).
    """
    geo = snapshot.geometry
    res = geo.resolution
    cells = np.asarray(target.cells, dtype=np.int64).reshape(-1, 2)
    inside = geo.inside(cells[:, 0], cells[:, 1])
    cells = cells[inside]
    if len(cells) == 0 or not robots:
        return None
    k = radius_cells(max_distance, res) + OBJECT_TOLERANCE_CELLS + 1
    r0, r1 = max(0, int(cells[:, 0].min()) - k), min(geo.rows, int(cells[:, 0].max()) + k + 1)
    c0, c1 = max(0, int(cells[:, 1].min()) - k), min(geo.cols, int(cells[:, 1].max()) + k + 1)
    obj = np.zeros((r1 - r0, c1 - c0), dtype=bool)
    obj[cells[:, 0] - r0, cells[:, 1] - c0] = True
    # metres from each cell centre to the nearest object cell centre
    near = cv2.distanceTransform((~obj).view(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE) * res
    obstacle = snapshot.obstacle[r0:r1, c0:c1]
    cand = (near <= max_distance + 1e-9) & ~obj & traversible[r0:r1, c0:c1] & ~obstacle
    cr, cc = np.nonzero(cand)
    if len(cr) == 0:
        return None
    centre = _centre_cell(target, cells, geo)
    starts = np.stack([cr, cc], axis=1)
    # the sight line must cross known free space: unknown cells may hide a wall
    unknown = ~snapshot.explored[r0:r1, c0:c1]
    opaque = obstacle | unknown
    d_all = near[cr, cc]
    lo, hi = PREFERRED_DISTANCE
    extra_all = BAND_WEIGHT * (np.maximum(0.0, lo - d_all) + np.maximum(0.0, d_all - hi))
    extra_all += UNKNOWN_PENALTY * unknown[cr, cc]
    extra_all += edge_on_cost(cells, np.stack([cr + r0, cc + c0], axis=1), res)
    open_r = radius_cells(OPEN_RADIUS_M, res)
    fields = []
    for robot in robots:
        cell = geo.pose_cell(robot.pose)
        trav = open_around(traversible, snapshot.obstacle, cell, open_r)
        box = crop_box(geo.shape, snapshot.known_bbox, include=[cell, (r0, c0), (r1 - 1, c1 - 1)])
        fields.append((robot.robot_id, compute_field(trav, cell, res, box)))
    end = (centre[0] - r0, centre[1] - c0)
    own = inflate(obj, OBJECT_TOLERANCE_CELLS)
    over = _sight_over(snapshot, cells, (r0, r1, c0, c1), camera_height)
    for tier in ("clear", "support"):
        # clear views first: past every obstacle but the object, or over furniture lower than the sight
        # line (with heights); then obstacles near the object (a stand under a TV, a table under a
        # plant: lower than the camera) may be looked over
        overlooked = np.zeros(len(starts), dtype=np.float64)
        if tier == "clear":
            sees = line_of_sight(opaque, own, starts, end)
            if over is not None:
                top, cam, aim = over
                above = line_of_sight_over(obstacle, top, unknown, own, starts, end, cam, aim) & ~sees
                overlooked[above] = (
                    LOW_OVERLOOK_WEIGHT * res * overlooked_length(obstacle, own, starts[above], end)
                )
                sees |= above
        else:
            sees = line_of_sight(opaque, inflate(obj, radius_cells(SUPPORT_TOLERANCE_M, res)), starts, end)
            overlooked[sees] = OVERLOOK_WEIGHT * res * overlooked_length(obstacle, own, starts[sees], end)
        if not sees.any():
            continue
        good = np.zeros(obj.shape, dtype=np.uint8)
        good[cr[sees], cc[sees]] = 1
        deep = cv2.erode(good, disk(radius_cells(DEPTH_MARGIN_M, res)), borderValue=0).astype(bool)
        sr, sc = cr[sees] + r0, cc[sees] + c0
        extra = extra_all[sees] + EDGE_PENALTY * ~deep[cr[sees], cc[sees]] + overlooked[sees]
        best: tuple[float, int, int] | None = None
        for rid, field in fields:
            cost = field.at(sr, sc) + extra
            i = int(np.argmin(cost))
            if math.isfinite(cost[i]) and (best is None or cost[i] < best[0]):
                best = (float(cost[i]), rid, i)
        if best is not None:
            _, rid, i = best
            x, y = geo.cell_to_world(sr[i], sc[i])
            return rid, Goal((float(x), float(y)), kind="target")
    return None


def _sight_over(
    snapshot: MapSnapshot,
    object_cells: NDArray[np.int64],
    box: tuple[int, int, int, int],
    camera_height: float | None,
) -> tuple[NDArray[np.float64], float, float] | None:
    """(heights of the box's cells, the camera height, the height the sight line aims at) for
    ``line_of_sight_over``; None without a camera height or a map that keeps heights."""
    if camera_height is None or snapshot.top_layer is None:
        return None
    r0, r1, c0, c1 = box
    rr, cc = np.mgrid[r0:r1, c0:c1]
    top = snapshot.top_height(rr, cc)
    obj_top = snapshot.top_height(object_cells[:, 0], object_cells[:, 1])
    if top is None or obj_top is None or not np.isfinite(obj_top).any():
        return None
    return top, float(camera_height), float(np.max(obj_top)) - AIM_BELOW_TOP_M


def edge_on_cost(
    object_cells: NDArray[np.int64], candidates: NDArray[np.int64], resolution: float
) -> NDArray[np.float64]:
    """Per candidate cell, ``EDGE_ON_WEIGHT * |cos a|`` with ``a`` the angle between the object's long
    axis and the direction from its centre to the cell, when the object is thin (zeros otherwise)."""
    out = np.zeros(len(candidates), dtype=np.float64)
    if len(object_cells) < 3 or len(candidates) == 0:
        return out
    pts = object_cells.astype(np.float64)
    mean = pts.mean(axis=0)
    evals, evecs = np.linalg.eigh(np.cov((pts - mean).T))
    # spread along and across (std in cells; a one-cell-wide line still has 1/sqrt(12) across)
    along = math.sqrt(max(float(evals[1]), 0.0))
    across = math.sqrt(max(float(evals[0]), 0.0) + 1.0 / 12.0)
    length = along * math.sqrt(12.0) * resolution  # a uniform bar of this length has that spread
    if along < THIN_ASPECT * across or length < THIN_MIN_LENGTH_M:
        return out
    d = candidates.astype(np.float64) - mean
    norm = np.hypot(d[:, 0], d[:, 1])
    cos = np.abs(d @ evecs[:, 1]) / np.maximum(norm, 1e-9)
    return np.asarray(EDGE_ON_WEIGHT * cos, dtype=np.float64)


def _centre_cell(target: TargetObject, cells: NDArray[np.int64], geo: MapGeometry) -> tuple[int, int]:
    """The cell of the object's centre, or its cell nearest the centre when that lies outside the grid."""
    r, c = geo.world_to_cell(target.centre_xy[0], target.centre_xy[1])
    if geo.inside(r, c):
        return int(r), int(c)
    i = int(np.argmin((cells[:, 0] - r) ** 2 + (cells[:, 1] - c) ** 2))
    return int(cells[i, 0]), int(cells[i, 1])
