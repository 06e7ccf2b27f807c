"""Ground-truth detector: turns the simulator's instance image into detections, with optional noise.

Which instances are reported: every visible instance whose category (from the instance -> category
table) is a goal category, named by that goal category. With ``report_other=True`` instances of any
other non-structural category are reported too, under their raw category name, at most ``max_other``
of them per frame (those with the most pixels): each detection costs a full-image mask, so the context
objects' cost per frame stays bounded. The team map adds their categories to its category layer, where
the semantic planner finds them. Structural categories (floor, wall, ...) and unknown instances are
never reported. The registered ``oracle`` reports ``perception.context_objects`` of them (default 8).

The instance image is ground truth, so it is not part of an observation: the simulator side hands it to
the oracle through ``instance_source`` (a :data:`conav.core.types.InstanceSource`, wired by eval/).

Noise (seeded by ``reset(rng)``): each visible object is missed with probability ``miss_rate``; with
probability ``false_positive_rate`` per frame, one false detection of the frame's target category is
added on a random rectangle of the image (pixels with valid depth that belong to no instance of the
target category), with a score drawn uniformly in [score_threshold, 1].
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from conav.core.config import PerceptionConfig
from conav.core.errors import InputError
from conav.core.interfaces import Detector
from conav.core.types import (
    GOAL_CATEGORIES,
    STRUCTURE_CATEGORIES,
    Detection,
    InstanceSource,
    Observation,
)
from conav.perception.pixel_counts import visible_instance_counts


class _InstanceLike(Protocol):
    id: int
    category: str
    goal_category: str | None


def instance_category_table(instances: Iterable[_InstanceLike]) -> dict[int, str]:
    """Instance id -> category: the goal category where there is one, else the raw category.

    Accepts the values of ``Scene.instances`` (anything with ``id``, ``category``, ``goal_category``).
    """
    return {int(i.id): (i.goal_category or i.category) for i in instances}


class OracleDetector(Detector):
    """Detections from ground-truth instance ids (score 1.0, mask = instance pixels with valid depth)."""

    name = "oracle"

    def __init__(
        self,
        instance_categories: Mapping[int, str] | None = None,
        config: PerceptionConfig | None = None,
        report_other: bool = False,
        goal_categories: tuple[str, ...] = GOAL_CATEGORIES,
        instance_source: InstanceSource | None = None,
        max_other: int | None = None,
    ) -> None:
        self.config = config if config is not None else PerceptionConfig()
        for field_name in ("miss_rate", "false_positive_rate"):
            value = getattr(self.config, field_name)
            if not 0.0 <= value <= 1.0:
                raise InputError(f"perception.{field_name}: must be in [0, 1], got {value}")
        if self.config.min_pixels < 1:
            raise InputError(f"perception.min_pixels: must be >= 1, got {self.config.min_pixels}")
        if max_other is not None and max_other < 0:
            raise InputError(f"perception.context_objects: must be >= 0, got {max_other}")
        self.report_other = report_other
        #: the simulator side's ground-truth instance image of an observation's frame
        self.instance_source = instance_source
        self.max_other = max_other
        self.goal_categories = tuple(goal_categories)
        self._rng = np.random.default_rng(0)
        self._lut = np.zeros(1, dtype=np.int32)
        self._names: list[str] = [""]
        self.set_scene_categories(instance_categories or {})

    def reset(self, rng: np.random.Generator) -> None:
        self._rng = rng

    def set_scene_categories(self, mapping: Mapping[int, str]) -> None:
        """Set the instance id -> category table of the current scene (called at episode start)."""
        names: list[str] = [""]  # code 0 = not reported
        codes: dict[str, int] = {}
        goal_codes: list[int] = [0]
        ids = [int(i) for i in mapping]
        if any(i < 0 for i in ids):
            raise InputError("oracle detector: instance ids must be >= 0")
        lut = np.zeros(max(ids, default=0) + 1, dtype=np.int32)
        for iid in sorted(ids):
            cat = mapping[iid]
            if iid == 0 or not self._reported(cat):
                continue
            if cat not in codes:
                codes[cat] = len(names)
                names.append(cat)
                goal_codes.append(int(cat in self.goal_categories))
            lut[iid] = codes[cat]
        self._lut = lut
        self._names = names
        self._is_goal = np.asarray(goal_codes, dtype=bool)

    def _reported(self, category: str) -> bool:
        if category in self.goal_categories:
            return True
        return self.report_other and bool(category) and category not in STRUCTURE_CATEGORIES

    def set_instance_source(self, source: InstanceSource) -> None:
        """Where the ground-truth instance images come from (the simulator; called at episode start)."""
        self.instance_source = source

    def _instance(self, obs: Observation) -> NDArray[np.int32]:
        if self.instance_source is None:
            raise InputError(
                "oracle detector: no ground-truth instance images (it runs only inside the simulator)"
            )
        inst = self.instance_source(obs)
        if inst is None or inst.shape != obs.depth.shape:
            raise InputError("oracle detector: no instance image of the observation's size")
        return inst

    def detect(self, obs: Observation) -> list[Detection]:
        inst = self._instance(obs)
        cfg = self.config
        # pixel counts of every instance id with valid depth (ids beyond the table are unknown)
        counts = visible_instance_counts(inst, obs.depth, len(self._lut))
        counts[0] = 0
        visible = np.flatnonzero((counts >= cfg.min_pixels) & (self._lut[: len(counts)] > 0))
        if self.max_other is not None and len(visible):
            other = visible[~self._is_goal[self._lut[visible]]]
            if len(other) > self.max_other:
                keep = other[np.argsort(-counts[other], kind="stable")[: self.max_other]]
                visible = np.sort(np.concatenate([visible[self._is_goal[self._lut[visible]]], keep]))
        if cfg.miss_rate > 0.0 and len(visible):
            visible = visible[self._rng.random(len(visible)) >= cfg.miss_rate]
        valid = obs.depth > 0
        # ids where the depth is valid, else 0 (never reported): one pass per mask instead of two
        seen_ids = np.where(valid, inst, 0) if len(visible) else inst
        dets = [
            Detection(
                mask=seen_ids == iid,
                category=self._names[self._lut[iid]],
                score=1.0,
                instance_id=int(iid),
            )
            for iid in visible
        ]
        if cfg.false_positive_rate > 0.0 and self._rng.random() < cfg.false_positive_rate:
            fp = self._false_positive(obs, inst, valid)
            if fp is not None:
                dets.append(fp)
        return dets

    def _false_positive(
        self, obs: Observation, inst: NDArray[np.int32], valid: NDArray[np.bool_]
    ) -> Detection | None:
        """One false detection of the target category on a random rectangle of non-target pixels."""
        h, w = valid.shape
        rng = self._rng
        rh = int(rng.integers(max(1, h // 16), max(2, h // 4) + 1))
        rw = int(rng.integers(max(1, w // 16), max(2, w // 4) + 1))
        r0 = int(rng.integers(0, h - rh + 1))
        c0 = int(rng.integers(0, w - rw + 1))
        score = float(rng.uniform(self.config.score_threshold, 1.0))
        mask = np.zeros_like(valid)
        mask[r0 : r0 + rh, c0 : c0 + rw] = valid[r0 : r0 + rh, c0 : c0 + rw]
        target_code = self._code_of(obs.target_category)
        if target_code:
            block = inst[r0 : r0 + rh, c0 : c0 + rw]
            inside = (block >= 0) & (block < len(self._lut))
            codes = np.where(inside, self._lut[np.where(inside, block, 0)], 0)
            mask[r0 : r0 + rh, c0 : c0 + rw] &= codes != target_code
        if int(mask.sum()) < self.config.min_pixels:
            return None
        return Detection(mask=mask, category=obs.target_category, score=score, instance_id=None)

    def _code_of(self, category: str) -> int:
        try:
            return self._names.index(category)
        except ValueError:
            return 0
