"""Tables of the two studies whose files are not evaluation records, for ``results_tables.py``: the
frontier headroom study (decision files of ``frontier_headroom.py collect``) and ROS against ``conav run``
(the records of ``ros_vs_run.py``, each with the ``run`` it came from)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from frontier_headroom import analyse


def headroom_table(paths: Sequence[Path], names: Mapping[str, str]) -> str:
    """One row per decision file (family): held-out R² per fold and the regrets of ``analyse``."""
    lines = [
        "| family (episodes, decisions) | held-out R² per fold "
        "| regret per decision: greedy (= oracle − greedy) | semantic | fitted "
        "| semantic's cut of greedy's regret |",
        "|---|---|---|---|---|---|",
    ]
    for path in paths:
        found = analyse(path)
        regret = {k: np.asarray(v) for k, v in found["regret"].items()}

        def cell(kind: str, regret: dict[str, np.ndarray] = regret) -> str:
            v = regret[kind]
            return f"{v.mean():.3f} m (zero in {(v < 1e-6).mean():.1%})"

        cut = 1.0 - regret["semantic"].mean() / regret["greedy"].mean()
        folds = ", ".join(f"{r:.3f}" for r in found["r2"])
        label = names.get(path.name, path.name)
        lines.append(
            f"| {label} ({found['episodes']}, {found['decisions']}) | {folds} | {cell('greedy')} | "
            f"{cell('semantic')} | {cell('fitted')} | {cut:.0%} |"
        )
    return "\n".join(lines)


def ros_table(records: Sequence[Mapping[str, Any]]) -> str:
    """One row per episode and run: SR, SPL, steps, path lengths, the stopping robot and, over ROS, the
    error of the recovered frame of robot 1 against the simulator's truth."""
    lines = [
        "| episode | run | SR | SPL | steps | path lengths (m) | stopping robot | frame error (mm, deg) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in records:
        err = "–"
        got = (r.get("ros") or {}).get("alignment", {}).get("robot_1")
        if got:
            truth = r["odom_frames"][1]
            d_mm = 1000 * math.hypot(got["x"] - truth["x"], got["y"] - truth["y"])
            d_deg = math.degrees(abs(math.remainder(got["yaw"] - truth["yaw"], 2 * math.pi)))
            err = f"{d_mm:.2f}, {d_deg:.4f}"
        paths = ", ".join(f"{p:.2f}" for p in r["path_lengths"])
        lines.append(
            f"| {r['episode_id']} | {r['run']} | {r['success']} | {r['spl']:.3f} | {r['steps']} | {paths} | "
            f"{r['stop_robot']} | {err} |"
        )
    return "\n".join(lines)
