"""The offline semantic planner: relatedness (prior table, optional embeddings), evidence, assignment."""

from __future__ import annotations

import numpy as np
import pytest

import conav.planning.semantic as semantic
from conav.core.config import TeamConfig
from conav.core.errors import InputError
from conav.planning.registry import PLANNERS, load_planners, planner_names
from conav.planning.semantic import (
    EmbeddingRelatedness,
    PriorRelatedness,
    SemanticPlanner,
    embedding_available,
    frontier_evidence,
    make_relatedness,
    prior_relatedness,
)
from vlm_scenes import make_context, place_object


def planner(robots: int = 1, source: str = "prior", **options: float) -> SemanticPlanner:
    cfg = TeamConfig(robots=robots)
    cfg.planner.options = {"semantic_relatedness": source, **options}
    p = SemanticPlanner(cfg)
    p.reset(robots, np.random.default_rng(0))
    return p


def test_prior_table() -> None:
    assert prior_relatedness("bed", "bed") == 1.0
    assert prior_relatedness("bed", "nightstand") == prior_relatedness("nightstand", "bed") == 0.9
    assert prior_relatedness("toilet", "sink") > 0.8 and prior_relatedness("toilet", "bathtub") > 0.8
    assert prior_relatedness("sofa", "tv_monitor") > 0.7 and prior_relatedness("tv_monitor", "sofa") > 0.7
    assert prior_relatedness("chair", "table") > 0.8 and prior_relatedness("chair", "desk") > 0.8
    # names are matched loosely: case, underscores, multi-word names containing a known word
    assert prior_relatedness("Chair", "coffee_table") == pytest.approx(0.8 * 0.9)
    assert prior_relatedness("toilet", "chair") == semantic.DEFAULT_RELATEDNESS
    assert prior_relatedness("plant", "toilet") == semantic.PLANT_DEFAULT_RELATEDNESS
    rel = PriorRelatedness()("sofa", ["tv_monitor", "toilet"])
    assert rel[0] > rel[1]


def test_evidence_grows_with_related_objects_near_a_frontier() -> None:
    ctx = make_context(1, 3, target="toilet")
    rel = PriorRelatedness()
    before, _ = frontier_evidence(ctx.map, ctx.frontiers, "toilet", rel, 2.0)
    place_object(ctx.map, "sink", 0.0, 2.3)  # next to frontier 1 (north doorway, y = 2.95)
    after, seen = frontier_evidence(ctx.map, ctx.frontiers, "toilet", rel, 2.0)
    assert after[1] > 0.5 and after[1] > before[1]
    assert after[0] == before[0] and after[2] == before[2]  # east/west frontiers are far from the sink
    assert "sink" in seen[1] and seen[1]["sink"] < 1.0
    # beyond the radius it does not count
    far, _ = frontier_evidence(ctx.map, ctx.frontiers, "toilet", rel, 0.1)
    assert far[1] == 0.0


def test_semantics_change_the_choice() -> None:
    ctx = make_context(1, 3, target="toilet")
    cu = PLANNERS.get("cost_utility")(TeamConfig(robots=1))
    cu.reset(1, np.random.default_rng(0))
    plain = cu.assign(ctx).goals[0].frontier_id
    assert plain == 2  # the large west opening, close to the robot
    other = next(f for f in ctx.frontiers if f.id == 1)  # the north doorway
    place_object(ctx.map, "sink", 0.0, 2.4)
    place_object(ctx.map, "sink", 0.7, 2.4)
    out = planner(1).assign(ctx)
    assert out.goals[0].frontier_id == other.id
    assert out.info["planner"] == "semantic" and out.info["relatedness"] == "prior"
    assert out.info["semantic_evidence"][f"frontier_{other.id}"] > 0.5
    # with no semantic weight it is cost-utility again
    assert planner(1, semantic_weight=0.0).assign(ctx).goals[0].frontier_id == plain


@pytest.mark.parametrize("n", [1, 2, 3])
def test_distinct_frontiers_for_the_team(n: int) -> None:
    ctx = make_context(n, 4, target="bed")
    out = planner(n).assign(ctx)
    ids = [g.frontier_id for g in out.goals]
    assert len(ids) == n and len(set(ids)) == n


def test_no_frontiers_gives_sampled_goals() -> None:
    ctx = make_context(2, 0)
    out = planner(2).assign(ctx)
    assert len(out.goals) == 2 and all(g.kind in ("sample", "hold") for g in out.goals)
    assert out.info["fallback"] == "no_frontiers"


def test_sources_and_registry(monkeypatch: pytest.MonkeyPatch) -> None:
    assert "semantic" in planner_names()
    load_planners()
    cfg = TeamConfig()
    cfg.planner.options = {"semantic_relatedness": "prior"}
    assert isinstance(PLANNERS.get("semantic")(cfg), SemanticPlanner)
    with pytest.raises(InputError, match="semantic_relatedness"):
        make_relatedness("wordnet")
    with pytest.raises(InputError, match="semantic_radius_m"):
        planner(1, semantic_radius_m=0.0)
    # without the extra, "auto" uses the prior table and "embedding" is a clear error
    monkeypatch.setattr(semantic, "embedding_available", lambda: False)
    assert make_relatedness("auto").name == "prior"
    with pytest.raises(InputError, match="semantic extra"):
        make_relatedness("embedding")


@pytest.mark.skipif(
    not embedding_available(), reason="the semantic extra (sentence embeddings) is not installed"
)
def test_embedding_relatedness_offline(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    rel = EmbeddingRelatedness()
    bed = rel("bed", ["bed", "nightstand", "toilet", "sink"])
    assert bed[0] == 1.0 and bed[1] > bed[2]
    toilet = rel("toilet", ["sink", "chair"])
    assert toilet[0] > toilet[1]
    assert ((bed >= 0.0) & (bed <= 1.0)).all()
    ctx = make_context(2, 3, target="bed")
    out = planner(2, source="embedding").assign(ctx)
    assert out.info["relatedness"] == "embedding" and len(out.goals) == 2


@pytest.mark.skipif(
    not embedding_available(), reason="the semantic extra (sentence embeddings) is not installed"
)
def test_auto_relatedness_keeps_the_table_and_embeds_only_what_it_does_not_know(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Word similarity puts "bed" near "toilet"; where things stand does not: with the extra, "auto"
    answers known pairs from the table and only open-vocabulary ones from the embeddings."""
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    auto = make_relatedness("auto")
    assert auto.name == "prior+embedding"
    words = EmbeddingRelatedness()
    assert float(words("toilet", ["bed"])[0]) > 2 * semantic.DEFAULT_RELATEDNESS  # the embedding's view
    known = auto("toilet", ["bed", "sink", "chair"])
    assert known.tolist() == [prior_relatedness("toilet", n) for n in ("bed", "sink", "chair")]
    novel = auto("microwave", ["stove", "bathtub towel rail"])
    assert novel.tolist() == pytest.approx(words("microwave", ["stove", "bathtub towel rail"]).tolist())
