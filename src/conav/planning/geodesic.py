"""Shared grid geometry of the planners: obstacle inflation, traversibility, geodesic distance fields.

Distance fields come from scikit-fmm (fast marching) on a masked array, computed only on a crop of the
map (the known bounding box plus a margin, always containing the source) so that their cost follows the
explored area, not the 24 m map. Cells outside the crop or not connected to the source are ``inf``.
"""

from __future__ import annotations

import math
import zlib
from collections import OrderedDict
from collections.abc import Iterable
from dataclasses import dataclass

import cv2
import numpy as np
import skfmm
from numpy.typing import ArrayLike, NDArray

from conav.core.interfaces import MapSnapshot

#: (row0, row1, col0, col1), inclusive-exclusive
Box = tuple[int, int, int, int]

#: margin (cells) around the known bounding box in which unknown space is planned through (1.5 m at 5 cm)
DEFAULT_MARGIN_CELLS = 30


def radius_cells(radius_m: float, resolution: float) -> int:
    """Whole cells covering ``radius_m`` (a radius exactly on a cell boundary does not round up)."""
    return max(0, int(math.ceil(radius_m / resolution - 1e-6)))


def disk(radius: int) -> NDArray[np.uint8]:
    """(2r+1)² kernel of the cells whose centres lie within ``radius`` cells of the centre."""
    r = np.arange(-radius, radius + 1)
    return ((r[:, None] ** 2 + r[None, :] ** 2) <= radius * radius + 1e-9).astype(np.uint8)


def inflate(obstacle: NDArray[np.bool_], radius_cells: int) -> NDArray[np.bool_]:
    """Dilate an obstacle grid by a disk of ``radius_cells`` cells."""
    if radius_cells <= 0:
        return obstacle.copy()
    out = cv2.dilate(obstacle.view(np.uint8), disk(radius_cells))
    return out.astype(bool)


def traversible_grid(snapshot: MapSnapshot, inflation_radius: float) -> NDArray[np.bool_]:
    """Cells a robot centre may occupy: everything but inflated obstacles.

    Unknown space counts as traversible (optimistic planning): paths may lead through it, and they are
    replanned when the robots see what is there.

    Only the known area (plus the inflation radius) is dilated when every obstacle lies inside it (as on a
    ``TeamMap``): the same result as dilating the whole grid, at a cost that does not grow with the map.
    """
    r = radius_cells(inflation_radius, snapshot.geometry.resolution)
    bbox = snapshot.known_bbox
    obstacle = snapshot.obstacle
    if bbox is None:
        return ~inflate(obstacle, r)
    rows, cols = obstacle.shape
    r0, r1 = max(0, bbox[0] - r - 1), min(rows, bbox[1] + r + 1)
    c0, c1 = max(0, bbox[2] - r - 1), min(cols, bbox[3] + r + 1)
    crop = np.ascontiguousarray(obstacle[r0:r1, c0:c1])
    if np.count_nonzero(crop) != np.count_nonzero(obstacle):
        return ~inflate(obstacle, r)
    out = np.ones((rows, cols), dtype=bool)
    out[r0:r1, c0:c1] = ~inflate(crop, r)
    return out


def squeeze_ladder(robot_radius: float, inflation_radius: float, resolution: float) -> list[int]:
    """Tighter obstacle inflations (cells) to try when the normal one leaves no path: one cell below the
    robot radius, then a single cell. The map is conservative (collision marks, depth noise), so a
    robot boxed in on it can often still drive out; collisions then tell the truth."""
    normal = radius_cells(inflation_radius, resolution)
    ladder = [max(1, radius_cells(robot_radius, resolution) - 1), 1]
    return sorted({r for r in ladder if r < normal}, reverse=True)


def open_around(
    traversible: NDArray[np.bool_],
    obstacle: NDArray[np.bool_],
    cell: tuple[int, int],
    radius: int,
) -> NDArray[np.bool_]:
    """A copy of ``traversible`` with the cells within ``radius`` of ``cell`` opened, obstacles excepted.

    A robot may stand inside an inflated obstacle (after a collision, or noisy odometry): without this its
    own cell would be cut off and every goal unreachable. The cell itself is always opened.
    """
    out = traversible.copy()
    rows, cols = out.shape
    r, c = cell
    if radius > 0:
        r0, r1 = max(0, r - radius), min(rows, r + radius + 1)
        c0, c1 = max(0, c - radius), min(cols, c + radius + 1)
        k = disk(radius)[r0 - (r - radius) : r1 - (r - radius), c0 - (c - radius) : c1 - (c - radius)]
        out[r0:r1, c0:c1] |= k.astype(bool) & ~obstacle[r0:r1, c0:c1]
    if 0 <= r < rows and 0 <= c < cols:
        out[r, c] = True
    return out


def crop_box(
    shape: tuple[int, int],
    known_bbox: Box | None,
    margin: int = DEFAULT_MARGIN_CELLS,
    include: Iterable[tuple[int, int]] = (),
) -> Box:
    """The known bounding box grown by ``margin`` cells and to hold ``include``, clipped to the grid."""
    rows, cols = shape
    pts = [(int(r), int(c)) for r, c in include]
    if known_bbox is None and not pts:
        return (0, rows, 0, cols)
    if known_bbox is not None:
        r0, r1, c0, c1 = known_bbox
    else:
        r0, r1, c0, c1 = pts[0][0], pts[0][0] + 1, pts[0][1], pts[0][1] + 1
    for r, c in pts:
        r0, r1, c0, c1 = min(r0, r), max(r1, r + 1), min(c0, c), max(c1, c + 1)
    return (max(0, r0 - margin), min(rows, r1 + margin), max(0, c0 - margin), min(cols, c1 + margin))


@dataclass
class DistanceField:
    """Geodesic distance (metres) from a source over a crop ``box`` of a grid of ``shape``."""

    values: NDArray[np.float64]
    box: Box
    shape: tuple[int, int]
    resolution: float

    def at(self, rows: ArrayLike, cols: ArrayLike) -> NDArray[np.float64]:
        """Distances at cells (any shape); ``inf`` outside the crop or the grid."""
        r = np.asarray(rows, dtype=np.int64)
        c = np.asarray(cols, dtype=np.int64)
        r0, r1, c0, c1 = self.box
        inside = (r >= r0) & (r < r1) & (c >= c0) & (c < c1)
        out = np.full(np.broadcast(r, c).shape, np.inf)
        rr, cc = np.broadcast_arrays(r, c)
        out[inside] = self.values[rr[inside] - r0, cc[inside] - c0]
        return out

    def value(self, cell: tuple[int, int]) -> float:
        return float(self.at(cell[0], cell[1]))

    def full(self) -> NDArray[np.float64]:
        out = np.full(self.shape, np.inf)
        r0, r1, c0, c1 = self.box
        out[r0:r1, c0:c1] = self.values
        return out

    def reachable(self) -> NDArray[np.bool_]:
        """Full-grid mask of the cells with a finite distance."""
        out = np.zeros(self.shape, dtype=bool)
        r0, r1, c0, c1 = self.box
        out[r0:r1, c0:c1] = np.isfinite(self.values)
        return out


def compute_field(
    traversible: NDArray[np.bool_],
    sources: ArrayLike,
    resolution: float,
    box: Box | None = None,
    max_dist: float | None = None,
    clearance: float = 0.0,
    scale: int = 1,
) -> DistanceField:
    """Distance field from one or more source cells ((row, col) or (N, 2)); sources count as traversible.

    ``max_dist`` (metres) stops the march there (narrow band): farther cells are ``inf``. Sources outside
    ``box`` are ignored; with none inside, every cell is ``inf``. With ``clearance`` > 0 (metres), cells
    closer than that to a non-traversible cell are slower to cross (down to half speed at the edge), so
    that paths keep away from walls instead of hugging the inflated obstacles; the values are then
    travel costs in metres of open floor, slightly above the geodesic distance near walls.

    ``scale`` > 1 marches on a grid ``scale`` times coarser (a coarse cell is open if any of its cells
    is), about ``scale²`` times faster, and spreads the values back to the cells (non-traversible ones
    ``inf``): distances are then good to about ``scale`` cells, enough to rank goals (a blocked band
    thinner than ``scale`` cells may be bridged).
    """
    shape = (int(traversible.shape[0]), int(traversible.shape[1]))
    src = np.asarray(sources, dtype=np.int64).reshape(-1, 2)
    r0, r1, c0, c1 = box if box is not None else (0, shape[0], 0, shape[1])
    inside = (src[:, 0] >= r0) & (src[:, 0] < r1) & (src[:, 1] >= c0) & (src[:, 1] < c1)
    src = src[inside]
    values = np.full((r1 - r0, c1 - c0), np.inf)
    if len(src) == 0 or values.size == 0:
        return DistanceField(values, (r0, r1, c0, c1), shape, resolution)
    free = traversible[r0:r1, c0:c1].copy()
    sr, sc = src[:, 0] - r0, src[:, 1] - c0
    free[sr, sc] = True
    if scale > 1:
        h, w = free.shape
        hp, wp = -(-h // scale) * scale, -(-w // scale) * scale
        padded = np.zeros((hp, wp), dtype=bool)
        padded[:h, :w] = free
        coarse = np.asarray(
            padded.reshape(hp // scale, scale, wp // scale, scale).any(axis=(1, 3)), dtype=bool
        )
        csrc = np.unique(np.stack([sr // scale, sc // scale], axis=1), axis=0)
        cvals = _march(coarse, csrc, resolution * scale, max_dist, clearance)
        values = np.repeat(np.repeat(cvals, scale, axis=0), scale, axis=1)[:h, :w]
    else:
        values = _march(free, np.stack([sr, sc], axis=1), resolution, max_dist, clearance)
    values[~free] = np.inf
    values[sr, sc] = 0.0
    return DistanceField(values, (r0, r1, c0, c1), shape, resolution)


def _march(
    free: NDArray[np.bool_],
    src: NDArray[np.int64],
    dx: float,
    max_dist: float | None,
    clearance: float,
    window: bool = True,
) -> NDArray[np.float64]:
    """scikit-fmm distance (or clearance-weighted travel time) from ``src`` cells over ``free``.

    With a band (``max_dist``) only the window the band can reach is marched (``window``): the sources'
    box grown by the band and a margin. The speed is still computed on the whole of ``free``, because
    OpenCV's distance transform gives float32 distances that differ in the last bit with the image's
    size; so the values are bit for bit those of marching everything (marching order and arithmetic do
    not depend on cells the band never reaches: a travel time is at least the distance, at least the
    straight-line distance)."""
    if free.all() and len(src) == free.size:
        return np.zeros(free.shape)
    speed = None
    if clearance > 0.0:
        near = cv2.distanceTransform(free.view(np.uint8), cv2.DIST_L2, 3) * dx
        speed = 1.0 / (1.0 + np.clip((clearance - near) / clearance, 0.0, 1.0))
    box = _band_window(free.shape, src, dx, max_dist) if window else None
    if box is None:
        return _march_crop(free, src, dx, max_dist, speed)
    r0, r1, c0, c1 = box
    out = np.full(free.shape, np.inf)
    out[r0:r1, c0:c1] = _march_crop(
        np.ascontiguousarray(free[r0:r1, c0:c1]),
        src - np.array([r0, c0]),
        dx,
        max_dist,
        None if speed is None else np.ascontiguousarray(speed[r0:r1, c0:c1]),
    )
    return out


#: cells beyond the band's reach that a windowed march keeps (first-order fast marching never
#: under-estimates a straight-line distance by a whole cell; two cells leave room)
WINDOW_MARGIN_CELLS = 2


def _band_window(
    shape: tuple[int, ...], src: NDArray[np.int64], dx: float, max_dist: float | None
) -> Box | None:
    """The part of a grid of ``shape`` that a march from ``src`` stopped at ``max_dist`` can reach, or
    None when that is (nearly) all of it."""
    if max_dist is None or not math.isfinite(max_dist):
        return None
    reach = int(math.ceil(max_dist / dx)) + WINDOW_MARGIN_CELLS
    rows, cols = int(shape[0]), int(shape[1])
    sources = (int(src[:, 0].min()), int(src[:, 0].max()) + 1, int(src[:, 1].min()), int(src[:, 1].max()) + 1)
    r0, r1, c0, c1 = crop_box((rows, cols), sources, reach)
    if (r1 - r0) * (c1 - c0) > 0.9 * rows * cols:
        return None
    return r0, r1, c0, c1


def _march_crop(
    free: NDArray[np.bool_],
    src: NDArray[np.int64],
    dx: float,
    max_dist: float | None,
    speed: NDArray[np.float64] | None,
) -> NDArray[np.float64]:
    """One scikit-fmm march over all of ``free`` (``speed``: travel time instead of distance)."""
    phi = np.ones(free.shape)
    phi[src[:, 0], src[:, 1]] = 0.0
    kwargs = {} if max_dist is None else {"narrow": float(max_dist)}
    masked = np.ma.MaskedArray(phi, ~free)
    if speed is not None:
        dist = skfmm.travel_time(masked, speed, dx=dx, order=1, **kwargs)
    else:
        dist = skfmm.distance(masked, dx=dx, order=1, **kwargs)
    if np.ma.isMaskedArray(dist):
        out = np.asarray(dist.filled(np.inf), dtype=np.float64)
    else:
        out = np.asarray(dist, dtype=np.float64)
    out[~free] = np.inf
    return out


def distance_from(
    traversible: NDArray[np.bool_],
    source_cell: tuple[int, int],
    resolution: float,
    crop: Box | None = None,
    max_dist: float | None = None,
) -> NDArray[np.float64]:
    """Full-grid geodesic distances (metres) from ``source_cell``; ``inf`` outside ``crop``/unreachable."""
    return compute_field(traversible, source_cell, resolution, crop, max_dist).full()


def grid_digest(grid: NDArray[np.bool_], box: Box) -> int:
    """Cheap content hash of a boolean grid inside ``box`` (to tell whether a map changed)."""
    r0, r1, c0, c1 = box
    part = np.ascontiguousarray(grid[r0:r1, c0:c1])
    return zlib.crc32(np.packbits(part).tobytes()) ^ (part.shape[0] << 16) ^ part.shape[1]


class FieldCache:
    """Reuses distance fields while the traversible crop, the sources and the limits are unchanged."""

    def __init__(self, capacity: int = 8) -> None:
        self.capacity = capacity
        self._items: OrderedDict[tuple[object, ...], DistanceField] = OrderedDict()
        self.hits = 0
        self.misses = 0

    def get(
        self,
        traversible: NDArray[np.bool_],
        sources: ArrayLike,
        resolution: float,
        box: Box | None = None,
        max_dist: float | None = None,
        scale: int = 1,
    ) -> DistanceField:
        src = np.asarray(sources, dtype=np.int64).reshape(-1, 2)
        full_box = box if box is not None else (0, traversible.shape[0], 0, traversible.shape[1])
        key = (
            src.tobytes(),
            full_box,
            max_dist,
            resolution,
            scale,
            traversible.shape,
            grid_digest(traversible, full_box),
        )
        field = self._items.get(key)
        if field is not None:
            self.hits += 1
            self._items.move_to_end(key)
            return field
        self.misses += 1
        field = compute_field(traversible, src, resolution, full_box, max_dist, scale=scale)
        self._items[key] = field
        if len(self._items) > self.capacity:
            self._items.popitem(last=False)
        return field

    def clear(self) -> None:
        self._items.clear()
