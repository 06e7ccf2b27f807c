"""Typed configuration of a team run. Defaults follow DESIGN.md (paper / habitat ObjectNav settings)."""

from __future__ import annotations

import dataclasses
import json
import math
import zlib
from dataclasses import dataclass, field
from typing import Any

from conav.core.errors import InputError
from conav.core.types import CameraIntrinsics


@dataclass
class SensorConfig:
    width: int = 640
    height: int = 480
    hfov_deg: float = 79.0
    min_depth: float = 0.5
    max_depth: float = 5.0

    @property
    def intrinsics(self) -> CameraIntrinsics:
        return CameraIntrinsics.from_hfov(self.width, self.height, self.hfov_deg)


@dataclass
class RobotConfig:
    radius: float = 0.18
    height: float = 0.88
    camera_height: float = 0.88
    forward_step: float = 0.25
    turn_deg: float = 30.0
    tilt_deg: float = 30.0
    min_pitch_deg: float = -60.0
    max_pitch_deg: float = 30.0

    @property
    def turn(self) -> float:
        return math.radians(self.turn_deg)

    @property
    def tilt(self) -> float:
        return math.radians(self.tilt_deg)


@dataclass
class MapConfig:
    resolution: float = 0.05
    size_m: float = 24.0
    #: grow the map beyond ``size_m`` when the scene does not fit in it centred on the team start (the
    #: size then follows the scene: twice its farthest extent from the start, plus 1 m, whole metres)
    fit_scene: bool = True
    #: points between these heights above the floor are obstacles for the robot
    obstacle_min_height: float = 0.15
    obstacle_max_height: float = 1.2
    #: points above this height (ceiling, upper walls) are ignored entirely
    max_height: float = 1.8
    #: back-project every n-th pixel in each image direction (1 = every pixel)
    pixel_stride: int = 2
    #: points seen by fewer than this many frames are not obstacles (noise guard); 1 = no guard
    obstacle_min_hits: int = 1
    #: occupancy evidence per cell (log-odds, OctoMap's defaults: hit 0.85 = p 0.7, miss -0.4 = p 0.4):
    #: a frame whose rays pass through a cell's obstacle band before their first hit is free-space
    #: evidence, so obstacles from sensor noise are cleared by later views; False = "ever hit"
    free_space_evidence: bool = True
    logodds_hit: float = 0.85
    logodds_miss: float = -0.4
    #: a collision ahead of a robot: strong evidence, yet not enough to wall it in where the camera saw
    #: free floor many times (scrapes along a wall under actuation noise); two bumps are
    logodds_bump: float = 2.0
    #: log-odds clamps (OctoMap: p 0.12 / 0.97): bounded evidence keeps the map able to change
    logodds_min: float = -2.0
    logodds_max: float = 3.5
    #: drop isolated obstacle points (fewer than ``outlier_min_points`` of a frame's points in the 3 x 3
    #: cells around them) and pixels at depth discontinuities (flying pixels) before they are mapped
    outlier_filter: bool = False
    outlier_min_points: int = 3
    #: a pixel whose depth differs from a neighbour's by more than this fraction is a flying-pixel suspect
    outlier_edge_jump: float = 0.08
    #: which pixels at depth edges the filter drops: "span" (any pixel whose neighbourhood spans the jump:
    #: both sides of every edge, real structure included) or "flying" (only pixels that no neighbour within
    #: the jump supports: flying pixels between two surfaces; on noise-free frames it drops almost nothing)
    outlier_edges: str = field(default="flying", metadata={"choices": ("span", "flying")})
    #: with the filter and free-space evidence (robust mapping of noisy depth and poses):
    #: points in a cell of the virtual scan that hold fewer than this share of the points of a cell up
    #: to 15 cm behind it on the same ray are depth noise in front of a surface, not obstacles, and the
    #: ray carves through them (0 = off)
    outlier_front_share: float = 0.2
    #: ... free-space carving stops this far (m) before a ray's first return (0.1 without the filter)
    outlier_carve_margin: float = 0.0
    #: ... a frame's hit in a cell weighs (outlier_hit_range / r)^2, at least 0.2, when the cell's
    #: nearest point is r > outlier_hit_range metres away (depth noise grows as r^2, a yaw error's
    #: offset as r); 0 = full weight at any range. A hit no longer flips a cell that misses made free
    #: (the cell is an obstacle while its log-odds is positive)
    outlier_hit_range: float = 1.0
    #: a target object needs this many supporting points (cells) before it counts as found
    target_min_cells: int = 4
    #: ... and this many frames that saw it
    target_min_frames: int = 2
    #: ... and detections in at least this share of the frames whose points fell in its cells
    #: (0 = not checked): a look-alike that a detector mislabels only now and then stays unconfirmed
    target_min_agreement: float = 0.0


@dataclass
class VerifyConfig:
    """Evidence per candidate object and the close look before STOP (``mapping/evidence.py``,
    ``agent/verification.py``). ``enabled`` False is the earlier behaviour: a target counts as found with
    ``map.target_min_cells`` / ``target_min_frames`` support and a robot STOPs at the first frame that
    shows the target category within 1.5 m."""

    enabled: bool = True
    #: a candidate is pursued once its belief (log-odds that it is the target) reaches this
    pursue_belief: float = 1.0
    #: ... and a robot STOPs at it only with at least this belief after its close look
    stop_belief: float = 3.0
    #: the close look: this many frames of the candidate from close range, adding this much evidence,
    #: unless the belief is already ``trust_belief`` (then one close frame will do)
    close_frames: int = 2
    close_gain: float = 1.0
    trust_belief: float = 6.0
    #: close range (m) and "large in view": the detection's mask covers this share of the image
    #: (0.015 = 4608 px of 640 x 480, a 68 x 68 px object: well past COCO's "small" limit)
    close_distance: float = 1.5
    close_min_share: float = 0.015
    #: cells whose evidence falls to this log-odds are no longer part of any candidate (dropped)
    drop_belief: float = -3.0
    #: a rejected candidate is pursued again only once its belief has risen this much above the belief
    #: it had when it was rejected (new views, from another side)
    recheck_gain: float = 2.0
    #: weight of the detection score in a detection's evidence (1 = the realistic profile's score model)
    score_weight: float = 0.5
    #: the detector's error rates for the evidence (a JSON file of ``scripts/calibrate_evidence.py``);
    #: "" = the detector's shipped calibration (``mapping/calibrations/NAME.json``), else the realistic
    #: profile's rates
    rates: str = ""
    #: second opinion on the close-look crop: "" (none), "onnx", "yolo", "nanodet" or "vlm"
    verifier: str = field(default="", metadata={"choices": ("", "onnx", "yolo", "nanodet", "vlm")})
    #: evidence (log-odds) of the second opinion's yes / no, and its calls per episode at most
    verifier_weight: float = 2.0
    verifier_max_calls: int = 6


@dataclass
class FrontierConfig:
    #: clusters with fewer cells than this are noise
    min_size: int = 8
    #: obstacles are dilated by this many cells before frontier cells next to them are removed
    obstacle_dilation: int = 3
    #: at most this many frontiers are offered to a planner (the largest)
    max_frontiers: int = 6


@dataclass
class LocalPolicyConfig:
    #: obstacles are inflated by this radius (robot radius plus a margin) for path planning
    inflation_radius: float = 0.2
    #: distance along the path of the short-range local goal
    lookahead: float = 0.5
    #: a robot closer than this to its frontier goal has reached it
    goal_radius: float = 0.4
    #: turn towards the local goal when the heading error exceeds this (degrees)
    heading_tolerance_deg: float = 20.0
    #: replan the distance field after this many steps even without new obstacles
    replan_every: int = 5
    #: steps without progress before a robot is declared stuck and recovers
    stuck_steps: int = 8
    #: STOP when within this distance of the stopping cell near a found target
    stop_radius: float = 0.1
    #: stop cells are chosen no farther than this from the target object
    stop_max_distance: float = 1.0
    #: camera pitch (degrees, negative = down) the robot settles at before it drives
    cruise_pitch_deg: float = -30.0


@dataclass
class PlannerConfig:
    name: str = "cost_utility"
    replan_every: int = 25
    #: a decision triggered by a robot event (reached / vanished / stuck) waits until this many steps
    #: have passed since the last one, so events of several robots are decided together
    event_replan_gap: int = 3
    #: cost-utility trade-off: score = utility(size) - lambda * distance (metres)
    cu_lambda: float = 1.0
    #: cap of frontier count per decision (also the VLM cap)
    max_frontiers: int = 6
    options: dict[str, Any] = field(default_factory=dict)


@dataclass
class PerceptionConfig:
    name: str = "oracle"
    #: probability that a visible object is missed in a frame
    miss_rate: float = 0.0
    #: probability per frame of a false positive of the target category
    false_positive_rate: float = 0.0
    #: objects with fewer visible pixels than this are not detected
    min_pixels: int = 50
    score_threshold: float = 0.5
    #: objects of other categories than the goal ones (sinks, nightstands, tables: the context a semantic
    #: planner reasons with) reported per frame, the largest first; 0 reports goal categories only
    context_objects: int = 8
    #: oracle error profile: "oracle" (exact, plus miss_rate / false_positive_rate) or "realistic"
    profile: str = "oracle"
    #: learned detectors: weights file (None = the backend's default) and an optional labels file
    weights: str | None = None
    labels: str | None = None
    #: raw model label -> conav category, overriding the synonym table (e.g. {"Normal": "person"})
    label_map: dict[str, str] = field(default_factory=dict)
    #: network input side in pixels (None = the model's own)
    input_size: int | None = None
    #: non-maximum suppression IoU threshold
    nms_iou: float = 0.45
    max_detections: int = 100
    #: CPU threads of the learned detector
    threads: int = 2
    #: segmenter of learned detections: "box-depth" or "mobilesam"
    segmenter: str = "box-depth"
    #: MobileSAM checkpoint (vit_t)
    segmenter_weights: str | None = None


@dataclass
class VlmConfig:
    base_url: str | None = None
    model: str = "gpt-4o"
    api_key_env: str = "OPENAI_API_KEY"
    cache_dir: str | None = None
    cache_mode: str = "off"
    map_mode: str = "semantic"
    #: "per_frontier", "composite", or "none": a text-only prompt for models that take no images
    image_mode: str = "per_frontier"
    image_format: str = "png"
    max_image_px: int = 512
    timeout_s: float = 60.0
    max_attempts: int = 4
    backoff_s: float = 1.0
    temperature: float = 0.1
    max_tokens: int = 400
    fallback: str = "cost_utility"
    #: reply format asked for: "json_schema" (structured outputs: the reply's schema, constrained decoding on
    #: vLLM / llama.cpp), "json_object" (JSON mode) or "text"; a server that rejects it gets the next weaker
    #: form, once per run
    response_format: str = "json_schema"
    #: frontier descriptions of the text-only prompt (image_mode "none") list objects seen this close (m)
    near_radius_m: float = 2.0
    budget_usd: float | None = None
    asynchronous: bool = False
    log_path: str | None = None
    #: USD per million tokens (input, output) by model name
    prices: dict[str, tuple[float, float]] = field(
        default_factory=lambda: {
            "gpt-4o": (2.5, 10.0),
            "gpt-4o-mini": (0.15, 0.6),
            "gpt-4.1": (2.0, 8.0),
            "gpt-4.1-mini": (0.4, 1.6),
        }
    )


@dataclass
class DepthNoiseConfig:
    """Depth sensor errors (``conav.sim.noise``). ``model`` none | kinect | realsense chooses the axial
    noise law and the stereo parameters; the invalid-pixel fields apply to every model but none."""

    model: str = "none"
    #: stereo baseline (m), focal length (px of the simulated image) and disparity step (px) of the
    #: disparity quantisation; 0 = the model's own (kinect: 0.075 m, 580 px, 1/8; realsense D455:
    #: 0.095 m, the simulated camera's fx, 1/32); disparity_step_px < 0 turns quantisation off
    baseline_m: float = 0.0
    focal_px: float = 0.0
    disparity_step_px: float = 0.0
    #: realsense: RMS subpixel disparity error (px) in Intel's depth RMS formula
    subpixel: float = 0.08
    #: multiplies the axial noise standard deviation (0 = only quantisation and invalid pixels)
    axial_scale: float = 1.0
    #: fraction of valid pixels dropped at random
    dropout: float = 0.005
    #: surfaces seen more obliquely than this (degrees from their normal) return no depth
    grazing_max_deg: float = 80.0
    #: a depth step to a neighbour pixel larger than this fraction of the depth is an object edge
    edge_jump: float = 0.05
    #: at object edges: probability of no depth, and of a flying pixel between the two surfaces
    edge_invalid: float = 0.3
    edge_flying: float = 0.3


@dataclass
class ColourNoiseConfig:
    """Colour sensor errors: signal-dependent shot noise plus read noise (variance = shot * I + read^2,
    in 8-bit counts) and a slowly wandering auto-exposure gain."""

    enabled: bool = False
    shot: float = 0.3
    read: float = 2.0
    #: standard deviation of log exposure gain; it follows an AR(1) process with this correlation
    exposure_sigma: float = 0.08
    exposure_corr: float = 0.9


@dataclass
class ActuationNoiseConfig:
    """Motion errors of the discrete actions: model none | locobot (the PyRobot LoCoBot noise model
    that habitat-sim ships: truncated Gaussians per controller, Murali et al. 2019)."""

    model: str = "none"
    controller: str = "ILQR"
    #: scales the noise (0.5 as the Habitat 2020 PointNav challenge)
    multiplier: float = 0.5
    #: on a collision slide along the obstacle instead of stopping (habitat's allow_sliding)
    sliding: bool = False


@dataclass
class LocalisationConfig:
    """The pose a robot believes: gt | odometry (integrated noisy odometry, drift grows with distance)
    | lidar (small bounded error, FAST-LIO-class)."""

    mode: str = "gt"
    #: odometry: std of the position error per metre moved (forward and sideways)
    odometry_trans: float = 0.02
    #: odometry: std of the heading error per radian turned, and per metre moved
    odometry_rot: float = 0.01
    odometry_yaw_per_m: float = 0.005
    #: lidar: stationary error, std and bound of position (m) and heading (degrees); AR(1) correlation
    lidar_sigma_xy: float = 0.02
    lidar_max_xy: float = 0.05
    lidar_sigma_yaw_deg: float = 0.5
    lidar_max_yaw_deg: float = 1.5
    lidar_corr: float = 0.9


#: the names ``--noise`` takes
NOISE_PRESETS = ("none", "realistic")


@dataclass
class NoiseConfig:
    """Sensor, motion and localisation errors of the simulator (``--noise none|realistic``)."""

    #: the preset the settings started from (recorded in results; "custom" once a part was changed)
    preset: str = field(default="none", metadata={"choices": (*NOISE_PRESETS, "custom")})
    depth: DepthNoiseConfig = field(default_factory=DepthNoiseConfig)
    colour: ColourNoiseConfig = field(default_factory=ColourNoiseConfig)
    actuation: ActuationNoiseConfig = field(default_factory=ActuationNoiseConfig)
    localisation: LocalisationConfig = field(default_factory=LocalisationConfig)


def noise_preset(name: str) -> NoiseConfig:
    """``none``: perfect sensors, motion and poses. ``realistic``: a RealSense D455-like depth camera
    (640 x 480), colour noise, LoCoBot actuation noise (x 0.5) and lidar-class localisation."""
    if name not in NOISE_PRESETS:
        raise InputError(f"--noise {name!r}: unknown preset (choose from {', '.join(NOISE_PRESETS)})")
    cfg = NoiseConfig(preset=name)
    if name == "realistic":
        cfg.depth.model = "realsense"
        cfg.colour.enabled = True
        cfg.actuation.model = "locobot"
        cfg.localisation.mode = "lidar"
    return cfg


def _localisation_mode(noise: NoiseConfig, odometry_noise: float) -> str:
    mode = noise.localisation.mode
    return "odometry" if mode == "gt" and odometry_noise > 0 else mode


def noise_summary(noise: NoiseConfig, odometry_noise: float = 0.0) -> dict[str, Any]:
    """The noise settings of a run in a few fields (for result records and tables)."""
    act = noise.actuation
    return {
        "noise": noise.preset,
        "noise_depth": noise.depth.model,
        "noise_colour": bool(noise.colour.enabled),
        "noise_actuation": "none" if act.model == "none" else f"{act.model}x{act.multiplier:g}",
        "noise_sliding": bool(act.sliding),
        "localisation": _localisation_mode(noise, odometry_noise),
    }


def noise_id(noise: NoiseConfig, odometry_noise: float = 0.0) -> str | None:
    """None for a run without any error model, else a short readable name of the parts that are on
    plus a checksum of every noise setting (runs with different settings never share an id)."""
    summary = noise_summary(noise, odometry_noise)
    parts = []
    if summary["noise_depth"] != "none":
        parts.append(f"depth:{summary['noise_depth']}")
    if summary["noise_colour"]:
        parts.append("colour")
    if summary["noise_actuation"] != "none":
        parts.append(f"act:{summary['noise_actuation']}" + ("+slide" if summary["noise_sliding"] else ""))
    if summary["localisation"] != "gt":
        parts.append(f"loc:{summary['localisation']}")
    if not parts:
        return None
    settings = dataclasses.asdict(noise)
    settings.pop("preset")
    settings["odometry_noise"] = odometry_noise
    crc = zlib.crc32(json.dumps(settings, sort_keys=True).encode()) & 0xFFFF
    return f"{','.join(parts)}#{crc:04x}"


@dataclass
class TeamConfig:
    robots: int = 2
    max_steps: int = 500
    seed: int = 0
    success_distance: float = 0.1
    #: shorthand kept from earlier versions: > 0 selects odometry localisation with this error per
    #: metre moved and per radian turned (unless ``noise.localisation`` says otherwise)
    odometry_noise: float = 0.0
    robots_collide: bool = False
    sensor: SensorConfig = field(default_factory=SensorConfig)
    robot: RobotConfig = field(default_factory=RobotConfig)
    map: MapConfig = field(default_factory=MapConfig)
    verify: VerifyConfig = field(default_factory=VerifyConfig)
    frontier: FrontierConfig = field(default_factory=FrontierConfig)
    local: LocalPolicyConfig = field(default_factory=LocalPolicyConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    perception: PerceptionConfig = field(default_factory=PerceptionConfig)
    vlm: VlmConfig = field(default_factory=VlmConfig)
    noise: NoiseConfig = field(default_factory=NoiseConfig)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def validate(self) -> TeamConfig:
        """Check every field's type, range and choices (``conav.core.validation``); raise an InputError
        naming the first bad field."""
        from conav.core.validation import validate_config

        return validate_config(self)


def apply_overrides(obj: Any, overrides: dict[str, Any], where: str = "config") -> None:
    """Set nested dataclass fields from a flat ``{"planner.cu_lambda": 2.0}`` mapping, with clear errors.

    Keys of free-form option maps are set the same way: ``planner.options.semantic_weight`` (the
    planner checks its own options and names any it cannot use)."""
    for key, value in overrides.items():
        target = obj
        parts = key.split(".")
        for i, part in enumerate(parts[:-1]):
            if not hasattr(target, part):
                raise InputError(f"{where}: unknown section {part!r} in {key!r}")
            target = getattr(target, part)
            if isinstance(target, dict):
                if i != len(parts) - 2 or not parts[-1]:
                    raise InputError(f"{where}: {key!r}: set one option as {'.'.join(parts[: i + 1])}.NAME")
                target[parts[-1]] = value
                break
        else:
            _set_field(target, parts[-1], key, value, where)


def _set_field(target: Any, leaf: str, key: str, value: Any, where: str) -> None:
    if not dataclasses.is_dataclass(target) or leaf not in {f.name for f in dataclasses.fields(target)}:
        raise InputError(f"{where}: unknown field {key!r}")
    setattr(target, leaf, value)
