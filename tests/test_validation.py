"""Config validation: every field set by --set or a flag is checked, with one line naming it and exit
code 2; noise presets and what result records say about them."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from conav.cli import main
from conav.core.config import TeamConfig, noise_id, noise_preset
from conav.core.errors import InputError
from conav.core.validation import ConfigFieldError, validate_config
from conav.eval.results import result_key


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--set", "map.resolution=-1"], "--set map.resolution=-1: must be > 0"),
        (["--max-steps", "-5"], "--max-steps -5: must be >= 1"),
        (["--success-distance", "0"], "--success-distance 0.0: must be > 0"),
        (["--miss-rate", "1.5"], "--miss-rate 1.5: must be <= 1"),
        (["--set", "map.pixel_stride=0"], "--set map.pixel_stride=0"),
        (["--set", "map.outlier_filter=1"], "map.outlier_filter=1: expected true or false"),
        (["--set", "robots=2.5"], "--set robots=2.5: expected an integer"),
        (["--set", 'local.lookahead="far"'], 'local.lookahead="far": expected a finite number'),
        (["--set", "noise.depth.model=lidar"], "choose from none, kinect, realsense"),
        (["--set", "noise.depth.dropout=-0.1"], "noise.depth.dropout=-0.1: must be >= 0"),
        (["--set", "noise.depth.edge_flying=2"], "noise.depth.edge_flying=2: must be <= 1"),
        (["--set", "noise.actuation.controller=PID"], "noise.actuation.controller"),
        (["--set", "noise.localisation.mode=slam"], "choose from gt, odometry, lidar"),
        (["--set", "noise.localisation.lidar_corr=1"], "lidar_corr=1: must be < 1"),
        (["--set", "noise.depth=1"], "is a section"),
        (["--set", "sensor.min_depth=9"], "--set sensor.min_depth=9: sensor.max_depth = 5.0 must be greater"),
        (["--noise", "heavy"], "--noise"),
        (["--set", "vlm.map_mode=topdown"], "choose from semantic, obstacle"),
    ],
)
def test_bad_values_give_one_line_and_exit_2(
    args: list[str], needle: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exc:
        raise SystemExit(main(["run", "--scene", "procedural:3", *args]))
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert needle in err, err
    assert len(err.splitlines()) == 1, err


def test_defaults_and_presets_are_valid() -> None:
    validate_config(TeamConfig())
    cfg = TeamConfig()
    cfg.noise = noise_preset("realistic")
    validate_config(cfg)
    cfg.map.resolution = 1  # an int where a float is expected is fine (and becomes a float)
    assert isinstance(validate_config(cfg).map.resolution, float)
    cfg.frontier.min_size = 0
    with pytest.raises(ConfigFieldError) as exc:
        cfg.validate()
    assert exc.value.path == "frontier.min_size"


def test_noise_ids_tell_settings_apart() -> None:
    cfg = TeamConfig()
    assert noise_id(cfg.noise) is None
    real = noise_preset("realistic")
    rid = noise_id(real)
    assert rid is not None and rid.startswith("depth:realsense,colour,act:locobotx0.5,loc:lidar#")
    real.depth.dropout = 0.01
    assert noise_id(real) != rid  # a finer setting changes the checksum
    assert noise_id(cfg.noise, odometry_noise=0.05).startswith("loc:odometry#")


def test_noisy_run_records_its_noise(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    args = ["run", "--scene", "procedural:3", "--max-steps", "12", "--json", "--out", str(tmp_path)]
    assert main([*args, "--noise", "realistic"]) == 0
    rec = json.loads(capsys.readouterr().out)
    assert (
        rec["noise"] == "realistic" and rec["noise_depth"] == "realsense" and rec["localisation"] == "lidar"
    )
    assert rec["noise_actuation"] == "locobotx0.5" and rec["noise_colour"] is True
    assert rec["noise_id"].startswith("depth:realsense")
    assert main([*args, "--set", "noise.localisation.mode=odometry"]) == 0
    rec2 = json.loads(capsys.readouterr().out)
    assert rec2["noise"] == "custom" and rec2["localisation"] == "odometry"
    assert main(args) == 0
    rec3 = json.loads(capsys.readouterr().out)
    assert rec3["noise"] == "none" and "noise_id" not in rec3
    keys = {result_key(r) for r in (rec, rec2, rec3)}
    assert len(keys) == 3  # --resume keeps runs with different noise apart


def test_planner_options_are_set_with_set_and_misspelt_ones_named() -> None:
    from conav.core.config import apply_overrides
    from conav.planning.semantic import SemanticPlanner

    cfg = TeamConfig()
    apply_overrides(cfg, {"planner.options.spread_m": 2.0, "planner.options.semantic_relatedness": "prior"})
    assert cfg.planner.options == {"spread_m": 2.0, "semantic_relatedness": "prior"}
    assert SemanticPlanner(cfg).spread_m == 2.0
    with pytest.raises(InputError, match="planner.options.NAME"):
        apply_overrides(cfg, {"planner.options.spread.m": 1.0})
    cfg.planner.options["spred_m"] = 2.0
    with pytest.raises(InputError, match="spred_m not an option of the semantic planner"):
        SemanticPlanner(cfg)
