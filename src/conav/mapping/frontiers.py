"""Frontier extraction: clusters of seen free floor that touch unknown space (paper §III-B).

Frontier cells are free cells (floor seen, not obstacle) with a 4-neighbour that is unknown (never
explored), minus the obstacles dilated by ``obstacle_dilation`` cells. Unknown regions fully enclosed by
explored cells and no larger than ``max_hole_cells`` (the blind disk around a robot, sampling gaps of
far floor) are not frontiers: like the paper's "largest contour" rule, but without hiding large
enclosed unknown areas such as an unvisited room whose walls were seen from outside. Clusters are
8-connected; clusters with fewer than ``min_size`` cells are noise. The largest frontiers are kept
(the reference implementation keeps the smallest: a bug).

All work happens inside the known bounding box plus a margin, so the cost follows the explored area,
not the map size.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from conav.core.config import FrontierConfig
from conav.core.interfaces import Frontier, MapSnapshot

#: enclosed unknown regions up to this many cells (1 m^2 at 5 cm) do not make frontiers: the blind disk
#: around a robot that turned in place with the camera tilted down (radius ~0.5 m), gaps between
#: sampled rows of far floor; an unvisited room enclosed by seen walls is larger and stays a frontier
DEFAULT_MAX_HOLE_CELLS = 400
_CROSS = cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))


def _crop(snapshot: MapSnapshot, margin: int) -> tuple[int, int, int, int] | None:
    if snapshot.known_bbox is None:
        return None
    r0, r1, c0, c1 = snapshot.known_bbox
    rows, cols = snapshot.geometry.shape
    return max(0, r0 - margin), min(rows, r1 + margin), max(0, c0 - margin), min(cols, c1 + margin)


def _fill_small_holes(unknown: NDArray[np.uint8], max_cells: int) -> NDArray[np.uint8]:
    """Clear unknown components that do not touch the crop border and have at most ``max_cells``."""
    n, labels, stats, _ = cv2.connectedComponentsWithStats(unknown, connectivity=4)
    if n <= 1:
        return unknown
    h, w = unknown.shape
    x, y = stats[:, cv2.CC_STAT_LEFT], stats[:, cv2.CC_STAT_TOP]
    bw, bh = stats[:, cv2.CC_STAT_WIDTH], stats[:, cv2.CC_STAT_HEIGHT]
    inner = (x > 0) & (y > 0) & (x + bw < w) & (y + bh < h)
    hole = inner & (stats[:, cv2.CC_STAT_AREA] <= max_cells)
    hole[0] = False
    if not hole.any():
        return unknown
    return np.where(hole[labels], 0, unknown).astype(np.uint8)


def _reachable(
    traversible: NDArray[np.bool_],
    robot_cells: list[tuple[int, int]] | None,
    offset: tuple[int, int],
    seed_radius: int,
) -> NDArray[np.bool_]:
    """Traversible cells of the crop, restricted to the components next to the robots when given."""
    if robot_cells is None:
        return traversible
    n, labels = cv2.connectedComponents(traversible.astype(np.uint8), connectivity=8)
    h, w = traversible.shape
    seeds: set[int] = set()
    for r, c in robot_cells:
        rr, cc = r - offset[0], c - offset[1]
        if not (0 <= rr < h and 0 <= cc < w):
            continue
        if labels[rr, cc] > 0:
            seeds.add(int(labels[rr, cc]))
            continue
        # a robot centre inside the inflated obstacle band: use the nearest traversible cells
        win = labels[
            max(0, rr - seed_radius) : rr + seed_radius + 1, max(0, cc - seed_radius) : cc + seed_radius + 1
        ]
        seeds.update(int(v) for v in np.unique(win) if v > 0)
    if not seeds:
        return np.zeros_like(traversible)
    lut = np.zeros(n, dtype=bool)
    lut[list(seeds)] = True
    out: NDArray[np.bool_] = lut[labels]
    return out


def _nearest(rows: NDArray[np.int64], cols: NDArray[np.int64], centre: tuple[float, float]) -> int:
    d2 = (rows - centre[0]) ** 2 + (cols - centre[1]) ** 2
    return int(np.argmin(d2))


def _target_cell(
    rows: NDArray[np.int64],
    cols: NDArray[np.int64],
    centre: tuple[float, float],
    reach: NDArray[np.bool_] | None,
    radius: int,
) -> tuple[int, int]:
    """Reachable cell nearest the centroid: on the cluster, else within ``radius`` cells of it."""
    if reach is not None:
        on = reach[rows, cols]
        if on.any():
            i = _nearest(rows[on], cols[on], centre)
            return int(rows[on][i]), int(cols[on][i])
        h, w = reach.shape
        r0, r1 = max(0, int(rows.min()) - radius), min(h, int(rows.max()) + radius + 1)
        c0, c1 = max(0, int(cols.min()) - radius), min(w, int(cols.max()) + radius + 1)
        blob = np.zeros((r1 - r0, c1 - c0), dtype=np.uint8)
        blob[rows - r0, cols - c0] = 1
        k = 2 * radius + 1
        near = cv2.dilate(blob, np.ones((k, k), np.uint8)).astype(bool) & reach[r0:r1, c0:c1]
        nr, nc = np.nonzero(near)
        if len(nr):
            i = _nearest(nr + r0, nc + c0, centre)
            return int(nr[i] + r0), int(nc[i] + c0)
    i = _nearest(rows, cols, centre)
    return int(rows[i]), int(cols[i])


def extract_frontiers(
    snapshot: MapSnapshot,
    config: FrontierConfig,
    traversible: NDArray[np.bool_] | None = None,
    robot_cells: list[tuple[int, int]] | None = None,
    max_frontiers: int | None = None,
    max_hole_cells: int = DEFAULT_MAX_HOLE_CELLS,
    target_radius: int = 5,
) -> list[Frontier]:
    """Frontier clusters, largest first (ids 0..K-1 in that order), at most ``max_frontiers``.

    ``traversible`` (full map) and ``robot_cells`` choose each frontier's target cell: the reachable
    cell nearest the cluster's centroid, on the cluster or within ``target_radius`` cells of it; a
    cluster with no reachable cell nearby keeps its own cell nearest the centroid.
    """
    cap = config.max_frontiers if max_frontiers is None else max_frontiers
    dil = max(0, config.obstacle_dilation)
    box = _crop(snapshot, dil + 2)
    if box is None or cap <= 0:
        return []
    r0, r1, c0, c1 = box
    explored = snapshot.explored[r0:r1, c0:c1]
    obstacle = snapshot.obstacle[r0:r1, c0:c1].view(np.uint8)
    free = snapshot.floor[r0:r1, c0:c1] & ~snapshot.obstacle[r0:r1, c0:c1]
    unknown = (~explored).view(np.uint8)
    if max_hole_cells > 0:
        unknown = _fill_small_holes(unknown, max_hole_cells)
    near_unknown = cv2.dilate(unknown, _CROSS).view(bool)
    frontier = free & near_unknown
    if dil > 0:
        k = 2 * dil + 1
        frontier &= ~cv2.dilate(obstacle, np.ones((k, k), np.uint8)).view(bool)
    n, labels, stats, cents = cv2.connectedComponentsWithStats(frontier.view(np.uint8), connectivity=8)
    if n <= 1:
        return []
    sizes = stats[1:, cv2.CC_STAT_AREA]
    good = np.flatnonzero(sizes >= config.min_size) + 1
    if len(good) == 0:
        return []
    order = good[np.argsort(-stats[good, cv2.CC_STAT_AREA], kind="stable")][:cap]

    reach = None
    if traversible is not None:
        reach = _reachable(traversible[r0:r1, c0:c1], robot_cells, (r0, c0), target_radius)
    rr, cc = np.nonzero(labels)
    lab = labels[rr, cc]
    by_label = np.argsort(lab, kind="stable")
    starts = np.searchsorted(lab[by_label], order)
    out: list[Frontier] = []
    geo = snapshot.geometry
    for fid, k in enumerate(order):
        size = int(stats[k, cv2.CC_STAT_AREA])
        sel = by_label[starts[fid] : starts[fid] + size]
        rows, cols = rr[sel].astype(np.int64), cc[sel].astype(np.int64)
        centre = (float(cents[k, 1]), float(cents[k, 0]))  # (row, col) in the crop
        tr, tc = _target_cell(rows, cols, centre, reach, target_radius)
        tr, tc = tr + r0, tc + c0
        x, y = geo.cell_to_world(tr, tc)
        out.append(
            Frontier(
                id=fid,
                cells=np.stack([rows + r0, cols + c0], axis=1),
                size=size,
                centroid=(centre[0] + r0, centre[1] + c0),
                target_cell=(tr, tc),
                target_xy=(float(x), float(y)),
            )
        )
    return out
