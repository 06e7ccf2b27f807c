"""`conav bench`: a fixed workload that shows where the time goes, stage by stage (medians).

Workload: procedural house BENCH_SCENE, its first episode, seed 0, ground-truth perception. The
500-step episode runs with every target detection dropped (miss rate 1), so the team explores for the
full 500 steps and the per-step costs late in the episode are measured (map growth). The noise stage
times the sensor models on rendered 640 x 480 frames and the motion models per action, and runs the
episode again with ``--noise realistic`` (map update and its growth with noisy data).
"""

from __future__ import annotations

import copy
import cProfile
import functools
import math
import os
import platform
import pstats
import time
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from conav.core.config import TeamConfig
from conav.core.types import Pose

BENCH_SCENE = "procedural:3"
BUDGETS = {
    "render_ms": 25.0,
    "map_update_ms": 5.0,
    "frontiers_ms": 3.0,
    "local_plan_ms": 10.0,
    "team_step_ms": 60.0,
    "episode_s": 30.0,
    "map_update_growth": 1.3,
    "scaling_8_over_2": 4.5,
    "noise_depth_ms": 2.0,
    "noise_colour_ms": 2.0,
    "noise_motion_ms": 2.0,
    "map_update_ms_noisy": 5.0,
    "map_update_growth_noisy": 1.3,
}
#: team steps between two timings of the speed reference during the bench episode
REFERENCE_EVERY = 50
#: budgets that are lower bounds (rates)
MIN_BUDGETS = {"ros_loop_hz": 5.0}


def _median_ms(values: list[float]) -> float:
    return float(np.median(values)) * 1000.0 if values else math.nan


@functools.cache
def _reference_data() -> NDArray[np.float64]:
    return np.random.default_rng(0).random(200_000)


def speed_reference_ms(reps: int = 7) -> float:
    """Median time of a fixed one-thread CPU task (sorting 200 000 seeded floats five times): how fast the
    machine runs at the moment. A shared machine's speed drifts by up to 2x within a minute (other
    tenants, clock changes), so a bench figure is read beside the reference taken with it."""
    data = _reference_data()
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        for _ in range(5):
            np.sort(data, kind="quicksort")
        times.append(time.perf_counter() - t0)
    return _median_ms(times)


def _bench_render(assets: Any, cfg: TeamConfig, start: Pose, frames: int) -> dict[str, float]:
    from conav.core.config import SensorConfig

    out: dict[str, float] = {}
    for key, (w, h) in {"render_ms": (640, 480), "render_ms_320": (320, 240)}.items():
        intr = SensorConfig(width=w, height=h).intrinsics
        times = []
        for i in range(frames):
            pose = Pose(start.x, start.y, start.yaw + i * math.radians(30))
            t0 = time.perf_counter()
            assets.renderer.render(pose, cfg.robot.camera_height, 0.0, intr, 0.5, 5.0)
            times.append(time.perf_counter() - t0)
        out[key] = _median_ms(times[1:])
    return out


def _bench_noise(assets: Any, cfg: TeamConfig, start: Pose, frames: int) -> dict[str, float]:
    """Median cost of the realistic preset's sensor models per 640x480 frame, and of an action's
    actuation noise plus localisation update."""
    from conav.core.config import SensorConfig, noise_preset
    from conav.sim.motion import ActuationNoise, Localiser
    from conav.sim.noise import SensorNoise

    noise = noise_preset("realistic")
    sc = SensorConfig()
    sensor = SensorNoise(noise, sc.intrinsics, sc.min_depth, sc.max_depth, np.random.default_rng(0))
    assert sensor.depth is not None and sensor.colour is not None
    depth_t, colour_t = [], []
    for i in range(frames):
        pose = Pose(start.x, start.y, start.yaw + i * math.radians(30))
        pitch = -math.radians(30)
        frame = assets.renderer.render(pose, cfg.robot.camera_height, pitch, sc.intrinsics, 0.5, 5.0)
        d, c = frame.depth.copy(), frame.rgb.copy()
        t0 = time.perf_counter()
        sensor.depth.apply(d, sensor.rng)
        t1 = time.perf_counter()
        sensor.colour.apply(c, sensor.rng)
        t2 = time.perf_counter()
        depth_t.append(t1 - t0)
        colour_t.append(t2 - t1)
    act = ActuationNoise(noise.actuation, np.random.default_rng(1))
    loc = Localiser(noise.localisation, np.random.default_rng(2))
    loc.reset(start)
    motion_t = []
    for _ in range(200):
        t0 = time.perf_counter()
        m = act.forward(cfg.robot.forward_step)
        loc.update(start, Pose(start.x + m.forward, start.y + m.left, start.yaw + m.turn))
        motion_t.append(time.perf_counter() - t0)
    return {
        "noise_depth_ms": _median_ms(depth_t[1:]),
        "noise_colour_ms": _median_ms(colour_t[1:]),
        "noise_motion_ms": _median_ms(motion_t),
    }


def _map_growth(map_update: list[float], robots: int, steps: int) -> float:
    mu = np.asarray(map_update)
    per_step = mu[: (len(mu) // robots) * robots].reshape(-1, robots).sum(axis=1)
    hi = min(len(per_step), steps)
    early = per_step[: max(hi // 5, 1)]
    late = per_step[hi - max(hi // 5, 1) : hi]
    return float(np.mean(late) / max(np.mean(early), 1e-9))


def _run_steps(
    assets: Any, episode: Any, cfg: TeamConfig, steps: int, references: list[float] | None = None
) -> tuple[Any, list[float], float]:
    """Run the team loop for ``steps`` steps; return the agent, per-step wall times, total seconds. With
    ``references``, the speed reference is timed every REFERENCE_EVERY steps, between steps (outside their
    times), and appended there."""
    from conav.eval.episode import start_episode

    cfg = copy.deepcopy(cfg)
    cfg.max_steps = steps
    t_begin = time.perf_counter()
    run = start_episode(assets, episode, cfg)
    sim, agent, obs = run.sim, run.agent, run.observations
    step_times: list[float] = []
    aside = 0.0  # seconds spent on the speed reference, left out of the total
    while not sim.episode_over:
        if references is not None and len(step_times) % REFERENCE_EVERY == 0:
            t_ref = time.perf_counter()
            references.append(speed_reference_ms(reps=3))
            aside += time.perf_counter() - t_ref
        t0 = time.perf_counter()
        actions = agent.act(obs)
        obs = sim.step(actions)
        step_times.append(time.perf_counter() - t0)
    return agent, step_times, time.perf_counter() - t_begin - aside


def run_bench(
    quick: bool = False, profile: Path | None = None, threads: int = 2, ros: bool = True
) -> dict[str, Any]:
    from conav.eval.episode import SceneAssets, scene_assets
    from conav.sim.datasets.sources import load_episodes
    from conav.sim.render.factory import EmbreeRenderer

    os.environ["OMP_NUM_THREADS"] = str(threads)
    os.environ["OPENBLAS_NUM_THREADS"] = str(threads)
    cfg = TeamConfig()
    cfg.planner.name = "cost_utility"
    cfg.perception.miss_rate = 1.0  # explore the whole 500 steps (see module docstring)
    scene_spec, episode = load_episodes(BENCH_SCENE, 1, seed=0)[0]
    t0 = time.perf_counter()
    assets = scene_assets(scene_spec, cfg.robot.radius, cfg.robot.height)
    setup_s = time.perf_counter() - t0
    start = Pose(episode.start_position[0], episode.start_position[1], episode.start_yaw)

    report: dict[str, Any] = {
        "machine": f"{platform.machine()} {os.cpu_count()} cores, {platform.python_implementation()} "
        f"{platform.python_version()}",
        "threads": threads,
        "scene": scene_spec,
        "scene_setup_s": round(setup_s, 3),
    }
    report["reference_ms_start"] = speed_reference_ms()
    report["render_backend"] = type(assets.renderer).__name__
    report.update(_bench_render(assets, cfg, start, 11 if quick else 31))
    if not isinstance(assets.renderer, EmbreeRenderer):
        # the ray-casting backend, for comparison (it is the fallback where no GL context exists)
        embree = SceneAssets(assets.scene, EmbreeRenderer(assets.scene, threads), assets.navgrid)
        ref = _bench_render(embree, cfg, start, 11 if quick else 31)
        report["render_ms_embree"] = ref["render_ms"]
        report["render_ms_320_embree"] = ref["render_ms_320"]

    steps = 150 if quick else 500
    prof = cProfile.Profile() if profile else None
    if prof:
        prof.enable()
    references: list[float] = []
    agent, step_times, total = _run_steps(assets, episode, cfg, steps, references)
    report["reference_ms"] = float(np.median(references))
    if prof is not None and profile is not None:
        prof.disable()
        profile.parent.mkdir(parents=True, exist_ok=True)
        prof.dump_stats(str(profile))
        with open(profile.with_suffix(".txt"), "w") as fh:
            pstats.Stats(prof, stream=fh).sort_stats("cumulative").print_stats(40)
        report["profile"] = str(profile)
    t = agent.timings
    n = cfg.robots
    report["frame_wait_ms"] = _median_ms(t.frame_wait)
    report["perception_ms"] = _median_ms(t.perception)
    report["map_update_ms"] = _median_ms(t.map_update)
    report["frontiers_ms"] = _median_ms(t.frontiers)
    plan_steps = [v for v in t.global_plan if v > 0.0002]
    report["global_plan_ms"] = _median_ms(plan_steps)
    report["local_plan_ms"] = float(np.mean(t.local_plan)) * 1000.0 / n
    report["team_step_ms"] = _median_ms(step_times)
    report["episode_s"] = total * (500.0 / max(len(step_times), 1))
    report["map_update_growth"] = _map_growth(t.map_update, n, steps)
    report["steps"] = len(step_times)

    report.update(_bench_noise(assets, cfg, start, 11 if quick else 31))
    from conav.core.config import noise_preset

    noisy = copy.deepcopy(cfg)
    noisy.noise = noise_preset("realistic")
    noisy.map.outlier_filter = True
    noisy_agent, _, _ = _run_steps(assets, episode, noisy, steps)
    report["map_update_ms_noisy"] = _median_ms(noisy_agent.timings.map_update)
    report["map_update_growth_noisy"] = _map_growth(noisy_agent.timings.map_update, n, steps)

    scaling: dict[str, float] = {}
    scale_steps = 40 if quick else 100
    for robots in (1, 2, 4, 8):
        c = copy.deepcopy(cfg)
        c.robots = robots
        _, times, _ = _run_steps(assets, episode, c, scale_steps)
        scaling[str(robots)] = _median_ms(times)
    report["scaling"] = scaling
    report["scaling_8_over_2"] = scaling["8"] / scaling["2"]
    if ros:
        from conav.ros.bench import run_ros_bench

        report.update(run_ros_bench(steps=40 if quick else 100))
    report["reference_ms_end"] = speed_reference_ms()
    report = {k: (round(v, 3) if isinstance(v, float) else v) for k, v in report.items()}
    report["budgets"] = BUDGETS
    report["within_budget"] = {
        k: bool(report[k] <= b) for k, b in BUDGETS.items() if isinstance(report.get(k), (int, float))
    }
    report["within_budget"].update(
        {k: bool(report[k] >= b) for k, b in MIN_BUDGETS.items() if isinstance(report.get(k), (int, float))}
    )
    return report


def format_report(report: dict[str, Any]) -> str:
    lines = [
        f"conav bench on {report['machine']} ({report['threads']} threads), scene {report['scene']}, "
        f"renderer {report.get('render_backend')}"
    ]
    rows = [
        ("render_ms", "render 640x480 RGB-D + instance", "ms"),
        ("render_ms_320", "render 320x240", "ms"),
        ("render_ms_embree", "render 640x480, Embree ray casting", "ms"),
        ("frame_wait_ms", "waiting for a frame per robot-step", "ms"),
        ("perception_ms", "perception (oracle) per frame", "ms"),
        ("map_update_ms", "map update per robot-step", "ms"),
        ("frontiers_ms", "frontier extraction", "ms"),
        ("global_plan_ms", "global plan (cost_utility)", "ms"),
        ("local_plan_ms", "local planning per robot-step", "ms"),
        ("team_step_ms", "team step, 2 robots", "ms"),
        ("episode_s", "500-step 2-robot episode", "s"),
        ("map_update_growth", "map update growth (last/first fifth)", "x"),
        ("noise_depth_ms", "depth noise (realsense) per frame", "ms"),
        ("noise_colour_ms", "colour noise per frame", "ms"),
        ("noise_motion_ms", "actuation + localisation per action", "ms"),
        ("map_update_ms_noisy", "map update per robot-step, noise on", "ms"),
        ("map_update_growth_noisy", "map update growth, noise on", "x"),
        ("scaling_8_over_2", "team step 8 robots / 2 robots", "x"),
        ("ros_latency_ms", "ROS 2: last observation -> actions", "ms"),
        ("ros_loop_hz", "ROS 2: closed loop, 2 robots 640x480", "Hz"),
        ("ros_team_hz", "ROS 2: team node alone (1/step time)", "Hz"),
    ]
    for key, label, unit in rows:
        val = report.get(key)
        budget = BUDGETS.get(key)
        mark = ""
        if budget is not None and isinstance(val, (int, float)):
            mark = f"  (budget {budget:g}{unit}: {'ok' if val <= budget else 'OVER'})"
        low = MIN_BUDGETS.get(key)
        if low is not None and isinstance(val, (int, float)):
            mark = f"  (budget >= {low:g}{unit}: {'ok' if val >= low else 'UNDER'})"
        lines.append(
            f"  {label:<40} {val:>9.3f} {unit}{mark}"
            if isinstance(val, (int, float))
            else f"  {label:<40} {val}"
        )
    if report.get("ros_skipped"):
        lines.append(f"  ROS 2 figure skipped: {report['ros_skipped']}")
    if "reference_ms" in report:
        lines.append(
            f"  {'speed reference during the episode':<40} {report['reference_ms']:>9.3f} ms  (start "
            f"{report['reference_ms_start']:.3f}, end {report.get('reference_ms_end', float('nan')):.3f}; a "
            "fixed 1-thread sort, lower = faster machine)"
        )
    sc = report.get("scaling", {})
    lines.append("  team step by robots: " + ", ".join(f"{k}: {v:.1f} ms" for k, v in sc.items()))
    return "\n".join(lines)
