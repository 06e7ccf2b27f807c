"""What the target evidence costs per frame: the team map's update with verification on (the evidence
of every candidate, ``TargetAccumulator.evidence``) against the same episodes' update time, timed inside
the loop in the thread's CPU time (steadier than wall time on a shared machine). Medians in ms.

    OMP_NUM_THREADS=1 python scripts/evidence_cost.py --scenes procedural:100-103 --perception realistic
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from conav.core.config import TeamConfig
from conav.eval.episode import run_episode
from conav.mapping.targets import TargetAccumulator
from conav.mapping.team_map import TeamMap
from conav.sim.datasets.sources import load_episodes


def _timed(owner: type, name: str, into: list[float]) -> Callable[..., Any]:
    original = getattr(owner, name)

    def wrapper(*args: Any, **kwargs: Any) -> Any:
        t0 = time.thread_time()
        out = original(*args, **kwargs)
        into.append((time.thread_time() - t0) * 1000.0)
        return out

    setattr(owner, name, wrapper)
    return original


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenes", default="procedural:100-103")
    ap.add_argument("--episodes-per-scene", type=int, default=1)
    ap.add_argument("--perception", default="realistic", choices=("oracle", "realistic"))
    args = ap.parse_args()
    evidence_ms: list[float] = []
    update_ms: list[float] = []
    _timed(TargetAccumulator, "evidence", evidence_ms)
    _timed(TeamMap, "update", update_ms)
    config = TeamConfig(robots=2)
    config.planner.name = "greedy"
    config.perception.profile = args.perception
    for spec, episode in load_episodes(args.scenes, args.episodes_per_scene, seed=0):
        run_episode(spec, episode, config)
    ev = np.asarray(evidence_ms)
    up = np.asarray(update_ms)
    print(
        f"{len(up)} map updates, {len(ev)} with target evidence: evidence median {np.median(ev):.3f} ms "
        f"(p90 {np.percentile(ev, 90):.3f}), map update median {np.median(up):.2f} ms; evidence is "
        f"{ev.sum() / up.sum():.1%} of the map update's total time"
    )


if __name__ == "__main__":
    main()
