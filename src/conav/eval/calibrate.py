"""Collect what a detector does on rendered frames of training houses, for ``mapping/evidence_fit.py``.

Frames: in every house, ``frames_per_scene`` poses on the navigable grid (seeded), a random heading, and a
camera pitch of 0, -15 or -30 degrees (the team loop cruises at -30 and looks level at what it verifies),
at the robot's camera height, 640 x 480: what the team loop feeds its detector. The detector runs as in
the loop (boxes, then the segmenter's masks). A detection *lies on* the object that holds at least
``ON_OBJECT`` of its mask's pixels; it is a true detection when that object is of the detection's
category. An object is *seen* in a frame with at least ``MIN_PIXELS`` pixels; its distance is the median
depth of those pixels.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from conav.core.config import TeamConfig
from conav.core.types import GOAL_CATEGORIES, Detection, Observation, Pose
from conav.eval.episode import scene_assets
from conav.eval.sightings import majority_instance
from conav.mapping.evidence_fit import CalibrationData, Sighting
from conav.perception.registry import make_detector
from conav.sim.scene import instance_category

ON_OBJECT = 0.3
MIN_PIXELS = 50
PITCHES_DEG = (0.0, -15.0, -30.0)


def collect(
    config: TeamConfig,
    scene_specs: Sequence[str],
    frames_per_scene: int,
    seed: int = 0,
    progress: Callable[[int, int], None] | None = None,
) -> CalibrationData:
    """Run ``config``'s detector on seeded frames of every scene and record its sightings and scores."""
    detector = make_detector(config)
    rng = np.random.default_rng(seed)
    detector.reset(np.random.default_rng(seed + 1))
    intr = config.sensor.intrinsics
    data = CalibrationData(tuple(GOAL_CATEGORIES), float(config.perception.score_threshold))
    done = 0
    for spec in scene_specs:
        assets = scene_assets(spec, config.robot.radius, config.robot.height)
        cats = {iid: instance_category(inst) for iid, inst in assets.scene.instances.items()}
        for _ in range(frames_per_scene):
            xy = assets.navgrid.sample_navigable(rng)
            pose = Pose(float(xy[0]), float(xy[1]), float(rng.uniform(-math.pi, math.pi)))
            pitch = math.radians(float(rng.choice(PITCHES_DEG)))
            frame = assets.renderer.render(
                pose,
                config.robot.camera_height,
                pitch,
                intr,
                config.sensor.min_depth,
                config.sensor.max_depth,
            )
            obs = Observation(
                0, done, frame.rgb, frame.depth, pose, config.robot.camera_height, pitch, intr, "chair"
            )
            _record(data, spec, frame.instance, frame.depth, cats, detector.detect(obs))
            done += 1
            if progress is not None:
                progress(done, frames_per_scene * len(scene_specs))
        assets.renderer.close()
    return data


def _record(
    data: CalibrationData,
    spec: str,
    instance: np.ndarray,
    depth: np.ndarray,
    cats: dict[int, str],
    detections: Sequence[Detection],
) -> None:
    ids, counts = np.unique(instance[instance > 0], return_counts=True)
    labels: dict[int, set[str]] = {}
    goals = set(GOAL_CATEGORIES)
    for det in detections:
        if det.category not in goals:
            continue
        top, held = majority_instance(instance, det.mask)
        on = top if top and held >= ON_OBJECT * max(1, int(det.mask.sum())) else 0
        if on and cats.get(on) == det.category:
            data.true_scores.append(float(det.score))
        else:
            data.false_scores.append(float(det.score))
        if on:
            labels.setdefault(on, set()).add(det.category)
    for iid, n in zip(ids.tolist(), counts.tolist(), strict=True):
        if n < MIN_PIXELS or iid not in cats:
            continue
        d = depth[instance == iid]
        d = d[d > 0]
        data.sightings.append(
            Sighting(
                f"{spec}#{iid}",
                cats[iid],
                float(n),
                float(np.median(d)) if len(d) else 0.0,
                frozenset(labels.get(iid, set())),
            )
        )
