"""Accumulation of target-category detections into team-map cells, and grouping into objects.

Per cell: frames that put a target point in it, distinct target voxels (points after voxel
de-duplication), which robot saw it first, and (with ``min_agreement`` > 0) frames that put any point
in it: an object's agreement is the share of the frames observing its cells that detected it there.
Connected groups (8-neighbour) of target cells are the target objects. An object's ``frames`` is the
largest frame count of any of its cells (a lower bound of the frames that saw any part of it, exact
for compact objects).

With ``evidence`` (``verify.enabled``) every cell also keeps a log-odds that it belongs to the target
(``evidence.py``): each frame that saw a candidate object (its target voxels) adds one piece of
evidence to all the candidate's cells, a detection's when the frame's target detections covered it and
a miss's (by how well the frame saw it) when they did not. Cells whose log-odds fell to ``drop_belief``
belong to no object, so a candidate seen well without detections disappears (its cells come back only
with new detections), and objects apart by a cell or more stay separate candidates, each with its own
evidence; an object's ``belief`` is the median of its cells' log-odds.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from conav.core.config import TeamConfig
from conav.core.interfaces import TargetObject
from conav.mapping.evidence import (
    REALISTIC_RATES,
    EvidenceRates,
    detection_llr,
    detection_probability,
    miss_llr,
    rates_for_detector,
)
from conav.mapping.voxels import VoxelLayout

#: clamps of the per-cell log-odds (bounded evidence can still change its mind)
LOGODDS_MIN = -6.0
LOGODDS_MAX = 12.0
#: an object's belief is this percentile of its cells' log-odds (the median)
BELIEF_PERCENTILE = 50.0
#: a frame detected a candidate when this share of its points that saw it lie in target detections
DETECTED_SHARE = 0.25


class EvidenceSettings:
    """What the per-cell evidence needs: the detector's score threshold, the score weight, the drop level
    and the detector's error rates."""

    def __init__(
        self,
        score_threshold: float,
        score_weight: float,
        drop_belief: float,
        rates: EvidenceRates = REALISTIC_RATES,
    ) -> None:
        self.score_threshold = float(score_threshold)
        self.score_weight = float(score_weight)
        self.drop_belief = float(drop_belief)
        self.rates = rates

    @classmethod
    def from_config(cls, cfg: TeamConfig) -> EvidenceSettings:
        """The settings of a team: its detector's threshold and rates, the ``verify`` section's weights."""
        rates = rates_for_detector(cfg.perception.name, cfg.verify.rates)
        return cls(cfg.perception.score_threshold, cfg.verify.score_weight, cfg.verify.drop_belief, rates)


class TargetAccumulator:
    """Target evidence of one category, for the whole team."""

    def __init__(
        self,
        layout: VoxelLayout,
        category: str,
        min_cells: int,
        min_frames: int,
        min_agreement: float = 0.0,
        evidence: EvidenceSettings | None = None,
    ) -> None:
        self.layout = layout
        self.category = category
        self.min_cells = min_cells
        self.min_frames = min_frames
        self.min_agreement = float(min_agreement)
        n = layout.cells
        self.frames = np.zeros(n, dtype=np.int32)
        self.observed = np.zeros(n, dtype=np.int32) if self.min_agreement > 0 else None
        self.points = np.zeros(n, dtype=np.int32)
        self.first_order = np.zeros(n, dtype=np.int64)  # 0 = never seen
        self.first_robot = np.zeros(n, dtype=np.int16)
        self._voxel_seen = np.zeros(layout.size, dtype=np.uint8)
        self._owner = np.zeros(layout.size, dtype=np.int32)
        self._bbox: list[int] | None = None  # row0, row1, col0, col1 (inclusive-exclusive)
        self._objects: list[TargetObject] | None = []
        self.evidence_settings = evidence
        self._rates = evidence.rates.for_category(category) if evidence is not None else REALISTIC_RATES
        #: per-cell log-odds of belonging to the target, and the object (index + 1) of each cell at the
        #: last ``objects`` (0 = none)
        self.logodds = np.zeros(n, dtype=np.float32) if evidence is not None else None
        self._label = np.zeros(n, dtype=np.int32) if evidence is not None else None
        self._members: list[NDArray[np.int64]] = []  # flat cells of each labelled object

    @property
    def known(self) -> bool:
        """Has any target point been added?"""
        return self._bbox is not None

    def observe(self, cells: NDArray[np.int64]) -> None:
        """One frame's points (any category) fell in ``cells`` (duplicates count once)."""
        if self.observed is not None and len(cells):
            self.observed[cells] = self.observed[cells] + 1
            self._objects = None

    def add(self, cells: NDArray[np.int64], voxels: NDArray[np.int64], robot_id: int, order: int) -> None:
        """One frame's target points (their cells and voxels) seen by ``robot_id``; ``order`` >= 1."""
        if len(cells) == 0:
            return
        seen = self._voxel_seen[voxels]
        self._voxel_seen[voxels] = 1
        fresh = np.flatnonzero(seen == 0)
        vf = voxels[fresh]
        self._owner[vf] = fresh
        new = fresh[self._owner[vf] == fresh]
        np.add.at(self.points, cells[new], 1)
        before = self.frames[cells]
        self.frames[cells] = before + 1  # duplicates within the frame count once
        first = cells[before == 0]
        self.first_robot[first] = robot_id
        self.first_order[first] = order
        rows, cols = np.divmod(cells, self.layout.geometry.cols)
        r0, r1 = int(rows.min()), int(rows.max()) + 1
        c0, c1 = int(cols.min()), int(cols.max()) + 1
        if self._bbox is None:
            self._bbox = [r0, r1, c0, c1]
        else:
            b = self._bbox
            self._bbox = [min(b[0], r0), max(b[1], r1), min(b[2], c0), max(b[3], c1)]
        self._objects = None

    def evidence(
        self,
        cells: NDArray[np.int64],
        voxels: NDArray[np.int64],
        ranges: NDArray[np.float64],
        hits: list[tuple[NDArray[np.intp], float]],
        pixels_per_point: float,
    ) -> None:
        """One frame's evidence (after its ``add``): ``cells`` / ``voxels`` / ``ranges`` (m) of all its
        points; ``hits``: the point indices of each target detection and its score.

        Per candidate (the objects of the last ``objects``) the frame is one piece of evidence, given to
        all its cells: a detection (``DETECTED_SHARE`` of the points that saw the candidate lie in target
        detections; the best score counts) or a miss, by how well the frame saw it. Cells a detection
        covered that belong to no candidate yet get the detection's evidence."""
        L, label, ev = self.logodds, self._label, self.evidence_settings
        if L is None or label is None or ev is None or len(cells) == 0:
            return
        k = len(self._members) + 1
        lab = label[cells]
        seen = np.flatnonzero(self._voxel_seen[voxels] & (lab > 0))
        count = np.bincount(lab[seen], minlength=k).astype(np.float64)
        hit_count = np.zeros(k, dtype=np.float64)
        best = np.full(k, -np.inf)
        changed = False
        for sel, score in hits:
            hl = lab[sel]
            per = np.bincount(hl, minlength=k).astype(np.float64)
            hit_count += per
            best[per > 0] = np.maximum(best[per > 0], score)
            fresh = np.unique(cells[sel[hl == 0]])  # covered, in no candidate yet
            if len(fresh):
                score_arr = np.array([score])
                llr = float(detection_llr(score_arr, ev.score_threshold, ev.score_weight, self._rates)[0])
                L[fresh] = np.clip(L[fresh] + np.float32(llr), LOGODDS_MIN, LOGODDS_MAX)
                changed = True
        dist = np.bincount(lab[seen], weights=ranges[seen], minlength=k) / np.maximum(count, 1.0)
        llr_k = miss_llr(detection_probability(count * pixels_per_point, dist, self._rates), self._rates)
        detected = (hit_count > 0) & (hit_count >= DETECTED_SHARE * count)
        if detected.any():
            llr_k[detected] = detection_llr(best[detected], ev.score_threshold, ev.score_weight, self._rates)
        for j in np.flatnonzero(llr_k != 0.0):
            if j == 0:
                continue
            m = self._members[j - 1]
            L[m] = np.clip(L[m] + np.float32(llr_k[j]), LOGODDS_MIN, LOGODDS_MAX)
            changed = True
        if changed:
            self._objects = None

    def add_belief(self, cells: NDArray[np.int64], llr: float) -> None:
        """Evidence from outside the frames (a second opinion on a candidate): ``llr`` added to ``cells``."""
        if self.logodds is None or len(cells) == 0:
            return
        L = self.logodds
        L[cells] = np.clip(L[cells] + np.float32(llr), LOGODDS_MIN, LOGODDS_MAX)
        self._objects = None

    def objects(self) -> list[TargetObject]:
        """Connected groups of target cells, in the order they were first seen (cached until add)."""
        if self._objects is not None:
            return self._objects
        if self._bbox is None:  # observed, never detected
            self._objects = []
            return self._objects
        g = self.layout.geometry
        r0, r1, c0, c1 = self._bbox
        shape = g.shape
        frames = self.frames.reshape(shape)[r0:r1, c0:c1]
        points = self.points.reshape(shape)[r0:r1, c0:c1]
        order = self.first_order.reshape(shape)[r0:r1, c0:c1]
        robot = self.first_robot.reshape(shape)[r0:r1, c0:c1]
        member = frames > 0
        logodds = None
        if self.logodds is not None and self._label is not None and self.evidence_settings is not None:
            logodds = self.logodds.reshape(shape)[r0:r1, c0:c1]
            member &= logodds > self.evidence_settings.drop_belief
            self._label.reshape(shape)[r0:r1, c0:c1] = 0
            self._members = []
        count, labels, stats, _ = cv2.connectedComponentsWithStats(member.astype(np.uint8), connectivity=8)
        found: list[tuple[int, TargetObject]] = []
        for k in range(1, count):
            x0, y0, w, h = (int(v) for v in stats[k, :4])
            sub = labels[y0 : y0 + h, x0 : x0 + w] == k
            rr, cc = np.nonzero(sub)
            rr += y0
            cc += x0
            cells = np.stack([rr + r0, cc + c0], axis=1).astype(np.int64)
            x, y = g.cell_to_world(cells[:, 0], cells[:, 1])
            first = int(np.argmin(order[rr, cc]))
            n_frames = int(frames[rr, cc].max())
            agreement = 1.0
            if self.observed is not None:
                seen = int(self.observed.reshape(shape)[r0:r1, c0:c1][rr, cc].sum())
                agreement = float(frames[rr, cc].sum()) / max(seen, 1)
            belief = 0.0
            if logodds is not None and self._label is not None:
                belief = float(np.percentile(logodds[rr, cc], BELIEF_PERCENTILE))
                self._label.reshape(shape)[rr + r0, cc + c0] = len(found) + 1
                self._members.append(cells[:, 0] * g.cols + cells[:, 1])
            obj = TargetObject(
                category=self.category,
                cells=cells,
                centre_xy=(float(x.mean()), float(y.mean())),
                frames=n_frames,
                points=int(points[rr, cc].sum()),
                confirmed=len(cells) >= self.min_cells
                and n_frames >= self.min_frames
                and agreement >= self.min_agreement,
                found_by=int(robot[rr[first], cc[first]]),
                agreement=agreement,
                belief=belief,
            )
            found.append((int(order[rr[first], cc[first]]), obj))
        found.sort(key=lambda t: t[0])
        self._objects = [o for _, o in found]
        return self._objects
