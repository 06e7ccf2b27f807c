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


def _frontier_unknown(explored: NDArray[np.bool_], max_hole_cells: int) -> NDArray[np.bool_]:
    """Unknown cells that count for frontiers: all but small enclosed holes.

    Unknown connected (4-neighbour) to the outside of the crop is found by one flood fill from a
    padding ring; the rest are enclosed holes, of which only those above ``max_hole_cells`` count.
    """
    unknown = (~explored).view(np.uint8)
    if max_hole_cells <= 0:
        return unknown.view(bool)
    pad = cv2.copyMakeBorder(unknown, 1, 1, 1, 1, cv2.BORDER_CONSTANT, value=1)
    cv2.floodFill(pad, None, (0, 0), 2, flags=4)
    pad = pad[1:-1, 1:-1]
    holes = pad == 1
    outside: NDArray[np.bool_] = pad == 2
    idx = np.flatnonzero(holes)
    if len(idx) == 0:
        return outside
    n, labels = cv2.connectedComponents(holes.view(np.uint8), connectivity=4)
    lab = labels.reshape(-1)[idx]
    big = np.bincount(lab, minlength=n) > max_hole_cells
    big[0] = False
    if big.any():
        keep = idx[big[lab]]
        outside.reshape(-1)[keep] = True
    return outside


class _Reach:
    """Which crop cells a robot can reach: traversible, and connected to a robot when robots are given."""

    def __init__(
        self,
        traversible: NDArray[np.bool_],
        robot_cells: list[tuple[int, int]] | None,
        offset: tuple[int, int],
        seed_radius: int,
    ) -> None:
        if robot_cells is None:
            self.mask = traversible
            return
        img = traversible.astype(np.uint8)
        h, w = img.shape
        for r, c in robot_cells:
            rr, cc = r - offset[0], c - offset[1]
            if not (0 <= rr < h and 0 <= cc < w):
                continue
            if img[rr, cc] == 1:
                cv2.floodFill(img, None, (cc, rr), 2, flags=8)
                continue
            # a robot centre inside the inflated obstacle band: start from the traversible cells nearby
            ra, ca = max(0, rr - seed_radius), max(0, cc - seed_radius)
            win = img[ra : rr + seed_radius + 1, ca : cc + seed_radius + 1]
            wr, wc = np.nonzero(win == 1)
            for sr, sc in zip(wr.tolist(), wc.tolist(), strict=True):
                if img[ra + sr, ca + sc] == 1:
                    cv2.floodFill(img, None, (ca + sc, ra + sr), 2, flags=8)
        self.mask = img == 2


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
        near = cv2.dilate(blob, np.ones((k, k), np.uint8)).view(bool) & reach[r0:r1, c0:c1]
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
    free = snapshot.floor[r0:r1, c0:c1] & ~snapshot.obstacle[r0:r1, c0:c1]
    unknown = _frontier_unknown(snapshot.explored[r0:r1, c0:c1], max_hole_cells)
    frontier = free & cv2.dilate(unknown.view(np.uint8), _CROSS).view(bool)
    if dil > 0:
        k = 2 * dil + 1
        obstacle = snapshot.obstacle[r0:r1, c0:c1].view(np.uint8)
        frontier &= ~cv2.dilate(obstacle, np.ones((k, k), np.uint8)).view(bool)
    idx = np.flatnonzero(frontier)
    if len(idx) == 0:
        return []
    n, labels = cv2.connectedComponents(frontier.view(np.uint8), connectivity=8)
    lab = labels.reshape(-1)[idx]
    sizes = np.bincount(lab, minlength=n)
    sizes[0] = 0
    good = np.flatnonzero(sizes >= config.min_size)
    if len(good) == 0:
        return []
    order = good[np.argsort(-sizes[good], kind="stable")][:cap]

    reach = None
    if traversible is not None:
        reach = _Reach(traversible[r0:r1, c0:c1], robot_cells, (r0, c0), target_radius).mask
    w = c1 - c0
    by_label = np.argsort(lab, kind="stable")
    starts = np.searchsorted(lab[by_label], order)
    out: list[Frontier] = []
    geo = snapshot.geometry
    for fid, k in enumerate(order):
        size = int(sizes[k])
        sel = idx[by_label[starts[fid] : starts[fid] + size]]
        rows, cols = np.divmod(sel.astype(np.int64), w)
        centre = (float(rows.mean()), float(cols.mean()))  # (row, col) in the crop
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
