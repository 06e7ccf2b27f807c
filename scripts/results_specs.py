"""Which results tables the documentation shows, and from which committed files under ``results/``
(``results_tables.py`` makes them)."""

from __future__ import annotations

import dataclasses

from conav.eval.plot_data import DEFAULT_VARIANT


@dataclasses.dataclass(frozen=True)
class TableSpec:
    file: str  # under results/; ``a.jsonl+b.jsonl`` joins several files (each with its own meta)
    #: "planners" (Table I), "variants" (one row per variant and planner), "compare" (paired
    #: differences of each planner to ``baseline`` on shared episodes, with the share of the oracle's
    #: gain), "variant-compare" (per planner, each variant against the variant named ``baseline``),
    #: "headroom" (decision files of the headroom study; ``names`` maps file to family) or "ros"
    #: (ROS against conav run)
    kind: str
    #: variant label (plot_data.variant_label) -> the name the table shows
    names: tuple[tuple[str, str], ...] = ()
    baseline: str = "greedy"
    #: only these planners' lines (all when empty)
    planners: tuple[str, ...] = ()

    @property
    def files(self) -> tuple[str, ...]:
        return tuple(self.file.split("+"))


_VERIFY_NAMES = (
    (DEFAULT_VARIANT, "oracle, verification (default)"),
    ("verify.enabled=false", "oracle, no verification"),
    ("perception.profile=realistic", "realistic, verification"),
    ("perception.profile=realistic, verify.enabled=false", "realistic, no verification"),
)
_VERIFY_PLANNERS = ("greedy", "cost_utility", "semantic")
_VERIFY_LARGE = (
    "planners19_large150.jsonl+verify21_large150_oracle_off.jsonl+verify21_large150_realistic_on.jsonl"
)

_VERIFY_SMALL = "+".join(
    f"verify21_small150_{v}{p}.jsonl"
    for p in ("", "_cu_sem")
    for v in ("oracle_on", "oracle_off", "realistic_on")
)
_NANODET = "perception.name=nanodet, perception.score_threshold=0.3"
_NANODET_250 = f"max_steps=250, {_NANODET}"
_TABLE1_SMALL = "tableI_small_filter_off.jsonl+tableI_small_filter_on.jsonl"
_FILTER_NAMES = ((DEFAULT_VARIANT, "filter off (default)"), ("map.outlier_filter=true", "filter on"))

TABLES: dict[str, TableSpec] = {
    "procthor-planners": TableSpec("planners19_procthor150.jsonl", "planners"),
    "procthor-compare": TableSpec("planners19_procthor150.jsonl", "compare"),
    "large-planners": TableSpec("planners19_large150.jsonl", "planners"),
    "large-compare": TableSpec("planners19_large150.jsonl", "compare"),
    "verify-small": TableSpec(_VERIFY_SMALL, "variants", _VERIFY_NAMES),
    "verify-small-compare": TableSpec(
        _VERIFY_SMALL, "variant-compare", _VERIFY_NAMES, "oracle, no verification"
    ),
    "plan-planners": TableSpec("planners19_plan.jsonl", "planners"),
    "plan-compare": TableSpec("planners19_plan.jsonl", "compare"),
    "verify-large": TableSpec(_VERIFY_LARGE, "variants", _VERIFY_NAMES, planners=_VERIFY_PLANNERS),
    "verify-large-compare": TableSpec(
        _VERIFY_LARGE, "variant-compare", _VERIFY_NAMES, "oracle, no verification", _VERIFY_PLANNERS
    ),
    "small-quick": TableSpec("small_quick.jsonl", "planners"),
    "small-table1": TableSpec("tableI_small_filter_off.jsonl", "planners"),
    "small-table1-filter": TableSpec(_TABLE1_SMALL, "variant-compare", _FILTER_NAMES, "filter off (default)"),
    "headroom": TableSpec(
        "+".join(f"headroom_{f}.jsonl" for f in ("procthor", "plan", "procedural", "procedural-large")),
        "headroom",
        (
            ("headroom_procthor.jsonl", "procthor:300-311 ×2"),
            ("headroom_plan.jsonl", "plan: rtb-data house ×12"),
            ("headroom_procedural.jsonl", "procedural:300-307 ×2"),
            ("headroom_procedural-large.jsonl", "procedural-large:300-307 ×2"),
        ),
    ),
    "ros-vs-run": TableSpec("ros_vs_run.jsonl", "ros"),
    "ifc-planners": TableSpec("ifc21_fzk.jsonl", "planners"),
    "ifc-compare": TableSpec("ifc21_fzk.jsonl", "compare"),
    "furn-nanodet": TableSpec(
        "furn21_nanodet_textured.jsonl+furn21_nanodet_primitive.jsonl",
        "variants",
        (
            (f"{_NANODET_250}, furniture=textured", "NanoDet, textured furniture"),
            (_NANODET_250, "NanoDet, primitive furniture"),
        ),
    ),
    "furn-nanodet15": TableSpec(
        "furn21_oracle_textured15.jsonl+furn21_nanodet_textured15.jsonl",
        "variants",
        (
            ("furniture=textured", "oracle, textured furniture"),
            (f"{_NANODET}, furniture=textured", "NanoDet, textured furniture"),
        ),
    ),
    "small-noise": TableSpec(
        "+".join(f"small_noise_{v}.jsonl" for v in ("none", "depth", "actuation", "odometry", "realistic")),
        "variants",
        (
            ("map.outlier_filter=true", "none"),
            ("map.outlier_filter=true, noise.depth.model=realsense, noise.preset=custom", "depth only"),
            ("map.outlier_filter=true, noise.actuation.model=locobot, noise.preset=custom", "actuation only"),
            ("map.outlier_filter=true, noise.localisation.mode=odometry, noise.preset=custom", "odometry"),
            (
                "map.outlier_filter=true, noise.actuation.model=locobot, noise.colour.enabled=true, "
                "noise.depth.model=realsense, noise.localisation.mode=lidar, noise.preset=realistic",
                "everything (--noise realistic)",
            ),
        ),
    ),
}
