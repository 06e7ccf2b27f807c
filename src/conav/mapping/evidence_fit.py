"""Measure a detector's error rates (``EvidenceRates``) from frames whose ground truth is known.

Input: per frame and visible object, how many pixels of it the frame shows, at what distance, and which
goal categories the detector put on it (a detection lies on an object when enough of its mask does), plus
the scores of the detections. The fit:

- recall: maximum likelihood of ``detection_probability`` over a grid of ``p_max``, ``half_pixels``,
  ``slope`` and the drop per metre, on the goal-category objects (detected by their own category or not);
- confusion: for the objects that some frame labelled as another goal category (the look-alikes), the
  frames that did so over the frames that would have found a target seen as well (the sum of the fitted
  recall over the look-alike's frames), pooled and per labelled category (where it has
  ``MIN_CONFUSED_FRAMES``);
- scores: a Beta by moments of ``u = (s - t) / (1 - t)`` for the detections on the right object and one for
  all others (wrong object or no object).

Where a part has too few samples it keeps the realistic profile's value, and the fit says so.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from conav.mapping.evidence import REALISTIC_RATES, EvidenceRates, detection_probability

#: fewer samples than this leave a part of the rates at the realistic profile's value
MIN_SAMPLES = 30
#: a category gets a look-alike share of its own from this many look-alike frames labelled as it
MIN_CONFUSED_FRAMES = 10
P_MAX_GRID = np.linspace(0.05, 1.0, 39)
HALF_PIXELS_GRID = np.geomspace(50.0, 20000.0, 36)
SLOPE_GRID = np.array([0.5, 0.75, 1.05, 1.5, 2.0])
DROP_GRID = np.array([0.0, 0.05, 0.1, 0.15, 0.2])
U_CLIP = (0.02, 0.98)


@dataclass
class Sighting:
    """One object in one frame: its category, the pixels and distance (m) of its view, the goal categories
    that detections lying on it gave (empty when none did), and an id of the object across frames."""

    object_id: str
    category: str
    pixels: float
    distance: float
    labels: frozenset[str] = frozenset()


@dataclass
class CalibrationData:
    goal_categories: tuple[str, ...]
    threshold: float
    sightings: list[Sighting] = field(default_factory=list)
    true_scores: list[float] = field(default_factory=list)
    false_scores: list[float] = field(default_factory=list)


@dataclass
class FitReport:
    rates: EvidenceRates
    targets_seen: int
    targets_detected: int
    lookalikes: int
    true_scores: int
    false_scores: int
    kept_default: list[str]


def _recall_fit(pixels: np.ndarray, distance: np.ndarray, hit: np.ndarray) -> EvidenceRates:
    best_ll, best = -np.inf, REALISTIC_RATES
    for slope in SLOPE_GRID:
        for drop in DROP_GRID:
            # the recall for p_max = 1, one column per half_pixels; p_max scales it
            shape = np.stack(
                [
                    detection_probability(pixels, distance, _shape_rates(float(h), float(slope), float(drop)))
                    for h in HALF_PIXELS_GRID
                ],
                axis=1,
            )
            p = np.clip(P_MAX_GRID[:, None, None] * shape[None, :, :], 1e-6, 1 - 1e-6)
            ll = np.where(hit[None, :, None], np.log(p), np.log1p(-p)).sum(axis=1)
            i, j = np.unravel_index(int(np.argmax(ll)), ll.shape)
            if ll[i, j] > best_ll:
                best_ll = float(ll[i, j])
                best = dataclasses.replace(
                    _shape_rates(float(HALF_PIXELS_GRID[j]), float(slope), float(drop)),
                    p_max=float(P_MAX_GRID[i]),
                )
    return best


def _shape_rates(half_pixels: float, slope: float, drop: float) -> EvidenceRates:
    return dataclasses.replace(
        REALISTIC_RATES, p_max=1.0, half_pixels=half_pixels, slope=slope, distance_drop_per_m=drop
    )


def _beta_moments(u: np.ndarray) -> tuple[float, float]:
    u = np.clip(u, *U_CLIP)
    m, v = float(u.mean()), float(u.var())
    common = m * (1.0 - m) / max(v, 1e-6) - 1.0
    common = max(common, 0.2)
    return max(m * common, 0.1), max((1.0 - m) * common, 0.1)


def fit_rates(data: CalibrationData) -> FitReport:
    """The rates that explain ``data`` best (see the module docstring)."""
    kept: list[str] = []
    goals = set(data.goal_categories)
    targets = [s for s in data.sightings if s.category in goals]
    hit = np.array([s.category in s.labels for s in targets], dtype=bool)
    rates = REALISTIC_RATES
    if len(targets) >= MIN_SAMPLES and hit.any():
        pixels = np.array([s.pixels for s in targets])
        rates = _recall_fit(pixels, np.array([s.distance for s in targets]), hit)
    else:
        kept.append("recall")
    confused: dict[tuple[str, str], int] = {}
    for s in data.sightings:
        for c in s.labels:
            if c != s.category:
                confused[(s.object_id, c)] = confused.get((s.object_id, c), 0) + 1
    views: dict[str, list[Sighting]] = {}
    for s in data.sightings:
        views.setdefault(s.object_id, []).append(s)
    labelled: dict[str, float] = {}
    expected: dict[str, float] = {}
    for (obj, c), n in confused.items():
        v = views[obj]
        p = detection_probability(np.array([x.pixels for x in v]), np.array([x.distance for x in v]), rates)
        labelled[c] = labelled.get(c, 0.0) + n
        expected[c] = expected.get(c, 0.0) + float(p.sum())
    if confused and sum(expected.values()) > 0:
        share = float(np.clip(sum(labelled.values()) / sum(expected.values()), 0.02, 1.0))
        per_category = tuple(
            (c, float(np.clip(labelled[c] / expected[c], 0.02, 1.0)))
            for c in sorted(labelled)
            if labelled[c] >= MIN_CONFUSED_FRAMES and expected[c] > 0
        )
        rates = dataclasses.replace(rates, confused_share=share, confused_by_category=per_category)
    else:
        kept.append("confused_share")
    span = max(1.0 - data.threshold, 1e-6)
    if len(data.true_scores) >= MIN_SAMPLES:
        a, b = _beta_moments((np.asarray(data.true_scores) - data.threshold) / span)
        rates = dataclasses.replace(rates, true_a=a, true_b=b)
    else:
        kept.append("true scores")
    if len(data.false_scores) >= MIN_SAMPLES:
        a, b = _beta_moments((np.asarray(data.false_scores) - data.threshold) / span)
        rates = dataclasses.replace(rates, false_a=a, false_b=b)
    else:
        kept.append("false scores")
    return FitReport(
        rates=rates,
        targets_seen=len(targets),
        targets_detected=int(hit.sum()),
        lookalikes=len(confused),
        true_scores=len(data.true_scores),
        false_scores=len(data.false_scores),
        kept_default=kept,
    )
