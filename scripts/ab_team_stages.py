"""A/B of functions of the team loop on ``conav bench``'s fixed workload, in one process.

The bench episode (procedural:3, 2 robots, 640 x 480, cost_utility, miss rate 1.0 unless ``--miss-rate``)
runs ``--reps`` times, alternating between the functions as they are in a base source tree (``--base``,
e.g. made by ``git archive REV src | tar -x -C /tmp/base``) and as they are in the working tree, so that
both see the same load of the shared machine. Prints the median of every stage (render per frame,
perception and map update per robot-step, frontiers, local planning, the whole team step) for each and
their ratio.

``--target module:attr`` swaps one attribute for the base tree's (repeatable);
``--target module:attr=base_module:base_attr`` takes the base value from elsewhere (a name that one
module imports from another); ``--base-renderer`` renders the "before" side with the base tree's GL
renderer and shaders. ``--noisy`` runs the bench's noisy workload (realistic noise, outlier filter).

    OMP_NUM_THREADS=2 OPENBLAS_NUM_THREADS=2 .venv/bin/python scripts/ab_team_stages.py \
        --base /tmp/base/src --target conav.perception.oracle:OracleDetector.detect --steps 150 --reps 4
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import importlib.util
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

STAGES = ("render", "frame_wait", "perception", "map_update", "frontiers", "local_plan", "step")


def _load_base(base: Path, module: str) -> Any:
    path = base.joinpath(*module.split(".")).with_suffix(".py")
    if not path.is_file():
        sys.exit(f"ab_team_stages: no {path}")
    name = f"_base_{module.replace('.', '_')}"
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod  # dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod


def _base_renderer_class(base: Path) -> Any:
    """The base tree's GLRenderer, compiled with the base tree's shaders."""
    shaders_name = "conav.sim.render.gl_shaders"
    current = sys.modules[shaders_name]
    sys.modules[shaders_name] = _load_base(base, shaders_name)
    try:
        return _load_base(base, "conav.sim.render.gl").GLRenderer
    finally:
        sys.modules[shaders_name] = current


def _resolve(root: Any, dotted: str) -> tuple[Any, str, Any]:
    """(owner object, attribute name, value) of ``dotted`` inside ``root``."""
    *owners, name = dotted.split(".")
    owner = root
    for part in owners:
        owner = getattr(owner, part)
    return owner, name, getattr(owner, name)


def _swaps(base: Path, targets: list[str]) -> list[tuple[Any, str, dict[str, Any]]]:
    """(owner, attribute, {"before": base value, "after": working-tree value}) per ``--target``."""
    out = []
    for target in targets:
        here, _, there = target.partition("=")
        module, attr = here.split(":")
        owner, name, new_value = _resolve(importlib.import_module(module), attr)
        base_module, base_attr = there.split(":") if there else (module, attr)
        _, _, old_value = _resolve(_load_base(base, base_module), base_attr)
        out.append((owner, name, {"before": old_value, "after": new_value}))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", type=Path, required=True, help="src/ folder of the base tree")
    ap.add_argument(
        "--target",
        action="append",
        default=[],
        help="module:attr[=base_module:base_attr], e.g. conav.x.y:Class.method (repeatable)",
    )
    ap.add_argument("--base-renderer", action="store_true", help="the base tree's GL renderer too")
    ap.add_argument("--noisy", action="store_true", help="realistic noise and the outlier filter")
    ap.add_argument("--steps", type=int, default=150)
    ap.add_argument("--reps", type=int, default=4, help="episodes per side, alternating")
    ap.add_argument("--miss-rate", type=float, default=1.0)
    args = ap.parse_args()

    from conav.core.config import TeamConfig, noise_preset
    from conav.eval import bench
    from conav.eval.episode import scene_assets
    from conav.sim.datasets.sources import load_episodes

    if not args.target and not args.base_renderer:
        sys.exit("ab_team_stages: nothing to compare (--target or --base-renderer)")
    swaps = _swaps(args.base, args.target)

    cfg = TeamConfig()
    cfg.planner.name = "cost_utility"
    cfg.perception.miss_rate = args.miss_rate
    if args.noisy:
        cfg.noise = noise_preset("realistic")
        cfg.map.outlier_filter = True
    spec, episode = load_episodes(bench.BENCH_SCENE, 1, seed=0)[0]
    assets = scene_assets(spec, cfg.robot.radius, cfg.robot.height)
    renderers = {"before": assets.renderer, "after": assets.renderer}
    if args.base_renderer:
        renderers["before"] = _base_renderer_class(args.base)(assets.scene)
    render_s: list[float] = []

    def timed(method: Any) -> Any:
        def timed_call(*a: Any, **kw: Any) -> Any:
            t0 = time.perf_counter()
            out = method(*a, **kw)
            render_s.append(time.perf_counter() - t0)
            return out

        return timed_call

    for renderer in set(renderers.values()):
        # a renderer that begins frames in the background is timed up to the hand-over (the wait for the
        # frame then falls in the stage that first uses it, perception)
        name = "begin" if hasattr(renderer, "_read_back") else "render"
        setattr(renderer, name, timed(getattr(renderer, name)))
    res: dict[str, dict[str, list[float]]] = {k: {s: [] for s in STAGES} for k in ("before", "after")}
    for rep in range(args.reps):
        for side in ("before", "after") if rep % 2 == 0 else ("after", "before"):
            for owner, name, values in swaps:
                setattr(owner, name, values[side])
            assets = dataclasses.replace(assets, renderer=renderers[side])
            render_s.clear()
            agent, step_s, _ = bench._run_steps(assets, episode, cfg, args.steps)
            res[side]["render"] += render_s
            for stage in STAGES[1:-1]:
                res[side][stage] += list(getattr(agent.timings, stage))
            res[side]["step"] += step_s
    for owner, name, values in swaps:
        setattr(owner, name, values["after"])
    print("| stage | before ms | after ms | after/before |")
    print("|---|---:|---:|---:|")
    for stage in STAGES:
        b = float(np.median(res["before"][stage])) * 1e3 if res["before"][stage] else float("nan")
        a = float(np.median(res["after"][stage])) * 1e3 if res["after"][stage] else float("nan")
        ratio = f"{a / b:.3f}" if b > 0 else "–"
        print(f"| {stage} | {b:.2f} | {a:.2f} | {ratio} |")
    mb, ma = (float(np.mean(res[k]["local_plan"])) * 1e3 for k in ("before", "after"))
    sb, sa = (float(np.mean(res[k]["step"])) * 1e3 for k in ("before", "after"))
    print(f"\nmeans: local planning {mb:.2f} -> {ma:.2f} ms ({ma / mb:.3f}), ", end="")
    print(f"team step {sb:.2f} -> {sa:.2f} ms ({sa / sb:.3f})")
    print(f"{len(res['before']['step'])} + {len(res['after']['step'])} team steps")


if __name__ == "__main__":
    main()
