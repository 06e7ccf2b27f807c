"""A real Ray cluster of two nodes (a head and a second node, one CPU each) inside a network namespace of
the test's own (loopback only): `conav eval --backend ray` runs episodes on both nodes, the second node's
raylet is killed while it runs one, and the eval still ends with every episode exactly once and records
identical to a serial run; the same when the driver itself is killed and the eval is resumed."""

from __future__ import annotations

import json
import os
import secrets
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

#: the eval's episodes: small and short, but long enough that a node is killed while it runs one
EVAL = [
    "--scenes",
    "procedural:2",
    "--episodes-per-scene",
    "6",
    "--robots",
    "1",
    "--planner",
    "greedy",
    "--max-steps",
    "40",
    "--set",
    "sensor.width=160",
    "--set",
    "sensor.height=120",
    "--no-progress",
]
#: fields that say how or where an episode ran, not what happened in it
HOW_FIELDS = {"wall_s", "ms_map_update", "ms_local_plan", "ms_global_plan", "ray_node", "files"}

SCRIPT = r"""
set -u
ip link set lo up
export RAY_USAGE_STATS_ENABLED=0 OMP_NUM_THREADS=1
# Ray >= 2.61 authenticates every connection with a token: the cluster's own, in the test's folder
export RAY_AUTH_TOKEN_PATH="$WORK/ray_auth_token"
RAY="$BIN/ray"; CONAV="$BIN/conav"; ADDR=127.0.0.1:6390
"$RAY" start --head --node-ip-address=127.0.0.1 --port=6390 --num-cpus=1 --include-dashboard=false \
    --disable-usage-stats --temp-dir="$RAY_DIR" > "$WORK/head.log" 2>&1 || { cat "$WORK/head.log"; exit 3; }
head_raylet=$(pgrep -f "raylet.*$RAY_DIR" | head -1)
"$RAY" start --address=$ADDR --node-ip-address=127.0.0.1 --num-cpus=1 --disable-usage-stats \
    > "$WORK/node2.log" 2>&1 || { cat "$WORK/node2.log"; "$RAY" stop --force; exit 3; }
node2_raylet=$(pgrep -f "raylet.*$RAY_DIR" | grep -v "^$head_raylet$" | head -1)
"$BIN/python" "$WORK/node_ids.py" $ADDR "$node2_raylet" > "$WORK/node2.id" 2> "$WORK/node_ids.log"
node2=$(cat "$WORK/node2.id")
if [ -z "$node2" ]; then
    echo "no id for the second node"; cat "$WORK/node_ids.log"; "$RAY" stop --force; exit 3
fi

# 1. the second node dies while it runs an episode: after its first line, it has started the next one
"$CONAV" eval $EVAL --backend ray --ray-address $ADDR --out "$WORK/lost_node.jsonl" > "$WORK/eval1.log" 2>&1 &
eval1=$!
for i in $(seq 1 1500); do grep -q "$node2" "$WORK/lost_node.jsonl" 2>/dev/null && break; sleep 0.2; done
kill -9 "$node2_raylet"
echo "killed node2 raylet $node2_raylet after $(wc -l < "$WORK/lost_node.jsonl") lines" >> "$WORK/events.log"
wait $eval1; echo "eval1 rc=$?" >> "$WORK/events.log"

# 2. the driver is killed mid-run, then resumed
"$CONAV" eval $EVAL --backend ray --ray-address $ADDR --out "$WORK/resumed.jsonl" > "$WORK/eval2.log" 2>&1 &
eval2=$!
for i in $(seq 1 900); do [ -s "$WORK/resumed.jsonl" ] && break; sleep 0.2; done
kill -9 $eval2; wait $eval2 2>/dev/null
echo "killed driver after $(wc -l < "$WORK/resumed.jsonl") lines" >> "$WORK/events.log"
"$CONAV" eval $EVAL --backend ray --ray-address $ADDR --out "$WORK/resumed.jsonl" --resume \
    > "$WORK/eval3.log" 2>&1
echo "eval3 rc=$?" >> "$WORK/events.log"
"$RAY" stop --force > /dev/null 2>&1
"""

NODE_IDS = r"""
import sys
import ray
ray.init(address=sys.argv[1], logging_level="ERROR")
# the node whose raylet is the process with this pid: its socket is that process's --raylet_socket_name
# (compared whole: the head's socket ".../raylet" is a prefix of the second node's ".../raylet.1")
with open(f"/proc/{sys.argv[2]}/cmdline") as f:
    args = f.read().split("\0")
sockets = {a.split("=", 1)[1] for a in args if a.startswith("--raylet_socket_name=")}
for n in ray.nodes():
    if n["Alive"] and n.get("RayletSocketName") in sockets:
        print(n["NodeID"])
        break
"""


def netns_reason() -> str | None:
    """Why this test cannot run here (None when it can)."""
    try:
        import ray  # noqa: F401
    except ImportError:
        return "Ray is not installed (the ray extra)"
    if shutil.which("unshare") is None or shutil.which("ip") is None:
        return "unshare/ip not found: cannot keep the cluster's traffic in a network namespace"
    probe = subprocess.run(
        ["unshare", "-n", "-p", "--fork", "--mount-proc", "sh", "-c", "ip link set lo up"],
        capture_output=True,
    )
    if probe.returncode != 0:
        return "network namespaces are not permitted here"
    return None


def _lines(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def _what(record: dict) -> dict:
    return {k: v for k, v in record.items() if k not in HOW_FIELDS}


def _check_cluster_run(work: Path, bin_dir: Path, serial: dict[str, dict]) -> None:
    """One run of the scenario in ``work``; an AssertionError says what went wrong."""
    (work / "node_ids.py").write_text(NODE_IDS)
    (work / "ray_auth_token").write_text(secrets.token_hex(32))
    # Ray's socket paths must stay under 108 bytes: its session folders live in a short temp dir
    ray_dir = Path(tempfile.mkdtemp(prefix="conav-ray-", dir="/tmp"))
    env = {**os.environ, "BIN": str(bin_dir), "WORK": str(work), "RAY_DIR": str(ray_dir)}
    env["EVAL"] = " ".join(EVAL)
    done = subprocess.run(
        # a network namespace (loopback only) and a PID namespace: when the script ends, the kernel ends
        # every Ray process it started, and `ray stop` inside sees only this test's cluster
        ["unshare", "-n", "-p", "--fork", "--kill-child", "--mount-proc", "bash", "-c", SCRIPT],
        env=env,
        capture_output=True,
        text=True,
        timeout=540,
    )
    events = (work / "events.log").read_text() if (work / "events.log").exists() else ""
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    assert "eval1 rc=0" in events and "eval3 rc=0" in events, events

    lost = _lines(work / "lost_node.jsonl")
    assert sorted(r["episode_id"] for r in lost) == sorted(serial), "every episode exactly once"
    assert {r["episode_id"]: _what(r) for r in lost} == serial
    node2 = (work / "node2.id").read_text().strip()
    nodes = {r["ray_node"] for r in lost}
    assert len(nodes) == 2 and node2 in nodes, f"episodes ran on both nodes: {nodes}, second {node2}"

    resumed = _lines(work / "resumed.jsonl")
    assert sorted(r["episode_id"] for r in resumed) == sorted(serial), "every episode exactly once"
    assert {r["episode_id"]: _what(r) for r in resumed} == serial


@pytest.mark.slow
def test_two_node_cluster_survives_a_lost_node_and_a_killed_driver(tmp_path: Path) -> None:
    """Starting two Ray nodes on a loaded machine can fail for Ray's own reasons (its control store's
    start-up timeouts): the scenario runs a second time, in a fresh folder, before the test fails, and a
    failure reports both runs."""
    reason = netns_reason()
    if reason:
        pytest.skip(reason)
    bin_dir = Path(sys.executable).parent
    serial_out = tmp_path / "serial.jsonl"
    subprocess.run(
        [str(bin_dir / "conav"), "eval", *EVAL, "--out", str(serial_out)],
        check=True,
        capture_output=True,
        timeout=540,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
    )
    serial = {r["episode_id"]: _what(r) for r in _lines(serial_out)}
    assert len(serial) == 6
    failures = []
    for attempt in (1, 2):
        work = tmp_path / f"cluster{attempt}"
        work.mkdir()
        try:
            _check_cluster_run(work, bin_dir, serial)
            return
        except AssertionError as exc:
            failures.append(f"run {attempt}: {exc}")
    pytest.fail("\n".join(failures))
