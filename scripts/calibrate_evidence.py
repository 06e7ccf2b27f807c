"""Measure a detector's error rates for the target evidence (``verify.rates``) on rendered frames of
training houses, and write them as the JSON that ``--set verify.rates=FILE`` reads (or, for a bundled
detector, that ships in ``src/conav/mapping/calibrations/NAME.json``).

    OMP_NUM_THREADS=2 python scripts/calibrate_evidence.py --detector nanodet --threshold 0.3 \\
        --scenes "procedural:0-29#furniture=textured" --frames-per-scene 40 \\
        --out src/conav/mapping/calibrations/nanodet.json

The houses must be ones that no evaluation uses (procedural 0-99 are training seeds). See
``conav.eval.calibrate`` for the frames and ``conav.mapping.evidence_fit`` for the fit.
"""

from __future__ import annotations

import argparse
import dataclasses
import shlex
import sys
from pathlib import Path

from conav.core.config import TeamConfig
from conav.eval.calibrate import collect
from conav.mapping.evidence_fit import fit_rates
from conav.sim.scenes.specs import parse_scene_specs


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--detector", required=True, help="perception.name (nanodet, onnx, yolo, ...)")
    ap.add_argument("--weights", default="", help="perception.weights (default: the detector's own)")
    ap.add_argument("--threshold", type=float, default=0.5, help="perception.score_threshold")
    ap.add_argument("--scenes", required=True)
    ap.add_argument("--frames-per-scene", type=int, default=40)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    config = TeamConfig()
    config.perception.name = args.detector
    config.perception.score_threshold = args.threshold
    if args.weights:
        config.perception.weights = args.weights
    specs = parse_scene_specs(args.scenes)

    def progress(done: int, total: int) -> None:
        if done % 50 == 0 or done == total:
            print(f"\r{done}/{total} frames", end="", file=sys.stderr, flush=True)

    data = collect(config, specs, args.frames_per_scene, args.seed, progress)
    print(file=sys.stderr)
    report = fit_rates(data)
    provenance = {
        "detector": args.detector,
        "weights": args.weights or "default",
        "score_threshold": args.threshold,
        "scenes": args.scenes,
        "frames": args.frames_per_scene * len(specs),
        "targets_seen": report.targets_seen,
        "targets_detected": report.targets_detected,
        "lookalikes": report.lookalikes,
        "true_scores": report.true_scores,
        "false_scores": report.false_scores,
        "kept_default": report.kept_default,
        "command": "python scripts/calibrate_evidence.py " + shlex.join(sys.argv[1:]),
    }
    Path(args.out).write_text(report.rates.to_json(provenance))
    print(dataclasses.asdict(report.rates))
    print({k: v for k, v in provenance.items() if k != "command"})


if __name__ == "__main__":
    main()
