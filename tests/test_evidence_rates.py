"""A detector's error rates for the target evidence: the fit recovers planted rates and invents none, the
files are checked, and each detector gets its own."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from conav.core.config import TeamConfig
from conav.core.errors import InputError
from conav.mapping.evidence import (
    CALIBRATION_DIR,
    REALISTIC_RATES,
    EvidenceRates,
    detection_llr,
    detection_probability,
    load_rates,
    miss_llr,
    rates_for_detector,
)
from conav.mapping.evidence_fit import CalibrationData, Sighting, fit_rates
from conav.mapping.targets import EvidenceSettings

GOALS = ("chair", "bed", "plant")
BED_SHARE = 0.8


def _planted(rates: EvidenceRates, n: int, rng: np.random.Generator) -> CalibrationData:
    """Sightings of targets and of look-alikes (sofas, labelled chair) drawn from ``rates``."""
    data = CalibrationData(GOALS, 0.3)
    pixels = np.exp(rng.uniform(np.log(60), np.log(60000), n))
    dist = rng.uniform(0.5, 5.0, n)
    p = detection_probability(pixels, dist, rates)
    for i in range(n):
        hit = rng.random() < p[i]
        data.sightings.append(
            Sighting(
                f"t{i % 40}",
                GOALS[i % 3],
                float(pixels[i]),
                float(dist[i]),
                frozenset({GOALS[i % 3]} if hit else set()),
            )
        )
        if hit:
            data.true_scores.append(0.3 + 0.7 * float(rng.beta(rates.true_a, rates.true_b)))
    for j in range(n // 2):
        obj = f"sofa{j % 10}"
        px, d = float(rng.uniform(2000, 30000)), float(rng.uniform(1.0, 3.0))
        p_look = float(detection_probability(np.array([px]), np.array([d]), rates)[0]) * rates.confused_share
        labelled = rng.random() < p_look
        data.sightings.append(Sighting(obj, "sofa", px, d, frozenset({"chair"} if labelled else set())))
        if labelled:
            data.false_scores.append(0.3 + 0.7 * float(rng.beta(rates.false_a, rates.false_b)))
    for j in range(n // 2):  # walls that the detector calls "bed" four times as often
        px, d = float(rng.uniform(2000, 30000)), float(rng.uniform(1.0, 3.0))
        p_wall = float(detection_probability(np.array([px]), np.array([d]), rates)[0]) * BED_SHARE
        labelled = rng.random() < p_wall
        data.sightings.append(
            Sighting(f"wall{j % 10}", "wall", px, d, frozenset({"bed"} if labelled else set()))
        )
    return data


def test_fit_recovers_the_rates_of_a_weak_detector() -> None:
    planted = dataclasses.replace(
        REALISTIC_RATES, p_max=0.45, half_pixels=3000.0, confused_share=0.2, true_a=1.2, true_b=2.5,
        false_a=1.0, false_b=5.0,
    )  # fmt: skip
    report = fit_rates(_planted(planted, 4000, np.random.default_rng(3)))
    got = report.rates
    assert report.kept_default == []
    assert abs(got.p_max - 0.45) < 0.08
    assert 1500 < got.half_pixels < 6000
    shares = dict(got.confused_by_category)
    assert abs(shares["chair"] - 0.2) < 0.07 and abs(shares["bed"] - BED_SHARE) < 0.12
    assert got.for_category("bed").confused_share == shares["bed"]
    assert got.for_category("toilet").confused_share == got.confused_share  # none measured: pooled
    # the fitted score model ranks like the planted one: high scores for the target, low ones against
    u = np.array([0.05, 0.5, 0.9])
    assert np.all(np.diff(detection_llr(0.3 + 0.7 * u, 0.3, 1.0, got)) > 0)
    # a miss from a well-seen candidate costs the weak detector less than the realistic profile's
    big = detection_probability(np.array([20000.0]), np.array([1.0]), got)
    assert miss_llr(big, got)[0] > miss_llr(detection_probability(np.array([20000.0]), np.array([1.0])))[0]


def test_fit_invents_nothing_from_too_few_frames() -> None:
    data = CalibrationData(GOALS, 0.3, [Sighting("a", "chair", 5000.0, 1.0)] * 5)
    report = fit_rates(data)
    assert report.rates == REALISTIC_RATES
    assert set(report.kept_default) == {"recall", "confused_share", "true scores", "false scores"}


def test_rates_files_round_trip_and_bad_fields_are_named(tmp_path: Path) -> None:
    rates = dataclasses.replace(
        REALISTIC_RATES, p_max=0.5, true_a=2.0, distance_drop_per_m=0.0, confused_by_category=(("bed", 0.9),)
    )
    good = tmp_path / "r.json"
    good.write_text(rates.to_json({"detector": "mine"}))
    assert load_rates(good) == rates
    bad = tmp_path / "bad.json"
    for body, field in (
        ({"format": "x", "rates": {}}, "format"),
        ({"format": "conav-evidence-rates/1", "rates": {"p_maxx": 0.5}}, "rates.p_maxx"),
        ({"format": "conav-evidence-rates/1", "rates": {"slope": -1}}, "rates.slope"),
        ({"format": "conav-evidence-rates/1", "rates": {"p_max": 1.5}}, "p_max"),
        ({"format": "conav-evidence-rates/1", "rates": {"confused_by_category": {"bed": 2}}}, "by_category"),
    ):
        bad.write_text(json.dumps(body))
        with pytest.raises(InputError, match=field):
            load_rates(bad)
    with pytest.raises(InputError, match="missing.json"):
        rates_for_detector("nanodet", str(tmp_path / "missing.json"))


def test_every_detector_gets_its_own_rates() -> None:
    assert rates_for_detector("oracle") == REALISTIC_RATES
    shipped = load_rates(CALIBRATION_DIR / "nanodet.json")
    assert rates_for_detector("nanodet") == shipped != REALISTIC_RATES
    cfg = TeamConfig()
    cfg.perception.name = "nanodet"
    assert EvidenceSettings.from_config(cfg).rates == shipped
    cfg.perception.name = "realistic"
    assert EvidenceSettings.from_config(cfg).rates == REALISTIC_RATES
