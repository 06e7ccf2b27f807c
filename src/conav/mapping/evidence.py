"""Evidence that a candidate object is the target: the log-likelihood ratio of one frame's view of it.

A candidate is either the target or something the detector mistakes for it (a look-alike, a false
positive). A frame that saw the candidate either detected it (with a score) or did not. Under the two
hypotheses the frame is explained by:

- **target**: the detector finds an object with ``p = detection_probability(pixels, distance)``, and its
  scores lean high;
- **look-alike**: the detector mislabels an object only in a share ``CONFUSED_SHARE`` of the frames it
  finds it in (``p_false = CONFUSED_SHARE * p``), with scores that lean low.

So a detection adds ``log(1 / CONFUSED_SHARE)`` plus a score term, and a frame that saw the candidate
well (large ``p``) without detecting it adds ``log((1 - p) / (1 - CONFUSED_SHARE * p))`` (negative, and
about zero for a candidate seen small or far, which the detector would miss anyway).

The numbers are the documented rates of the realistic detector profile (``--perception realistic``,
README "A simulator detector that errs like a real one"), which are of the order COCO reports for
YOLOv8- and Mask R-CNN-class detectors: recall 0.9 for large objects through a logistic in
log-pixels (half of it at 32 x 32 px), 10 % less per metre beyond 2.5 m (floor 0.6), times a per-object
hardness of 0.75..1 (mean 0.875); a confusion strikes half the frames of a confusable object; true
scores ``t + (1 - t) Beta(3, 1.5)``, false ones ``t + (1 - t) Beta(1.5, 3)``, whose likelihood ratio is
``(u / (1 - u)) ** 1.5`` at ``u = (s - t) / (1 - t)``. They were not fitted to any evaluation episode.

A learned detector errs at its own rates: ``EvidenceRates`` holds them, ``REALISTIC_RATES`` are the
profile's, and ``mapping/evidence_fit.py`` measures a detector's from rendered frames of training houses
(``scripts/calibrate_evidence.py``); the measured rates of the bundled detectors ship beside this module
(``calibrations/NAME.json``) and are used whenever that detector runs (``rates_for_detector``).

"Saw it" is what the robot itself knows: the frame's points that fall into the candidate's 3D voxels
(the voxels its earlier detections covered), so occlusion by anything in front (the point is then
elsewhere) and the view angle (fewer pixels) are in the count; the distance is the points' median range.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from conav.core.errors import InputError

#: scores are clipped to this range of u before the ratio (a score of exactly 1 is no proof)
SCORE_U_RANGE = (0.1, 0.9)
#: a detection adds at least this much (it is never evidence against)
MIN_DETECTION_LLR = 0.05
#: a frame whose detection probability is below this did not see the candidate well: no evidence
MIN_SEEN_PROBABILITY = 0.2
#: where the measured rates of the bundled detectors are kept
CALIBRATION_DIR = Path(__file__).resolve().parent / "calibrations"
RATES_FORMAT = "conav-evidence-rates/1"


@dataclass(frozen=True)
class EvidenceRates:
    """How a detector errs, as the evidence needs it.

    Recall of a target seen with ``px`` visible pixels at ``d`` metres:
    ``p_max / (1 + exp(-(log px - log half_pixels) / slope)) * max(distance_floor, 1 - drop * (d - start)+)``.
    A look-alike is labelled as the target in ``confused_share`` of the frames that would find a target
    seen as well (``confused_by_category`` overrides it per target category: a detector may confuse
    beds far more often than toilets). Scores, as ``u = (s - t) / (1 - t)`` above the detector's
    threshold ``t``, follow ``Beta(true_a, true_b)`` for the target and ``Beta(false_a, false_b)`` for
    anything else."""

    p_max: float = 0.7875  # recall of a large object times the mean per-object hardness (0.9 * 0.875)
    half_pixels: float = 1024.0
    slope: float = 1.05
    distance_start_m: float = 2.5
    distance_drop_per_m: float = 0.1
    distance_floor: float = 0.6
    confused_share: float = 0.5
    true_a: float = 3.0
    true_b: float = 1.5
    false_a: float = 1.5
    false_b: float = 3.0
    confused_by_category: tuple[tuple[str, float], ...] = ()

    def for_category(self, category: str) -> EvidenceRates:
        """The rates for target ``category`` (its own look-alike share where one was measured)."""
        share = dict(self.confused_by_category).get(category)
        if share is None:
            return self
        return replace(self, confused_share=share, confused_by_category=())

    def to_json(self, provenance: dict[str, Any]) -> str:
        rates: dict[str, Any] = asdict(self)
        rates["confused_by_category"] = dict(self.confused_by_category)
        return json.dumps({"format": RATES_FORMAT, "rates": rates, **provenance}, indent=1) + "\n"


#: the realistic detector profile's documented rates (the default for every detector not calibrated)
REALISTIC_RATES = EvidenceRates()


def load_rates(path: Path) -> EvidenceRates:
    """Rates written by ``EvidenceRates.to_json``; a clear error naming the file and field otherwise."""
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise InputError(f"{path}: cannot read evidence rates ({exc})") from exc
    if (
        not isinstance(data, dict)
        or data.get("format") != RATES_FORMAT
        or not isinstance(data.get("rates"), dict)
    ):
        raise InputError(f"{path}: format: expected {RATES_FORMAT!r} with a 'rates' object")
    known = {f.name for f in fields(EvidenceRates)}
    rates = dict(data["rates"])
    by_category = rates.pop("confused_by_category", {})
    if not isinstance(by_category, dict) or not all(
        isinstance(v, (int, float)) and 0 < v <= 1 for v in by_category.values()
    ):
        raise InputError(f"{path}: rates.confused_by_category: expected {{category: share in (0, 1]}}")
    for key, value in rates.items():
        if key not in known:
            raise InputError(f"{path}: rates.{key}: unknown field (known: {', '.join(sorted(known))})")
        least = 0.0 if key in ("distance_start_m", "distance_drop_per_m") else math.ulp(0.0)
        if not isinstance(value, (int, float)) or not math.isfinite(value) or value < least:
            kind = "a number >= 0" if least == 0.0 else "a positive number"
            raise InputError(f"{path}: rates.{key}: expected {kind}, got {value!r}")
    shares = tuple(sorted((str(k), float(v)) for k, v in by_category.items()))
    out = EvidenceRates(**{k: float(v) for k, v in rates.items()}, confused_by_category=shares)
    if not 0 < out.p_max <= 1 or not 0 < out.confused_share <= 1 or not 0 < out.distance_floor <= 1:
        raise InputError(f"{path}: rates.p_max, confused_share and distance_floor must lie in (0, 1]")
    return out


def rates_for_detector(name: str, path: str = "") -> EvidenceRates:
    """The rates of detector ``name``: from ``path`` when given, else its shipped calibration, else the
    realistic profile's (the oracle and the realistic oracle included)."""
    if path:
        return load_rates(Path(path))
    shipped = CALIBRATION_DIR / f"{name}.json"
    return load_rates(shipped) if shipped.is_file() else REALISTIC_RATES


def detection_probability(
    pixels: NDArray[np.float64], distance: NDArray[np.float64], rates: EvidenceRates = REALISTIC_RATES
) -> NDArray[np.float64]:
    """Probability that the detector finds the target seen with ``pixels`` visible pixels at ``distance``."""
    px = np.maximum(np.asarray(pixels, dtype=np.float64), 1.0)
    x = (np.log(px) - math.log(rates.half_pixels)) / rates.slope
    r = rates.p_max / (1.0 + np.exp(-x))
    drop = 1.0 - rates.distance_drop_per_m * np.maximum(
        0.0, np.asarray(distance, dtype=np.float64) - rates.distance_start_m
    )
    return np.asarray(r * np.maximum(rates.distance_floor, drop), dtype=np.float64)


def score_llr(u: NDArray[np.float64], rates: EvidenceRates) -> NDArray[np.float64]:
    """log Beta(true)(u) - log Beta(false)(u): what a score says about target against anything else."""
    a1, b1, a0, b0 = rates.true_a, rates.true_b, rates.false_a, rates.false_b
    if a1 == b0 and b1 == a0:  # mirrored Betas (the realistic profile's): (a1 - a0) log(u / (1 - u))
        return np.asarray((a1 - a0) * np.log(u / (1.0 - u)), dtype=np.float64)
    log_norm = (
        math.lgamma(a1 + b1) - math.lgamma(a1) - math.lgamma(b1)
        - (math.lgamma(a0 + b0) - math.lgamma(a0) - math.lgamma(b0))
    )  # fmt: skip
    return np.asarray((a1 - a0) * np.log(u) + (b1 - b0) * np.log1p(-u) + log_norm, dtype=np.float64)


def detection_llr(
    scores: NDArray[np.float64],
    threshold: float,
    score_weight: float,
    rates: EvidenceRates = REALISTIC_RATES,
) -> NDArray[np.float64]:
    """Evidence of detections with ``scores`` (detector threshold ``threshold``)."""
    s = np.asarray(scores, dtype=np.float64)
    u = np.clip((s - threshold) / max(1.0 - threshold, 1e-6), *SCORE_U_RANGE)
    llr = -math.log(rates.confused_share) + score_weight * score_llr(u, rates)
    return np.asarray(np.maximum(llr, MIN_DETECTION_LLR), dtype=np.float64)


def miss_llr(p: NDArray[np.float64], rates: EvidenceRates = REALISTIC_RATES) -> NDArray[np.float64]:
    """Evidence of frames that saw the candidate with detection probability ``p`` and did not detect it."""
    q = np.clip(np.asarray(p, dtype=np.float64), 0.0, 0.99)
    llr = np.log((1.0 - q) / (1.0 - rates.confused_share * q))
    return np.asarray(np.where(q >= MIN_SEEN_PROBABILITY, llr, 0.0), dtype=np.float64)
