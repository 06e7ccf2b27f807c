"""The team's map: one voxel map per robot, merged incrementally into shared 2D grids.

Each ``update`` back-projects one robot's depth frame with the pose the robot *believes*
(``obs.pose``, moved into the team frame by that robot's alignment), adds it to the robot's voxel map,
and merges only what this frame changed into the team grids:

- ``explored``: cell of any voxel (floor included) below ``max_height``;
- ``floor``: cell of a voxel wholly below ``obstacle_min_height``;
- ``obstacle``: with ``free_space_evidence`` (default), cells whose occupancy log-odds is positive:
  a frame with a point in the cell's obstacle band (from a voxel with at least ``obstacle_min_hits``
  hits) adds ``logodds_hit``, a frame whose rays pass through the cell before their first hit adds
  ``logodds_miss`` (``freespace.py``), clamped to [logodds_min, logodds_max], so noise obstacles are
  cleared by later views (a return always blocks its cell until a later frame sees through it: the
  robots never drive into something just seen); without it, cells of a voxel in the band once its
  hit count reaches ``obstacle_min_hits`` (per robot), never cleared. ``mark_collision`` adds
  ``logodds_bump`` to the cells ahead of a robot that bumped (without free-space evidence they stay
  obstacles for good);
- ``topview``: colour of the highest voxel per cell (over all robots);
- ``category``: index (into ``categories``) of the last detected object category whose points fell in
  the cell. The list starts with the goal categories and grows, in order of first detection, with every
  other category the detector reports (a sink, a nightstand: the context a semantic planner needs), up to
  ``max_categories`` (indices never change; later categories beyond the cap are not mapped);
- targets: detections of the target category, accumulated per cell (see ``targets.py``); with
  ``evidence``, every frame (with or without detections) also adds its evidence to the cells of the
  candidate objects it saw (``evidence.py``).

With ``free_space_evidence`` the cells a frame saw through are also explored floor (so that depth
holes leave no unknown gaps to become frontiers); ``outlier_filter`` drops flying pixels and isolated
points before anything is mapped. Every step costs O(points of the frame) (plus the frame's virtual
scan), never a pass over the map. Apart from obstacles (above), the maps are monotone.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from conav.core.config import MapConfig
from conav.core.geometry import MapGeometry
from conav.core.interfaces import MapSnapshot, TargetObject
from conav.core.types import GOAL_CATEGORIES, CameraIntrinsics, Detection, Observation, Pose
from conav.mapping.freespace import (
    CARVE_MARGIN,
    FreeSpaceCarver,
    edge_pixels,
    flying_pixels,
    isolated_points,
    range_weighted_hits,
)
from conav.mapping.projection import FrameProjector
from conav.mapping.targets import EvidenceSettings, TargetAccumulator
from conav.mapping.voxels import VoxelLayout, VoxelMap

Alignment = tuple[float, float, float]
#: default cap on the categories of the category layer (the voxel maps label with uint8)
MAX_CATEGORIES = 64


def apply_alignment(alignment: Alignment, pose: Pose) -> Pose:
    """Pose in the team frame of a pose in a robot's odometry frame (SE(2): rotate by dyaw, shift)."""
    dx, dy, dyaw = alignment
    c, s = math.cos(dyaw), math.sin(dyaw)
    return Pose(dx + c * pose.x - s * pose.y, dy + s * pose.x + c * pose.y, pose.yaw + dyaw)


class TeamMap:
    """Per-robot semantic voxel maps and the team's merged 2D grids (see module docstring)."""

    def __init__(
        self,
        geometry: MapGeometry,
        config: MapConfig,
        num_robots: int,
        floor_z: float = 0.0,
        categories: tuple[str, ...] = GOAL_CATEGORIES,
        alignments: list[Alignment] | None = None,
        footprint_radius: float = 0.0,
        max_range: float = 5.0,
        max_categories: int = MAX_CATEGORIES,
        evidence: EvidenceSettings | None = None,
    ) -> None:
        if num_robots < 1:
            raise ValueError("num_robots must be >= 1")
        if alignments is not None and len(alignments) != num_robots:
            raise ValueError(f"got {len(alignments)} alignments for {num_robots} robots")
        if not 1 <= config.obstacle_min_hits <= 255:
            raise ValueError("map config: obstacle_min_hits must be in [1, 255]")
        if config.pixel_stride < 1:
            raise ValueError("map config: pixel_stride must be >= 1")
        self.geometry = geometry
        self.config = config
        self.num_robots = num_robots
        self.floor_z = floor_z
        if not len(categories) <= max_categories <= 255:
            raise ValueError(f"max_categories must be in [{len(categories)}, 255], got {max_categories}")
        self.categories = tuple(categories)
        self.max_categories = max_categories
        self._category_index = {c: k for k, c in enumerate(self.categories)}
        self.alignments: list[Alignment] = list(alignments or [(0.0, 0.0, 0.0)] * num_robots)
        self.footprint_radius = footprint_radius
        #: farthest depth the camera returns (bounds the virtual scan of free space)
        self.max_range = max_range
        self.layout = VoxelLayout.from_config(geometry, config)
        self._robots = [VoxelMap(self.layout) for _ in range(num_robots)]
        shape = geometry.shape
        self.obstacle = np.zeros(shape, dtype=bool)
        self.explored = np.zeros(shape, dtype=bool)
        self.floor = np.zeros(shape, dtype=bool)
        self.topview = np.zeros(shape + (3,), dtype=np.uint8)
        self.category = np.full(shape, -1, dtype=np.int16)
        self._top_layer = np.full(geometry.rows * geometry.cols, -1, dtype=np.int16)
        self._bbox: list[int] | None = None
        self._projectors: dict[tuple[CameraIntrinsics, int], FrameProjector] = {}
        self._carvers: dict[CameraIntrinsics, FreeSpaceCarver] = {}
        #: occupancy log-odds per cell, and the last update that hit a cell
        self.logodds = np.zeros(geometry.rows * geometry.cols, dtype=np.float32)
        self._hit_stamp = np.zeros(geometry.rows * geometry.cols, dtype=np.int64)
        self._targets: dict[str, TargetAccumulator] = {}
        self.evidence = evidence
        self._target_category: str | None = None
        self._order = 0
        self.collisions = 0

    # ----------------------------------------------------------------------------------------- update
    def team_pose(self, robot_id: int, pose: Pose) -> Pose:
        """A robot's believed pose (its odometry frame) in the team frame."""
        return apply_alignment(self.alignments[robot_id], pose)

    def _projector(self, intrinsics: CameraIntrinsics) -> FrameProjector:
        key = (intrinsics, self.config.pixel_stride)
        proj = self._projectors.get(key)
        if proj is None:
            proj = FrameProjector(intrinsics, self.config.pixel_stride)
            self._projectors[key] = proj
        return proj

    def update(self, obs: Observation, detections: list[Detection], target_category: str) -> None:
        """Integrate one robot's frame (depth, colour, detections) into its voxel map and the team grids."""
        rid = obs.robot_id
        if not 0 <= rid < self.num_robots:
            raise ValueError(f"robot_id {rid} outside [0, {self.num_robots})")
        self._order += 1
        self._target_category = target_category
        pose = self.team_pose(rid, obs.pose)
        proj = self._projector(obs.intrinsics)
        cfg = self.config
        exclude, sampled = None, None
        if cfg.outlier_filter:
            sampled = proj.sample(obs.depth).reshape(proj.sampled_shape)
            edges = flying_pixels if cfg.outlier_edges == "flying" else edge_pixels
            exclude = edges(sampled, cfg.outlier_edge_jump)
        frame = proj.project(obs.depth, pose, obs.camera_height, obs.camera_pitch, 0.0, exclude, sampled)
        keep, cell, layer = self.layout.locate(frame.x, frame.y, frame.z, cfg.max_height)
        lay = self.layout
        if cfg.outlier_filter:
            above = np.flatnonzero(layer >= lay.floor_layers)
            lonely = above[isolated_points(cell[above], self.geometry, cfg.outlier_min_points)]
            if len(lonely):
                ok = np.ones(len(keep), dtype=bool)
                ok[lonely] = False
                keep, cell, layer = keep[ok], cell[ok], layer[ok]
        if cfg.target_min_agreement > 0:
            self._accumulator(target_category).observe(cell)
        pix = frame.pixels[keep]
        vox = cell * lay.layers + layer
        upd = self._robots[rid].integrate(vox)
        new = upd.new
        ncell, nlayer = cell[new], layer[new]
        # colours matter only where this frame created voxels (a voxel keeps its first colour)
        colours = proj.gather(obs.rgb, pix[new]) if obs.rgb is not None else None
        if colours is not None:
            self._robots[rid].paint(vox[new], colours)
        self.explored.reshape(-1)[ncell] = True
        self.floor.reshape(-1)[ncell[nlayer < lay.floor_layers]] = True
        lo, hi = lay.obstacle_layers
        band = (layer >= lo) & (layer < hi)
        if cfg.free_space_evidence:
            if cfg.obstacle_min_hits > 1:
                band &= upd.hits_before >= cfg.obstacle_min_hits - 1
            fx = frame.x if len(keep) == len(frame.x) else frame.x[keep]
            fy = frame.y if len(keep) == len(frame.y) else frame.y[keep]
            robust = cfg.outlier_filter
            free, ghosts = self._carver(obs.intrinsics).scan(
                self.geometry,
                pose,
                obs.camera_height,
                obs.camera_pitch,
                pix,
                fx,
                fy,
                layer >= lay.floor_layers,
                cfg.obstacle_min_height,
                cfg.outlier_front_share if robust else 0.0,
                cfg.outlier_carve_margin if robust else CARVE_MARGIN,
            )
            if ghosts is not None:
                band &= ~ghosts
            if robust:
                near = cfg.outlier_hit_range
                hits, weights = range_weighted_hits(cell[band], fx[band], fy[band], pose, near)
                self._evidence(hits, free, weights)
            else:
                self._evidence(cell[band], free)
        else:
            reach = upd.hits_before == cfg.obstacle_min_hits - 1
            self.obstacle.reshape(-1)[cell[np.flatnonzero(reach & band)]] = True
        self._topview(ncell, nlayer, colours)
        self._grow_bbox(ncell)
        seen = self._detections(obs, detections, target_category, pix, cell, vox) if detections else []
        acc = self._targets.get(target_category) if self.evidence is not None else None
        if acc is not None and acc.known:
            fx = frame.x if len(keep) == len(frame.x) else frame.x[keep]
            fy = frame.y if len(keep) == len(frame.y) else frame.y[keep]
            ranges = np.hypot(fx - pose.x, fy - pose.y)
            acc.evidence(cell, vox, ranges, seen, float(cfg.pixel_stride**2))
        if self.footprint_radius > 0:
            self.mark_footprint(pose, self.footprint_radius)

    def _carver(self, intrinsics: CameraIntrinsics) -> FreeSpaceCarver:
        carver = self._carvers.get(intrinsics)
        if carver is None:
            carver = FreeSpaceCarver(
                intrinsics, self.config.pixel_stride, self.max_range, self.geometry.resolution
            )
            self._carvers[intrinsics] = carver
        return carver

    def _evidence(
        self, hits: NDArray[np.int64], free: NDArray[np.int64], weights: NDArray[np.float32] | None = None
    ) -> None:
        """One frame's occupancy evidence: a hit per cell with band points, a miss per cell seen through
        (cells hit by the same frame excepted). Duplicated cells count once. Without ``weights`` a hit
        makes the cell an obstacle; with them (one per cell of ``hits``, unique cells) a hit adds
        ``logodds_hit * weight`` and the cell is an obstacle while its log-odds is positive."""
        cfg = self.config
        L = self.logodds
        gain = np.float32(cfg.logodds_hit) if weights is None else np.float32(cfg.logodds_hit) * weights
        L[hits] = np.minimum(L[hits] + gain, np.float32(cfg.logodds_max))
        self._hit_stamp[hits] = self._order
        free = free[self._hit_stamp[free] != self._order]
        L[free] = np.maximum(L[free] + np.float32(cfg.logodds_miss), np.float32(cfg.logodds_min))
        ob = self.obstacle.reshape(-1)
        ob[hits] = True if weights is None else L[hits] > 0
        ob[free] = L[free] > 0
        self.explored.reshape(-1)[free] = True
        self.floor.reshape(-1)[free] = True
        self._grow_bbox(free)

    def _topview(
        self, ncell: NDArray[np.int64], nlayer: NDArray[np.int64], colours: NDArray[np.uint8] | None
    ) -> None:
        if len(ncell) == 0:
            return
        layer16 = nlayer.astype(np.int16)
        old = self._top_layer[ncell]
        np.maximum.at(self._top_layer, ncell, layer16)
        win = np.flatnonzero((layer16 > old) & (layer16 == self._top_layer[ncell]))
        if colours is not None:
            self.topview.reshape(-1, 3)[ncell[win]] = colours[win]

    def _detections(
        self,
        obs: Observation,
        detections: list[Detection],
        target_category: str,
        pix: NDArray[np.intp],
        cell: NDArray[np.int64],
        vox: NDArray[np.int64],
    ) -> list[tuple[NDArray[np.intp], float]]:
        """Map the detections; return the point indices and score of each target detection."""
        proj = self._projector(obs.intrinsics)
        target_sel: list[NDArray[np.intp]] = []
        hits: list[tuple[NDArray[np.intp], float]] = []
        for det in detections:
            if det.mask.shape != obs.depth.shape:
                raise ValueError(f"detection mask shape {det.mask.shape} != depth shape {obs.depth.shape}")
            sel = np.flatnonzero(proj.gather(det.mask, pix))
            if len(sel) == 0:
                continue
            k = self._category_slot(det.category)
            if k is not None:
                self.category.reshape(-1)[cell[sel]] = k
                self._robots[obs.robot_id].label(vox[sel], k)
            if det.category == target_category:
                target_sel.append(sel)
                hits.append((sel, float(det.score)))
        if target_sel:
            sel = np.concatenate(target_sel) if len(target_sel) > 1 else target_sel[0]
            acc = self._accumulator(target_category)
            acc.add(cell[sel], vox[sel], obs.robot_id, self._order)
        return hits

    def _category_slot(self, category: str) -> int | None:
        """Index of ``category`` in the category layer, adding it while there is room (else None)."""
        k = self._category_index.get(category)
        if k is None and category and len(self.categories) < self.max_categories:
            k = len(self.categories)
            self.categories = (*self.categories, category)
            self._category_index[category] = k
        return k

    def _accumulator(self, category: str) -> TargetAccumulator:
        acc = self._targets.get(category)
        if acc is None:
            cfg = self.config
            acc = TargetAccumulator(
                self.layout,
                category,
                cfg.target_min_cells,
                cfg.target_min_frames,
                cfg.target_min_agreement,
                self.evidence,
            )
            self._targets[category] = acc
        return acc

    def _grow_bbox(self, cells: NDArray[np.int64]) -> None:
        if len(cells) == 0:
            return
        rows, cols = np.divmod(cells, self.geometry.cols)
        r0, r1 = int(rows.min()), int(rows.max()) + 1
        c0, c1 = int(cols.min()), int(cols.max()) + 1
        b = self._bbox
        self._bbox = (
            [r0, r1, c0, c1] if b is None else [min(b[0], r0), max(b[1], r1), min(b[2], c0), max(b[3], c1)]
        )

    # ------------------------------------------------------------------------------- direct marking
    def _patch_cells(self, pose: Pose, forward: tuple[float, float], lateral: float) -> NDArray[np.int64]:
        """Flat cells of the rectangle [forward0, forward1] ahead x [-lateral, lateral] sideways of pose."""
        step = self.geometry.resolution / 2.0
        f = np.arange(forward[0], forward[1] + 1e-9, step)
        s = np.arange(-lateral, lateral + 1e-9, step)
        ff, ss = np.meshgrid(f, s)
        c, sn = math.cos(pose.yaw), math.sin(pose.yaw)
        x = pose.x + c * ff - sn * ss
        y = pose.y + sn * ff + c * ss
        return self._cells_inside(x.ravel(), y.ravel())

    def _cells_inside(self, x: NDArray[np.float64], y: NDArray[np.float64]) -> NDArray[np.int64]:
        rows, cols = self.geometry.world_to_cell(x, y)
        ok = self.geometry.inside(rows, cols)
        return np.unique(rows[ok] * self.geometry.cols + cols[ok])

    def mark_collision(
        self, pose: Pose, robot_radius: float, forward_step: float, robot_id: int | None = None
    ) -> None:
        """Mark the cells just ahead of a robot that bumped into something as obstacles.

        The patch is 2 * radius wide and min(10 cm, forward_step) deep, starting at the robot's front
        (``radius`` ahead of its centre). ``pose`` is the robot's belief; with ``robot_id`` it is moved
        into the team frame by that robot's alignment.
        """
        if robot_id is not None:
            pose = self.team_pose(robot_id, pose)
        depth = min(0.10, forward_step) if forward_step > 0 else 0.10
        cells = self._patch_cells(pose, (robot_radius, robot_radius + depth), robot_radius)
        if self.config.free_space_evidence:
            # evidence like a hit, only stronger: a bump in space seen free many times (a scrape along
            # a wall to the side, from actuation noise) does not wall the robot in; repeated bumps do
            L = self.logodds
            cfg = self.config
            L[cells] = np.minimum(L[cells] + np.float32(cfg.logodds_bump), np.float32(cfg.logodds_max))
            self.obstacle.reshape(-1)[cells] = L[cells] > 0
        else:
            self.obstacle.reshape(-1)[cells] = True
        self.explored.reshape(-1)[cells] = True
        self._grow_bbox(cells)
        self.collisions += 1

    def mark_footprint(self, pose: Pose, radius: float) -> None:
        """Mark the disk a robot stands on as seen floor (it is there, so the floor is free)."""
        step = self.geometry.resolution / 2.0
        offs = np.arange(-radius, radius + 1e-9, step)
        dx, dy = np.meshgrid(offs, offs)
        inside = dx**2 + dy**2 <= radius**2
        cells = self._cells_inside(pose.x + dx[inside], pose.y + dy[inside])
        self.explored.reshape(-1)[cells] = True
        self.floor.reshape(-1)[cells] = True
        self._grow_bbox(cells)

    # ---------------------------------------------------------------------------------------- access
    def add_belief(self, category: str, cells: NDArray[np.int64], llr: float) -> None:
        """Evidence from outside the frames (a second opinion) on the cells of a candidate of ``category``."""
        acc = self._targets.get(category)
        if acc is not None and len(cells):
            g = self.geometry
            acc.add_belief(np.asarray(cells[:, 0] * g.cols + cells[:, 1], dtype=np.int64), llr)

    @property
    def known_bbox(self) -> tuple[int, int, int, int] | None:
        """(row0, row1, col0, col1), inclusive-exclusive, of everything marked so far."""
        return None if self._bbox is None else (self._bbox[0], self._bbox[1], self._bbox[2], self._bbox[3])

    def targets(self, category: str | None = None) -> list[TargetObject]:
        """Target objects of ``category`` (default: the target of the latest update)."""
        cat = category if category is not None else self._target_category
        acc = self._targets.get(cat) if cat is not None else None
        return list(acc.objects()) if acc is not None else []

    def snapshot(self) -> MapSnapshot:
        """A view of the team grids (shares memory with the map: do not modify)."""
        return MapSnapshot(
            geometry=self.geometry,
            obstacle=self.obstacle,
            explored=self.explored,
            floor=self.floor,
            topview=self.topview,
            category=self.category,
            categories=self.categories,
            targets=self.targets(),
            known_bbox=self.known_bbox,
            top_layer=self._top_layer.reshape(self.geometry.shape),
            layer_z0=self.layout.z_min,
        )

    def robot_map(self, robot_id: int) -> VoxelMap:
        return self._robots[robot_id]

    def stats(self) -> dict[str, Any]:
        """Voxel and frame counts per robot (cheap), plus grid cell counts (one pass over the grids)."""
        robots = [{"voxels": m.voxel_count, "frames": m.frames} for m in self._robots]
        return {
            "robots": robots,
            "voxels": sum(r["voxels"] for r in robots),
            "frames": sum(r["frames"] for r in robots),
            "explored_cells": int(np.count_nonzero(self.explored)),
            "obstacle_cells": int(np.count_nonzero(self.obstacle)),
            "floor_cells": int(np.count_nonzero(self.floor)),
            "collisions": self.collisions,
            "targets": len(self.targets()),
        }
