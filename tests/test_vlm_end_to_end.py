"""`conav run --planner vlm` against a real local OpenAI-compatible server, then replayed from its cache."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from fake_openai_server import FakeOpenAI, fault, reply, valid_assignment

SECRET = "sk-test-e2e-7f3a9c1d0b"
TIMING_FIELDS = {
    "wall_s",
    "ms_map_update",
    "ms_local_plan",
    "ms_global_plan",
    "vlm_latency_s",
    "vlm_cache_hits",
    "vlm_spent_usd",
    "files",
}


def _run(args: list[str], env_extra: dict[str, str]) -> dict[str, Any]:
    env = {**os.environ, "OMP_NUM_THREADS": "1", **env_extra}
    proc = subprocess.run(
        [sys.executable, "-m", "conav.cli", "run", *args],
        capture_output=True,
        text=True,
        timeout=900,
        env=env,
    )
    assert proc.returncode == 0, proc.stderr
    return dict(json.loads(proc.stdout))


@pytest.mark.slow
def test_vlm_run_survives_faults_counts_tokens_and_replays_offline(tmp_path: Path) -> None:
    cache = tmp_path / "cache"
    log = tmp_path / "calls.jsonl"
    out = tmp_path / "out"
    args = [
        "--scene",
        "procedural:3",
        "--robots",
        "2",
        "--planner",
        "vlm",
        "--vlm-model",
        "gpt-4o-mini",
        "--vlm-cache",
        str(cache),
        "--vlm-log",
        str(log),
        "--vlm-api-key-env",
        "CONAV_TEST_KEY",
        "--set",
        "vlm.backoff_s=0.01",
        "--json",
        "--out",
        str(out),
        "--max-steps",
        "200",
    ]
    with FakeOpenAI() as server:
        server.responder = valid_assignment
        # a malformed reply (repaired), a rate limit, then prose around valid JSON ... then the responder
        server.script(reply("I think robot 0 should go left"), fault(429), fault(500))
        live = _run([*args, "--vlm-base-url", server.base_url], {"CONAV_TEST_KEY": SECRET})
        assert len(server.requests) >= 2
        for body in server.requests:
            images = [
                p
                for m in body["messages"]
                if isinstance(m.get("content"), list)
                for p in m["content"]
                if p.get("type") == "image_url"
            ]
            assert images, "every decision carries the map images"
    assert live["planner"] == "vlm" and live["steps"] > 0
    assert live["vlm_calls"] >= 2 and live["vlm_tokens_in"] > 0 and live["vlm_tokens_out"] > 0
    assert live["vlm_cost_usd"] > 0
    assert live["vlm_repairs"] + live["vlm_fallbacks"] >= 1
    # the key is in no file the run wrote
    for path in [*tmp_path.rglob("*")]:
        if path.is_file():
            assert SECRET.encode() not in path.read_bytes(), path
    # replay: no server at that address any more, no key
    replay = _run([*args, "--vlm-base-url", "http://127.0.0.1:9/v1", "--vlm-cache-mode", "read"], {})
    strip = {k: v for k, v in live.items() if k not in TIMING_FIELDS}
    assert {k: v for k, v in replay.items() if k not in TIMING_FIELDS} == strip
    assert replay["vlm_cache_hits"] == live["vlm_calls"]


@pytest.mark.slow
def test_eval_ablations_print_table_two(tmp_path: Path) -> None:
    out = tmp_path / "r.jsonl"
    with FakeOpenAI() as server:
        server.responder = valid_assignment
        env = {**os.environ, "OMP_NUM_THREADS": "1", "OPENAI_API_KEY": "sk-local"}
        proc = subprocess.run(
            [
                sys.executable,
                "-m",
                "conav.cli",
                "eval",
                "--scenes",
                "procedural:101",
                "--episodes-per-scene",
                "1",
                "--planner",
                "vlm",
                "--ablations",
                "--robots",
                "2",
                "--max-steps",
                "30",
                "--vlm-base-url",
                server.base_url,
                "--out",
                str(out),
                "--no-progress",
            ],
            capture_output=True,
            text=True,
            timeout=900,
            env=env,
        )
    assert proc.returncode == 0, proc.stderr
    table = proc.stdout[proc.stdout.index("Table II") :]
    for row in ("Single", "Mini.", "Obs.", "Ours"):
        assert row in table, table
    records = [json.loads(line) for line in out.read_text().splitlines()]
    variants = {(r["robots"], r["vlm_model"], r["vlm_map"]) for r in records}
    assert variants == {
        (2, "gpt-4o", "semantic"),
        (1, "gpt-4o", "semantic"),
        (2, "gpt-4o-mini", "semantic"),
        (2, "gpt-4o", "obstacle"),
    }
