"""What a frontier leads into, from what the team has seen near it: room recognition and unexplored space.

Room recognition: the objects mapped near a frontier (the category layer, within the evidence radius)
vote for room kinds through ``ROOM_SIGNS`` (a stove says kitchen, a nightstand bedroom), each vote
weighted by the object's strength near the frontier (as in the co-occurrence evidence). The votes give
a posterior over room kinds and a confidence (the strongest vote, at most 1). The room evidence of the
frontier for a target is ``confidence * tanh(log(sum_r P(r) P(target | r) / mean_r P(target | r)))``:
how much likelier than in a room of unknown kind the target is there, as a log ratio squashed into
(-1, 1), so that a room that rarely holds the target (a bed beyond a kitchen counter) counts as much
against as a telling one counts for; 0 where nothing telling was seen. The robot sees
through doorways, so the objects near a frontier at the end of what it saw are those of the room that
the frontier leads into.

Unexplored space: the unknown cells within ``radius`` of a frontier's target that connect to the
frontier without crossing a mapped obstacle, as a fraction of the disk. A frontier into a large
unknown room scores high; one into a pocket behind furniture or a sliver along a wall (places the
team has in effect already seen) scores low, so the robots do not go back for crumbs.

Both use only the team's map: categories of detections, explored and obstacle cells.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence

import cv2
import numpy as np
from numpy.typing import NDArray

from conav.core.interfaces import Frontier, MapSnapshot

#: room kind -> object name -> how strongly seeing the object says "this is that room" (0..1)
ROOM_SIGNS: dict[str, dict[str, float]] = {
    "bedroom": {"bed": 1.0, "nightstand": 0.9, "wardrobe": 0.8, "dresser": 0.7, "laundry basket": 0.2},
    "bathroom": {"toilet": 1.0, "bathtub": 1.0, "shower": 1.0, "sink": 0.5, "towel": 0.8},
    "kitchen": {"stove": 1.0, "fridge": 1.0, "counter": 0.9, "sink": 0.35, "stool": 0.4, "oven": 1.0},
    "living_room": {
        "sofa": 1.0,
        "coffee table": 0.9,
        "tv stand": 0.9,
        "tv monitor": 0.5,
        "rug": 0.3,
        "floor lamp": 0.3,
        "fireplace": 0.8,
    },
    "dining_room": {"dining table": 1.0, "chair": 0.35, "table": 0.5},
    "office": {"desk": 0.9, "bookshelf": 0.5, "tv monitor": 0.3},
    "utility": {"washing machine": 0.8, "laundry basket": 0.5, "shelf": 0.3},
}
#: target -> room kind -> how likely a room of that kind holds one (rooms not listed: ``_ELSEWHERE``)
TARGET_ROOMS: dict[str, dict[str, float]] = {
    "bed": {"bedroom": 0.95},
    "toilet": {"bathroom": 0.95, "bedroom": 0.2},  # en-suite bathrooms open off bedrooms
    "sofa": {"living_room": 0.9, "office": 0.1},
    "tv monitor": {"living_room": 0.65, "bedroom": 0.2, "office": 0.45},
    "chair": {"dining_room": 0.95, "kitchen": 0.6, "office": 0.9, "living_room": 0.4, "bedroom": 0.2},
    "plant": {  # plants stand in every kind of room, most often where people sit
        "living_room": 0.5,
        "dining_room": 0.4,
        "office": 0.35,
        "kitchen": 0.3,
        "bedroom": 0.25,
        "bathroom": 0.2,
        "utility": 0.1,
    },
}
_ELSEWHERE = 0.05
ROOM_KINDS = tuple(ROOM_SIGNS)


def _norm(name: str) -> str:
    return " ".join(name.lower().replace("_", " ").replace("-", " ").split())


def _sign(kind: str, name: str) -> float:
    signs = ROOM_SIGNS[kind]
    n = _norm(name)
    if n in signs:
        return signs[n]
    last = n.rsplit(" ", 1)[-1]  # "kitchen sink" -> "sink", "bedside nightstand" -> "nightstand"
    return 0.8 * signs[last] if last in signs else 0.0


def room_evidence(target: str, near: Sequence[tuple[str, float]]) -> tuple[float, str | None]:
    """(room evidence in [-1, 1], the most likely room kind or None) for the objects ``near`` a frontier,
    given as (name, strength in [0, 1]) pairs."""
    t = _norm(target)
    likely = TARGET_ROOMS.get(t)
    if likely is None or not near:
        return 0.0, None
    votes = np.zeros(len(ROOM_KINDS))
    for name, strength in near:
        if _norm(name) == t:
            continue
        for i, kind in enumerate(ROOM_KINDS):
            votes[i] += _sign(kind, name) * strength
    if votes.max() <= 0.0:
        return 0.0, None
    confidence = min(1.0, float(votes.max()))
    posterior = votes / votes.sum()
    p_target = np.array([likely.get(k, _ELSEWHERE) for k in ROOM_KINDS])
    ratio = float(posterior @ p_target) / float(p_target.mean())
    value = confidence * math.tanh(math.log(ratio))
    return value, ROOM_KINDS[int(np.argmax(votes))]


@functools.lru_cache(maxsize=16)
def _disk(r: int) -> tuple[NDArray[np.bool_], float]:
    """The cells within ``r`` cells of the centre of a (2r+1)-square, and how many they are."""
    yy, xx = np.mgrid[-r : r + 1, -r : r + 1]
    disk = (yy**2 + xx**2) <= r * r
    disk.flags.writeable = False
    return disk, float(disk.sum())


def unexplored_fraction(
    snapshot: MapSnapshot, frontiers: Sequence[Frontier], radius_m: float
) -> NDArray[np.float64]:
    """Per frontier: the unknown cells within ``radius_m`` of its target connected to it (4-neighbours,
    not through mapped obstacles; touching means 8-adjacent to one of its cells inside the disk's
    square), as a fraction of the disk's cells."""
    return unexplored_fractions(snapshot, frontiers, (radius_m,))[0]


#: a cell and its 8 neighbours (what a 3x3 dilation of a frontier cell covers)
_AROUND = np.array([(dr, dc) for dr in (-1, 0, 1) for dc in (-1, 0, 1)], dtype=np.int64)


def unexplored_fractions(
    snapshot: MapSnapshot, frontiers: Sequence[Frontier], radii_m: Sequence[float]
) -> list[NDArray[np.float64]]:
    """``unexplored_fraction`` at several radii, one array per radius. The unknown mask is cut once per
    frontier, at the largest radius; each radius floods its own disk of it from the frontier (a
    smaller disk can split what a larger one joins). A flood fill per touched component costs a
    fraction of labelling the whole disk."""
    geo = snapshot.geometry
    cells = [max(1, int(round(r_m / geo.resolution))) for r_m in radii_m]
    out = [np.zeros(len(frontiers)) for _ in radii_m]
    big = max(cells, default=0)
    rows, cols = geo.shape
    for j, f in enumerate(frontiers):
        tr, tc = f.target_cell
        a0, a1 = max(0, tr - big), min(rows, tr + big + 1)
        b0, b1 = max(0, tc - big), min(cols, tc + big + 1)
        unknown_big = ~snapshot.explored[a0:a1, b0:b1] & ~snapshot.obstacle[a0:a1, b0:b1]
        if not unknown_big.any():
            continue
        for k, r in enumerate(cells):
            out[k][j] = _flooded_share(f, unknown_big, (a0, b0), r, (rows, cols))
    return out


def _flooded_share(
    frontier: Frontier,
    unknown_big: NDArray[np.bool_],
    big_origin: tuple[int, int],
    r: int,
    shape: tuple[int, int],
) -> float:
    """The unknown cells of the disk of ``r`` cells around the frontier's target that connect to the
    frontier, as a share of the disk; ``unknown_big`` is the unknown mask of a larger window whose
    top-left cell is ``big_origin``."""
    disk, disk_cells = _disk(r)
    tr, tc = frontier.target_cell
    r0, c0 = tr - r, tc - r
    s0, s1 = max(0, r0), min(shape[0], tr + r + 1)
    t0, t1 = max(0, c0), min(shape[1], tc + r + 1)
    a0, b0 = big_origin
    in_disk = disk[s0 - r0 : s1 - r0, t0 - c0 : t1 - c0]
    paint = (unknown_big[s0 - a0 : s1 - a0, t0 - b0 : t1 - b0] & in_disk).view(np.uint8)
    h, w = paint.shape
    fc = frontier.cells
    inside = fc[(fc[:, 0] >= s0) & (fc[:, 0] < s1) & (fc[:, 1] >= t0) & (fc[:, 1] < t1)]
    around = (inside[:, None, :] + _AROUND[None, :, :]).reshape(-1, 2) - (s0, t0)
    around = around[(around[:, 0] >= 0) & (around[:, 0] < h) & (around[:, 1] >= 0) & (around[:, 1] < w)]
    seeds = around[:, 0] * w + around[:, 1]
    flat = paint.reshape(-1)
    area = 0
    seeds = seeds[flat[seeds] == 1]
    while len(seeds):  # one fill per component the frontier touches; drop the seeds it reached
        seed = int(seeds[0])
        area += int(cv2.floodFill(paint, None, (seed % w, seed // w), 2, flags=4)[0])
        seeds = seeds[flat[seeds] == 1]
    return area / disk_cells
