"""The same episodes through `conav run` and over ROS 2 (`conav ros sim` + `conav ros team`, GICP frame
alignment), the team with and without the outlier filter: SR, SPL, steps, path lengths, and the error of
the recovered frame against the simulator's truth (docs/ros.md, "ROS against conav run").

    OMP_NUM_THREADS=1 python scripts/ros_vs_run.py --scenes procedural:4,procedural:100-102 \
        --out results/ros_vs_run.jsonl

Each ROS run happens in a network namespace of its own (``unshare -n``, loopback only).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from study_tables import ros_table

from conav.sim.scenes.specs import parse_scene_specs

TEAM_VARIANTS = {"ros, filter off": "--no-outlier-filter", "ros, filter on": ""}


def _conav(*args: str) -> list[str]:
    return [sys.executable, "-m", "conav.cli", *args]


def run_ros(scene: str, episode: int, team_extra: str, workdir: Path, domain: int) -> dict:
    conav = " ".join(_conav())
    script = f"""ip link set lo up
timeout 600 {conav} ros team --robots 2 --stall-timeout 8 --out {workdir}/team_out {team_extra} \\
  > {workdir}/team.log 2>&1 &
TEAM=$!
timeout 600 {conav} ros sim --scene {scene} --episode {episode} --robots 2 --json > {workdir}/sim.json \\
  2> {workdir}/sim.log
kill -TERM $TEAM; wait $TEAM
"""
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_DOMAIN_ID=str(domain))
    subprocess.run(["unshare", "-n", "--fork", "--kill-child", "sh", "-c", script], env=env, check=True)
    return json.loads((workdir / "sim.json").read_text())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenes", default="procedural:4,procedural:100-102")
    ap.add_argument("--episode", type=int, default=0)
    ap.add_argument("--out", type=Path, required=True, help="JSONL: every record with the run it came from")
    args = ap.parse_args()
    records = []
    for k, scene in enumerate(parse_scene_specs(args.scenes)):
        out = subprocess.run(
            _conav("run", "--scene", scene, "--episode", str(args.episode), "--robots", "2", "--json"),
            check=True,
            capture_output=True,
            text=True,
        ).stdout
        records.append({**json.loads(out.strip().splitlines()[-1]), "run": "conav run"})
        for j, (name, extra) in enumerate(TEAM_VARIANTS.items()):
            with tempfile.TemporaryDirectory() as tmp:
                records.append(
                    {**run_ros(scene, args.episode, extra, Path(tmp), 60 + 2 * k + j), "run": name}
                )
    args.out.write_text("".join(json.dumps(r) + "\n" for r in records))
    print(ros_table(records))


if __name__ == "__main__":
    main()
