"""What the team map's outlier filter removes, on noise-free rendered frames and on the same frames with
the realistic depth noise (``map.outlier_filter``; ``mapping/freespace.py``).

Frames: the first ``--steps`` steps of one episode per house (2 robots, ground-truth perception, greedy),
rendered without noise; each frame is also corrupted with the realistic preset's depth model
(RealSense D455-like, seeded). For every frame and edge rule ("flying", the default, and "span", the
earlier one) the script counts the sampled valid pixels the edge test drops, the points above the floor
band the isolated-point test drops, the front ghosts the free-space scan drops (points in front of a
surface, ``map.outlier_front_share``), and, on the noisy frames, the share of the flying pixels (valid
pixels whose noisy depth is more than 10 % off the clean one at a depth edge) that are dropped.

    python scripts/outlier_filter_cost.py --scenes procedural:100-104 --steps 40
"""

from __future__ import annotations

import argparse
import functools
import json

import numpy as np

from conav.core.config import TeamConfig, noise_preset
from conav.core.types import CameraIntrinsics
from conav.eval.episode import scene_assets, start_episode
from conav.mapping.freespace import FreeSpaceCarver, edge_pixels, flying_pixels, isolated_points
from conav.mapping.projection import FrameProjector
from conav.mapping.voxels import VoxelLayout
from conav.sim.datasets.sources import load_episodes
from conav.sim.noise import DepthNoise

RULES = {"flying": flying_pixels, "span": edge_pixels}


@functools.lru_cache(maxsize=4)
def _carver(
    intrinsics: CameraIntrinsics, stride: int, max_range: float, resolution: float
) -> FreeSpaceCarver:
    """One carver per camera model (it caches its tables per pitch), as the team map keeps them."""
    return FreeSpaceCarver(intrinsics, stride, max_range, resolution)


def frame_counts(obs, geometry, cfg: TeamConfig, depth: np.ndarray) -> dict[str, float]:  # type: ignore[no-untyped-def]
    m = cfg.map
    proj = FrameProjector(obs.intrinsics, m.pixel_stride)
    layout = VoxelLayout.from_config(geometry, m)
    sampled = proj.sample(depth).reshape(proj.sampled_shape)
    out: dict[str, float] = {"valid": float((sampled > 0).sum())}
    for name, rule in RULES.items():
        exclude = rule(sampled, m.outlier_edge_jump)
        out[f"edge_{name}"] = float(exclude.sum())
        frame = proj.project(depth, obs.pose, obs.camera_height, obs.camera_pitch, 0.0, exclude, sampled)
        keep, cell, layer = layout.locate(frame.x, frame.y, frame.z, m.max_height)
        above = np.flatnonzero(layer >= layout.floor_layers)
        out[f"points_{name}"] = float(len(cell))
        lonely = isolated_points(cell[above], geometry, m.outlier_min_points)
        out[f"isolated_{name}"] = float(lonely.sum())
        ok = np.ones(len(keep), dtype=bool)
        ok[above[lonely]] = False
        carver = _carver(obs.intrinsics, m.pixel_stride, cfg.sensor.max_depth, geometry.resolution)
        _, ghosts = carver.scan(
            geometry,
            obs.pose,
            obs.camera_height,
            obs.camera_pitch,
            frame.pixels[keep][ok],
            frame.x[keep][ok],
            frame.y[keep][ok],
            layer[ok] >= layout.floor_layers,
            m.obstacle_min_height,
            m.outlier_front_share,
        )
        out[f"ghosts_{name}"] = float(0 if ghosts is None else ghosts.sum())
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenes", default="procedural:100-104")
    ap.add_argument("--steps", type=int, default=40)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    cfg = TeamConfig()
    cfg.planner.name = "greedy"
    noise = noise_preset("realistic").depth
    totals: dict[str, dict[str, float]] = {"clean": {}, "noisy": {}}
    fly_total, fly_removed = {"flying": 0.0, "span": 0.0}, {"flying": 0.0, "span": 0.0}
    rng = np.random.default_rng(args.seed)
    for spec, ep in load_episodes(args.scenes, 1, seed=args.seed):
        assets = scene_assets(spec)
        run = start_episode(assets, ep, cfg)
        model = DepthNoise(noise, cfg.sensor.intrinsics, cfg.sensor.min_depth, cfg.sensor.max_depth)
        obs = run.observations
        for _ in range(args.steps):
            for o in obs:
                noisy = model.apply(o.depth, rng)
                for kind, depth in (("clean", o.depth), ("noisy", noisy)):
                    for k, v in frame_counts(o, run.agent.geometry, cfg, depth).items():
                        totals[kind][k] = totals[kind].get(k, 0.0) + v
                proj = FrameProjector(o.intrinsics, cfg.map.pixel_stride)
                c = proj.sample(o.depth).reshape(proj.sampled_shape)
                n = proj.sample(noisy).reshape(proj.sampled_shape)
                edge = edge_pixels(c, 0.05)
                fly = (n > 0) & (c > 0) & edge & (np.abs(n - c) > 0.1 * c)
                for name, rule in RULES.items():
                    fly_total[name] += float(fly.sum())
                    fly_removed[name] += float((rule(n, cfg.map.outlier_edge_jump) & fly).sum())
            actions = run.agent.act(obs)
            if run.sim.episode_over or any(a.name == "STOP" for a in actions):
                break
            obs = run.sim.step(actions)
    report = {}
    for kind, t in totals.items():
        for name in RULES:
            removed = t[f"edge_{name}"] + t[f"isolated_{name}"] + t[f"ghosts_{name}"]
            report[f"{kind}_{name}"] = {
                "edge_share": round(t[f"edge_{name}"] / t["valid"], 5),
                "isolated_share": round(t[f"isolated_{name}"] / t["valid"], 5),
                "front_ghost_share": round(t[f"ghosts_{name}"] / t["valid"], 5),
                "removed_share": round(removed / t["valid"], 5),
            }
    for name in RULES:
        report[f"noisy_{name}"]["flying_removed"] = round(fly_removed[name] / max(fly_total[name], 1.0), 4)
    report["frames_valid_pixels"] = {k: int(t["valid"]) for k, t in totals.items()}
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
