"""Learned frontier planner (the Multi-SemExp row): a small model predicts, from the team's map, how far
each frontier still is from the target, and the team goes where map cost plus predicted remaining
distance is least. Registered as ``learned``.

Score of robot r for frontier f (higher is better): ``S = -(C(r, f) + alpha * D_hat(f))``, with ``C`` the
geodesic cost on the team's map (as greedy) and ``D_hat`` the model's prediction of the true remaining
distance from the frontier to the nearest goal view point, relative to the other frontiers of the same
decision (only differences between frontiers matter). ``alpha`` is part of the model file: the fit
(``conav train``, in ``eval.learn_fit``) picks it on held-out episodes, and a model that predicts nothing
gets ``alpha = 0``, i.e. plans exactly as greedy. Assignment is greedy de-confliction, as greedy.

The model: gradient-boosted regression trees over per-frontier features read off the team's map
(``FEATURES``): co-occurrence and room evidence for the target (``planning.semantic``), unexplored space
around the frontier at three radii, its length, where it lies relative to the explored area, how far the
nearest robot is, and the decision's context (explored area, number of frontiers, target category).
Trees because the signals interact (room evidence matters for toilets and beds, not for plants) and are
on different scales; they fit in seconds on a CPU, evaluate in well under a millisecond as arrays, and
need nothing but numpy to load (a ``.npz`` file, read without pickle).

Options (``planner.options``): ``model`` (path of a ``.npz`` model; default the bundled one,
``planning/models/learned-default.npz``), plus the frontier options ``keep_bonus`` and ``field_scale``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from conav.core.config import TeamConfig
from conav.core.errors import InputError
from conav.core.interfaces import Assignment, GlobalPlanner, PlanningContext
from conav.core.types import GOAL_CATEGORIES
from conav.planning.classical import FRONTIER_OPTIONS, FrontierPlanner, check_options
from conav.planning.registry import PLANNERS
from conav.planning.semantic import PriorRelatedness, frontier_evidence
from conav.planning.semantic_rooms import room_evidence, unexplored_fractions

#: per-frontier features, in the model's column order (``_rel``: minus the decision's mean)
FEATURES = (
    "E",
    "R",
    "G1",
    "G",
    "G5",
    "size_m",
    "centre_m",
    "cost_m",
    "E_rel",
    "R_rel",
    "G5_rel",
    "centre_rel",
    "cost_rel",
    "explored_m2",
    "frontiers",
    "category",
)
LEARNED_OPTIONS = FRONTIER_OPTIONS | {"model"}
DEFAULT_MODEL = Path(__file__).resolve().parent / "models" / "learned-default.npz"
#: evidence radius (m) and gain radii (m) of the features, as the semantic planner's defaults
EVIDENCE_RADIUS_M = 2.0
GAIN_RADII_M = (1.2, 2.5, 5.0)
MODEL_FORMAT = "conav-learned-frontier/1"


def category_code(name: str) -> float:
    """The target as a number for the trees: its index among the goal categories, -1 for any other."""
    norm = name.lower().replace(" ", "_")
    return float(GOAL_CATEGORIES.index(norm)) if norm in GOAL_CATEGORIES else -1.0


def frontier_features(ctx: PlanningContext, costs: NDArray[np.float64]) -> NDArray[np.float64]:
    """(frontiers, len(FEATURES)) features of every frontier of ``ctx`` from the team's map only;
    ``costs`` (robots, frontiers) are the geodesic costs (m, inf where unreachable)."""
    snap = ctx.map
    frontiers = ctx.frontiers
    n = len(frontiers)
    if n == 0:
        return np.zeros((0, len(FEATURES)))
    res = snap.geometry.resolution
    strengths: list[list[tuple[str, float]]] = []
    evidence, _ = frontier_evidence(
        snap, frontiers, ctx.target_category, PriorRelatedness(), EVIDENCE_RADIUS_M, strengths
    )
    room = np.array([room_evidence(ctx.target_category, near)[0] for near in strengths])
    g1, g, g5 = unexplored_fractions(snap, frontiers, GAIN_RADII_M)
    targets = np.array([f.target_xy for f in frontiers], dtype=np.float64)
    r0, _, c0, _ = snap.known_bbox or (0, 0, 0, 0)
    if snap.known_bbox is None:
        rows, cols = np.nonzero(snap.explored)
    else:  # everything explored lies in the known box: the same cells, found in far fewer
        rows, cols = np.nonzero(snap.explored[r0 : snap.known_bbox[1], c0 : snap.known_bbox[3]])
        rows, cols = rows + r0, cols + c0
    centroid = (float(targets[:, 0].mean()), float(targets[:, 1].mean()))
    if len(rows):
        x0, y0 = snap.geometry.cell_to_world(float(rows.mean()), float(cols.mean()))
        centroid = (float(x0), float(y0))
    cx, cy = centroid
    centre = np.hypot(targets[:, 0] - cx, targets[:, 1] - cy)
    nearest = costs.min(axis=0) if costs.size else np.full(n, np.inf)
    finite = np.isfinite(nearest)
    worst = float(nearest[finite].max()) if finite.any() else 0.0
    nearest = np.where(finite, nearest, worst + 5.0)
    size = np.array([f.size for f in frontiers], dtype=np.float64) * res
    columns = {
        "E": evidence,
        "R": room,
        "G1": g1,
        "G": g,
        "G5": g5,
        "size_m": size,
        "centre_m": centre,
        "cost_m": nearest,
        "E_rel": evidence - evidence.mean(),
        "R_rel": room - room.mean(),
        "G5_rel": g5 - g5.mean(),
        "centre_rel": centre - centre.mean(),
        "cost_rel": nearest - nearest.mean(),
        "explored_m2": np.full(n, float(len(rows)) * res * res),
        "frontiers": np.full(n, float(n)),
        "category": np.full(n, category_code(ctx.target_category)),
    }
    return np.column_stack([columns[k] for k in FEATURES])


# ------------------------------------------------------------------------------------- tree ensemble
@dataclass
class TreeModel:
    """Regression trees in flat arrays. Node ``i`` of the ensemble splits on ``feature[i]`` at
    ``threshold[i]`` (``x <= t`` goes to ``left[i]``, else ``right[i]``); a leaf has feature -1 and
    both children pointing at itself. ``roots`` index each tree's root; the prediction is
    ``base + sum of the leaves' values`` (already scaled by the learning rate)."""

    feature: NDArray[np.int16]
    threshold: NDArray[np.float32]
    left: NDArray[np.int32]
    right: NDArray[np.int32]
    value: NDArray[np.float32]
    roots: NDArray[np.int32]
    depth: int
    base: float = 0.0
    alpha: float = 1.0
    features: tuple[str, ...] = FEATURES
    meta: dict[str, Any] = field(default_factory=dict)

    def predict(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """Predicted (relative) remaining distance (m) for the rows of ``x``."""
        x = np.asarray(x, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != len(self.features):
            raise ValueError(f"expected (n, {len(self.features)}) features, got {x.shape}")
        if len(self.roots) == 0 or len(x) == 0:
            return np.full(len(x), self.base)
        node = np.broadcast_to(self.roots[None, :], (len(x), len(self.roots))).copy()
        rows = np.arange(len(x))[:, None]
        for _ in range(self.depth):
            f = self.feature[node]
            leaf = f < 0
            go_left = x[rows, np.where(leaf, 0, f)] <= self.threshold[node]
            node = np.where(leaf, node, np.where(go_left, self.left[node], self.right[node]))
        return self.base + self.value[node].astype(np.float64).sum(axis=1)

    def save(self, path: Path) -> None:
        meta = {**self.meta, "format": MODEL_FORMAT, "features": list(self.features)}
        meta.update(depth=self.depth, base=self.base, alpha=self.alpha)
        path.parent.mkdir(parents=True, exist_ok=True)
        with path.open("wb") as fh:
            np.savez_compressed(
                fh,
                feature=self.feature,
                threshold=self.threshold,
                left=self.left,
                right=self.right,
                value=self.value,
                roots=self.roots,
                meta=np.array(json.dumps(meta, sort_keys=True)),
            )


def load_model(path: Path) -> TreeModel:
    """A model written by ``TreeModel.save``; a clear error naming the file when it is not one."""
    where = f"planner.options.model: {path}"
    try:
        with np.load(path, allow_pickle=False) as data:
            meta = json.loads(str(data["meta"]))
            arrays = {k: data[k] for k in ("feature", "threshold", "left", "right", "value", "roots")}
    except FileNotFoundError:
        raise InputError(f"{where}: no such model file") from None
    except (OSError, KeyError, ValueError) as exc:
        raise InputError(f"{where}: not a conav learned-planner model ({exc})") from None
    if meta.get("format") != MODEL_FORMAT:
        raise InputError(f"{where}: format {meta.get('format')!r}, expected {MODEL_FORMAT}")
    if tuple(meta["features"]) != FEATURES:
        raise InputError(f"{where}: features {meta['features']} differ from this conav's")
    return TreeModel(
        feature=arrays["feature"].astype(np.int16),
        threshold=arrays["threshold"].astype(np.float32),
        left=arrays["left"].astype(np.int32),
        right=arrays["right"].astype(np.int32),
        value=arrays["value"].astype(np.float32),
        roots=arrays["roots"].astype(np.int32),
        depth=int(meta["depth"]),
        base=float(meta["base"]),
        alpha=float(meta["alpha"]),
        features=tuple(meta["features"]),
        meta={k: v for k, v in meta.items() if k not in ("depth", "base", "alpha", "features", "format")},
    )


class LearnedPlanner(FrontierPlanner):
    name = "learned"
    method = "greedy"

    def __init__(self, config: TeamConfig) -> None:
        super().__init__(config)
        check_options(config, LEARNED_OPTIONS, "learned")
        path = config.planner.options.get("model", str(DEFAULT_MODEL))
        if not isinstance(path, str) or not path:
            raise InputError(f"planner.options.model: expected a file path, got {path!r}")
        self.model = load_model(Path(path))
        self._predicted: NDArray[np.float64] = np.zeros(0)

    def scores(self, costs: NDArray[np.float64], ctx: PlanningContext) -> NDArray[np.float64]:
        if len(ctx.frontiers) < 2 or self.model.alpha == 0.0:
            self._predicted = np.zeros(len(ctx.frontiers))
            return -costs
        predicted = self.model.predict(frontier_features(ctx, costs))
        self._predicted = predicted - predicted.mean()
        return -(costs + self.model.alpha * self._predicted[None, :])

    def assign(self, ctx: PlanningContext) -> Assignment:
        self._predicted = np.zeros(len(ctx.frontiers))
        out = super().assign(ctx)
        out.info["predicted_remaining_m"] = {
            f"frontier_{f.id}": round(float(v), 3)
            for f, v in zip(ctx.frontiers, self._predicted, strict=True)
        }
        return out


@PLANNERS.register("learned")
def make_learned_planner(config: TeamConfig) -> GlobalPlanner:
    return LearnedPlanner(config)
