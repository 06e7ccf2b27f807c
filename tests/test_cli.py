"""The `conav` command line: its JSON contract and its one-line errors with exit code 2."""

from __future__ import annotations

import gzip
import json
import subprocess
import sys
from pathlib import Path

import pytest

from conav.cli import main

RUN_FIELDS = {
    "scene",
    "episode_id",
    "category",
    "planner",
    "robots",
    "success",
    "spl",
    "spl_team",
    "spl_compat",
    "spl_min",
    "soft_spl",
    "dtg",
    "steps",
    "path_lengths",
    "stop_robot",
    "failure",
    "wall_s",
}


def _conav(*args: str, timeout: float = 600) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "conav.cli", *args], capture_output=True, text=True, timeout=timeout
    )


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["run", "--scene", "procedural:3", "--planner", "nope"], "unknown planner 'nope'"),
        (["run", "--scene", "proc:3"], "bad scene spec"),
        (["run", "--scene", "procedural:x-y"], "bad scene spec"),
        (["run", "--scene", "procedural:3", "--robots", "0"], "--robots"),
        (["eval", "--scenes", "procedural:0-1", "--robots", "a", "--out", "x.jsonl"], "--robots"),
        (["run", "--scene", "procedural:3", "--set", "planner.nonsense=1"], "unknown field"),
        (["run"], "--scene"),
        (["eval", "--dataset", "/no/such/dir", "--out", "x.jsonl"], "/no/such/dir: dataset not found"),
        (["episodes", "stats", "--dataset", "/no/such/dir"], "--dataset /no/such/dir: dataset not found"),
        (
            ["eval", "--scenes", "procedural:0", "--set", "verify.rates=/no/rates.json", "--out", "x.jsonl"],
            "--set verify.rates: /no/rates.json: cannot read evidence rates",
        ),
    ],
)
def test_bad_arguments_give_one_line_and_exit_2(
    args: list[str], needle: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exc:
        raise SystemExit(main(args))
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert needle in err
    assert len(err.splitlines()) == 1, err


def test_unreadable_dataset_is_a_clear_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    split = tmp_path / "val"
    split.mkdir()
    (split / "val.json.gz").write_bytes(b"this is not gzip")
    code = main(["eval", "--dataset", str(tmp_path), "--out", str(tmp_path / "r.jsonl"), "--no-progress"])
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert "val.json.gz" in err and len(err.splitlines()) == 1


def test_episodes_generate_writes_a_habitat_dataset(tmp_path: Path) -> None:
    code = main(
        [
            "episodes",
            "generate",
            "--scenes",
            "procedural:5-6",
            "--per-scene",
            "2",
            "--out",
            str(tmp_path),
            "--no-progress",
        ]
    )
    assert code == 0
    with gzip.open(tmp_path / "val" / "val.json.gz", "rt") as fh:
        index = json.load(fh)
    assert index["episodes"] == [] and index["category_to_task_category_id"]["sofa"] == 5
    shards = sorted((tmp_path / "val" / "content").glob("*.json.gz"))
    assert len(shards) == 2
    with gzip.open(shards[0], "rt") as fh:
        content = json.load(fh)
    assert len(content["episodes"]) == 2
    ep = content["episodes"][0]
    for key in ("episode_id", "scene_id", "start_position", "start_rotation", "info", "object_category"):
        assert key in ep
    goals = next(iter(content["goals_by_category"].values()))
    assert goals[0]["view_points"][0]["agent_state"]["rotation"]


def test_scene_render_writes_a_png(tmp_path: Path) -> None:
    out = tmp_path / "scene.png"
    assert main(["scene", "render", "procedural:2", "--out", str(out)]) == 0
    from PIL import Image

    img = Image.open(out)
    assert img.width > 640 and img.height == 480


@pytest.mark.slow
def test_run_json_contract_and_video(tmp_path: Path) -> None:
    proc = _conav(
        "run",
        "--scene",
        "procedural:3",
        "--robots",
        "2",
        "--planner",
        "greedy",
        "--json",
        "--video",
        "--out",
        str(tmp_path),
    )
    assert proc.returncode == 0, proc.stderr
    record = json.loads(proc.stdout)
    assert record.keys() >= RUN_FIELDS
    assert record["robots"] == 2 and len(record["path_lengths"]) == 2
    assert record["success"] == 1, record
    videos = list(tmp_path.glob("*.mp4")) + list(tmp_path.glob("*.gif"))
    assert videos and videos[0].stat().st_size > 10_000
    lines = (tmp_path / "results.jsonl").read_text().splitlines()
    assert len(lines) == 1 and json.loads(lines[0])["episode_id"] == record["episode_id"]


@pytest.mark.slow
def test_semantic_planner_evaluates_offline_without_a_key(tmp_path: Path) -> None:
    import os

    env = {k: v for k, v in os.environ.items() if k != "OPENAI_API_KEY"}
    env.update(
        {
            "HF_HUB_OFFLINE": "1",
            "TRANSFORMERS_OFFLINE": "1",
            "OMP_NUM_THREADS": "1",
            "HTTPS_PROXY": "http://127.0.0.1:9",
            "HTTP_PROXY": "http://127.0.0.1:9",
        }
    )
    out = tmp_path / "r.jsonl"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "conav.cli",
            "eval",
            "--scenes",
            "procedural:4",
            "--episodes-per-scene",
            "1",
            "--planner",
            "semantic",
            "--robots",
            "2",
            "--max-steps",
            "40",
            "--out",
            str(out),
            "--json",
            "--no-progress",
        ],
        capture_output=True,
        text=True,
        timeout=900,
        env=env,
    )
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)["summary"]
    assert summary[0]["planner"] == "semantic" and summary[0]["episodes"] == 1
    assert json.loads(out.read_text().splitlines()[0])["steps"] > 0
