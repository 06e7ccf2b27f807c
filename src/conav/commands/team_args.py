"""The team-run flags shared by `conav run`, `eval`, `demo`, `ros team` and `replay`, and the
`TeamConfig` they build (with `--set` overrides, validated: one line naming the bad flag or field)."""

from __future__ import annotations

import argparse
import json
from typing import Any

from conav.core.config import NOISE_PRESETS, TeamConfig, apply_overrides, noise_preset
from conav.core.errors import InputError


def add_team_args(p: argparse.ArgumentParser, multi: bool = False) -> None:
    if multi:
        p.add_argument("--robots", default="2", help="team sizes, comma separated (e.g. 1,2,3)")
        p.add_argument("--planner", default="cost_utility", help="planner names, comma separated")
    else:
        p.add_argument("--robots", type=int, default=2, help="number of robots")
        p.add_argument("--planner", default="cost_utility", help="global planner name")
    p.add_argument("--seed", type=int, default=0, help="run seed (same seed, same run)")
    p.add_argument("--max-steps", type=int, default=500)
    p.add_argument("--success-distance", type=float, default=0.1, help="metres (0.1 as the paper)")
    p.add_argument("--replan-every", type=int, default=25, help="global replanning period in steps")
    p.add_argument("--cu-lambda", type=float, default=None, help="cost-utility trade-off lambda")
    p.add_argument("--miss-rate", type=float, default=0.0, help="oracle detector: miss probability")
    p.add_argument(
        "--false-positive-rate", type=float, default=0.0, help="oracle detector: false positives per frame"
    )
    p.add_argument("--odometry-noise", type=float, default=0.0, help="odometry noise per metre moved")
    p.add_argument(
        "--noise",
        default="none",
        choices=list(NOISE_PRESETS),
        help="simulator errors: none, or realistic (RealSense-like depth, colour noise, LoCoBot actuation "
        "noise, lidar-class localisation; also turns on map.outlier_filter); parts via --set noise.*",
    )
    p.add_argument(
        "--detector", default="oracle", help="oracle (simulator ground truth), nanodet (bundled), onnx, yolo"
    )
    p.add_argument("--weights", default=None, help="weights file of a learned detector")
    p.add_argument("--segmenter", default="box-depth", help="box-depth or mobilesam (learned detectors)")
    p.add_argument(
        "--perception", default="oracle", choices=["oracle", "realistic"], help="error profile of the oracle"
    )
    p.add_argument(
        "--verifier",
        default="",
        choices=["", "onnx", "yolo", "nanodet", "vlm"],
        help="second opinion on a candidate at the close look before STOP: a second detector on the crop, or "
        "the VLM asked yes/no (vlm.* settings)",
    )
    p.add_argument(
        "--no-verify",
        action="store_true",
        help="the earlier stop rule: no per-object evidence, no close look (verify.enabled=false)",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override any config field, e.g. --set local.lookahead=0.75 (JSON values)",
    )
    g = p.add_argument_group("VLM planner (--planner vlm)")
    g.add_argument(
        "--vlm-base-url", default=None, help="OpenAI-compatible endpoint, e.g. http://localhost:8000/v1"
    )
    g.add_argument("--vlm-model", default="gpt-4o")
    g.add_argument(
        "--vlm-api-key-env", default="OPENAI_API_KEY", help="environment variable holding the API key"
    )
    g.add_argument("--vlm-cache", default=None, metavar="DIR", help="reply cache directory")
    g.add_argument(
        "--vlm-cache-mode",
        default=None,
        choices=["off", "read", "write", "readwrite"],
        help="default: readwrite when --vlm-cache is given, else off",
    )
    g.add_argument("--vlm-map", default="semantic", choices=["semantic", "obstacle"])
    g.add_argument(
        "--vlm-images",
        default="per_frontier",
        choices=["per_frontier", "composite", "none"],
        help="map images in the prompt; none: a text-only prompt (models without images)",
    )
    g.add_argument(
        "--vlm-response-format",
        default="json_schema",
        choices=["json_schema", "json_object", "text"],
        help="reply format asked for (a server that rejects it gets the next weaker one)",
    )
    g.add_argument("--vlm-fallback", default="cost_utility", help="classical planner used on bad replies")
    g.add_argument("--vlm-timeout", type=float, default=60.0, help="seconds per request")
    g.add_argument("--vlm-max-attempts", type=int, default=4)
    g.add_argument("--vlm-budget-usd", type=float, default=None, help="stop calling the VLM past this cost")
    g.add_argument("--vlm-log", default=None, metavar="FILE", help="JSONL log of every VLM call")
    g.add_argument(
        "--vlm-async",
        action="store_true",
        help="do not wait for replies: robots keep their goals until one arrives (real robots)",
    )


def config_from(args: argparse.Namespace, robots: int, planner: str) -> TeamConfig:
    cfg = TeamConfig()
    cfg.robots = robots
    cfg.planner.name = planner
    cfg.seed = args.seed
    cfg.max_steps = args.max_steps
    cfg.success_distance = args.success_distance
    cfg.planner.replan_every = args.replan_every
    if args.cu_lambda is not None:
        cfg.planner.cu_lambda = args.cu_lambda
    cfg.perception.miss_rate = args.miss_rate
    cfg.perception.false_positive_rate = args.false_positive_rate
    cfg.perception.name = args.detector
    cfg.perception.weights = args.weights
    cfg.perception.segmenter = args.segmenter
    cfg.perception.profile = args.perception
    cfg.verify.verifier = getattr(args, "verifier", "")
    cfg.verify.enabled = not getattr(args, "no_verify", False)
    cfg.odometry_noise = args.odometry_noise
    cfg.noise = noise_preset(args.noise)
    if args.noise != "none":
        cfg.map.outlier_filter = True
    v = cfg.vlm
    v.base_url = args.vlm_base_url
    v.model = args.vlm_model
    v.api_key_env = args.vlm_api_key_env
    v.cache_dir = args.vlm_cache
    v.cache_mode = args.vlm_cache_mode or ("readwrite" if args.vlm_cache else "off")
    v.map_mode = args.vlm_map
    v.image_mode = args.vlm_images
    v.response_format = args.vlm_response_format
    v.fallback = args.vlm_fallback
    v.timeout_s = args.vlm_timeout
    v.max_attempts = args.vlm_max_attempts
    v.budget_usd = args.vlm_budget_usd
    v.log_path = args.vlm_log
    v.asynchronous = args.vlm_async
    overrides = set_overrides(args.set)
    apply_overrides(cfg, overrides, where="--set")
    if any(k.startswith("noise.") and k != "noise.preset" for k in overrides):
        cfg.noise.preset = "custom"
    _validate(cfg, args, overrides)
    return cfg


def set_overrides(items: list[str]) -> dict[str, Any]:
    overrides: dict[str, Any] = {}
    for item in items:
        if "=" not in item:
            raise InputError(f"--set {item!r}: expected KEY=VALUE")
        key, raw = item.split("=", 1)
        try:
            overrides[key] = json.loads(raw)
        except json.JSONDecodeError:
            overrides[key] = raw
    return overrides


#: config fields set by a flag of add_team_args (named in validation errors)
_FLAGS = {
    "robots": "--robots",
    "seed": "--seed",
    "max_steps": "--max-steps",
    "success_distance": "--success-distance",
    "planner.replan_every": "--replan-every",
    "planner.cu_lambda": "--cu-lambda",
    "perception.miss_rate": "--miss-rate",
    "perception.false_positive_rate": "--false-positive-rate",
    "odometry_noise": "--odometry-noise",
    "vlm.timeout_s": "--vlm-timeout",
    "vlm.max_attempts": "--vlm-max-attempts",
    "vlm.budget_usd": "--vlm-budget-usd",
}


def _validate(cfg: TeamConfig, args: argparse.Namespace, overrides: dict[str, Any]) -> None:
    """One line naming the flag or ``--set`` field with a bad value (exit code 2 via InputError)."""
    from conav.core.validation import ConfigFieldError

    try:
        cfg.validate()
    except ConfigFieldError as exc:
        for path in (exc.path, exc.related):
            if path in overrides:
                value = json.dumps(overrides[path])
                reason = exc.reason if path == exc.path else f"{exc.path} = {exc.value!r} {exc.reason}"
                raise InputError(f"--set {path}={value}: {reason}") from None
        flag = _FLAGS.get(exc.path)
        if flag is not None:
            raise InputError(f"{flag} {exc.value!r}: {exc.reason}") from None
        raise
    if cfg.verify.rates:  # read the rates file now: a bad one is one error, not a failed episode each
        from conav.mapping.evidence import rates_for_detector

        try:
            rates_for_detector(cfg.perception.name, cfg.verify.rates)
        except InputError as exc:
            raise InputError(f"--set verify.rates: {exc}") from None


def check_planner(name: str) -> None:
    from conav.planning.registry import planner_names

    if name not in planner_names():
        raise InputError(f"unknown planner {name!r} (known: {', '.join(planner_names())})")


def check_detector(cfg: TeamConfig) -> None:
    """Unknown detector / segmenter / profile names fail before any episode starts."""
    from conav.perception.registry import detector_names
    from conav.perception.segmenters import SEGMENTERS

    if cfg.perception.name not in detector_names():
        raise InputError(f"unknown detector {cfg.perception.name!r} (known: {', '.join(detector_names())})")
    if cfg.perception.segmenter not in SEGMENTERS:
        raise InputError(
            f"unknown segmenter {cfg.perception.segmenter!r} (known: {', '.join(SEGMENTERS.names())})"
        )


def target_name(text: str) -> str:
    """A target as the user wrote it ("couch", "Kitchen Sink") -> conav's category ("sofa", "sink")."""
    from conav.core.categories import category_of

    name = category_of(text)
    if not name:
        raise InputError(f"--target {text!r}: expected a category name")
    return name


def category_list(text: str | None) -> list[str] | None:
    if text is None:
        return None
    names = [target_name(t) for t in text.split(",") if t.strip()]
    if not names:
        raise InputError(f"--categories {text!r}: expected category names separated by commas")
    return names


def int_list(text: str, flag: str) -> list[int]:
    try:
        values = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise InputError(f"{flag} {text!r}: expected integers separated by commas") from None
    if not values or min(values) < 1:
        raise InputError(f"{flag} {text!r}: team sizes must be >= 1")
    return values
