"""Per-robot semantic voxel map: dense arrays over the map footprint times a height band.

Voxel (cell, layer) has flat index ``cell * layers + layer`` with ``cell = row * cols + col`` of the 2D
map geometry, so a cell's voxels are contiguous and sorting voxel indices sorts by (cell, layer).
Arrays are allocated with ``np.zeros`` (lazily backed by the OS), so untouched space costs no memory.

Per voxel: hit count (frames that put a point in it, saturating at 255), colour (of the point that
created it), category (index + 1 into the map's categories, 0 = none). An update costs O(points of the
frame): gathers and scatters at the frame's voxel indices, never a pass over the whole grid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from conav.core.config import MapConfig
from conav.core.geometry import MapGeometry
from conav.mapping.point_kernels import count_hits, locate_points

#: the height band starts this far below the floor (floor noise, small dips)
BELOW_FLOOR_M = 0.2


@dataclass(frozen=True)
class VoxelLayout:
    """Vertical layering of the voxel grid, relative to the floor.

    ``z_min`` is chosen so that ``obstacle_min_height`` falls on a layer boundary: a layer is floor
    when it lies wholly below it, obstacle when it starts in [obstacle_min_height, obstacle_max_height).
    """

    geometry: MapGeometry
    z_min: float
    layers: int
    floor_layers: int
    obstacle_layers: tuple[int, int]  # [first, last) layer indices of the obstacle band

    @classmethod
    def from_config(cls, geometry: MapGeometry, config: MapConfig) -> VoxelLayout:
        res = geometry.resolution
        if not 0.0 < config.obstacle_min_height < config.obstacle_max_height <= config.max_height:
            raise ValueError(
                "map config: need 0 < obstacle_min_height < obstacle_max_height <= max_height, got "
                f"{config.obstacle_min_height}, {config.obstacle_max_height}, {config.max_height}"
            )
        below = math.ceil((config.obstacle_min_height + BELOW_FLOOR_M) / res - 1e-9)
        z_min = config.obstacle_min_height - below * res
        layers = math.ceil((config.max_height - z_min) / res - 1e-9)
        if layers > 255:
            raise ValueError("map config: more than 255 voxel layers; raise the resolution")
        ob_end = math.ceil((config.obstacle_max_height - z_min) / res - 1e-9)
        return cls(geometry, z_min, layers, below, (below, min(ob_end, layers)))

    @property
    def cells(self) -> int:
        return self.geometry.rows * self.geometry.cols

    @property
    def size(self) -> int:
        return self.cells * self.layers

    def layer_bottom(self, layer: NDArray[np.integer]) -> NDArray[np.float64]:
        return self.z_min + np.asarray(layer, dtype=np.float64) * self.geometry.resolution

    def locate(
        self,
        x: NDArray[np.floating],
        y: NDArray[np.floating],
        z_rel: NDArray[np.floating],
        max_height: float,
    ) -> tuple[NDArray[np.intp], NDArray[np.int64], NDArray[np.int64]]:
        """Points inside the map and height band [z_min, max_height): (kept point index, cell, layer)."""
        g = self.geometry
        # float32 rounding can put a point at the very top of the band into layer == layers: it goes in
        # the last layer
        return locate_points(
            np.asarray(x), np.asarray(y), np.asarray(z_rel),
            np.float32(g.origin_x), np.float32(g.origin_y), np.float32(self.z_min),
            np.float32(1.0 / g.resolution), g.rows, g.cols, self.layers, np.float32(max_height),
        )  # fmt: skip


@dataclass
class VoxelUpdate:
    """What one frame changed in a voxel map (all arrays index the frame's kept points)."""

    #: hit count of each point's voxel before this frame
    hits_before: NDArray[np.uint8]
    #: positions (into the frame's kept points) of one point per voxel created by this frame
    new: NDArray[np.intp]


class VoxelMap:
    """One robot's voxel map (colour, category, hit count per 5 cm voxel)."""

    def __init__(self, layout: VoxelLayout) -> None:
        self.layout = layout
        n = layout.size
        self.hits = np.zeros(n, dtype=np.uint8)
        self.colour = np.zeros((n, 3), dtype=np.uint8)
        self.category = np.zeros(n, dtype=np.uint8)
        self._owner = np.zeros(n, dtype=np.int32)  # scratch for de-duplicating a frame's new voxels
        self.voxel_count = 0
        self.frames = 0

    def integrate(self, voxels: NDArray[np.int64]) -> VoxelUpdate:
        """Count one frame's hits at ``voxels`` (one entry per point, duplicates allowed).

        A voxel hit by several points of one frame gains one hit: every point reads the count from
        before the frame.
        """
        h, new = count_hits(self.hits, self._owner, np.asarray(voxels, np.int64))
        self.voxel_count += int(len(new))
        self.frames += 1
        return VoxelUpdate(h, new)

    def paint(self, voxels: NDArray[np.int64], colours: NDArray[np.uint8]) -> None:
        """Set the colour of (new) voxels."""
        # rows of 3 bytes as one opaque item each: a 1D scatter, much faster than per row
        items = np.ascontiguousarray(colours, dtype=np.uint8).view("V3").reshape(-1)
        self.colour.view("V3").reshape(-1)[voxels] = items

    def label(self, voxels: NDArray[np.int64], category_index: int) -> None:
        """Mark voxels as belonging to an object of ``categories[category_index]``."""
        self.category[voxels] = category_index + 1

    def occupied(self, min_hits: int = 1) -> NDArray[np.intp]:
        """Flat indices of voxels hit at least ``min_hits`` times (O(grid): for debugging/export only)."""
        return np.flatnonzero(self.hits >= min_hits)

    def points(
        self, min_hits: int = 1, floor_z: float = 0.0
    ) -> tuple[NDArray[np.float64], NDArray[np.uint8], NDArray[np.int16]]:
        """Voxel centres (N, 3) in world, colours (N, 3) and category indices (N,) (-1 none). O(grid)."""
        idx = self.occupied(min_hits)
        lay = self.layout
        layers = idx % lay.layers
        cell = idx // lay.layers
        rows, cols = np.divmod(cell, lay.geometry.cols)
        x, y = lay.geometry.cell_to_world(rows, cols)
        z = floor_z + lay.layer_bottom(layers) + lay.geometry.resolution / 2.0
        cats = self.category[idx].astype(np.int16) - 1
        return np.stack([x, y, z], axis=1), self.colour[idx], cats
