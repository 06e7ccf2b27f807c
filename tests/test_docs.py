"""The documentation: a short README, no first-person sentences, a site whose nav and pages agree, a
configuration reference generated from the code, and results tables checked against the code."""

from __future__ import annotations

import dataclasses
import json
import re
import sys
from pathlib import Path
from typing import Any

import pytest

from conav.core.config import TeamConfig
from conav.eval.settings import effective_settings, non_default_settings, settings_hash

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))

import config_docs  # noqa: E402
import mkdocs_hooks  # noqa: E402
import results_tables  # noqa: E402

DOCS = ROOT / "docs"
#: first-person words; "I" only as a word of its own that is not a name (Table I, episode I, 0.3·I, I/O)
_FIRST_PERSON = re.compile(r"\b(we|We|our|Our|ours|us|my|My|me)\b|(?<![\w·.-])I(?![\w/])(?<!Table I)")


def _markdown_files() -> list[Path]:
    return [ROOT / "README.md", *sorted(DOCS.rglob("*.md"))]


def _prose(text: str) -> str:
    """Text outside code blocks and inline code."""
    text = re.sub(r"```.*?```", "", text, flags=re.S)
    return re.sub(r"`[^`]*`", "", text)


def test_readme_is_a_short_front_page() -> None:
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 250
    assert "```\nmake demo\nmake test\n```" in text
    for command in (
        "conav run",
        "conav eval",
        "conav compare",
        "conav plot",
        "conav ros team",
        "conav replay",
    ):
        assert command in text
    for planner in ("greedy", "cost_utility", "random", "hungarian", "nearest", "semantic", "vlm", "oracle"):
        assert f"`{planner}`" in text


def test_no_first_person_sentences_in_the_docs() -> None:
    found = []
    for path in _markdown_files():
        for line in _prose(path.read_text()).splitlines():
            if _FIRST_PERSON.search(line):
                found.append(f"{path.relative_to(ROOT)}: {line.strip()}")
    assert not found, found


def test_first_person_check_catches_what_it_looks_for() -> None:
    assert _FIRST_PERSON.search("Here I have not traced this run.")
    assert _FIRST_PERSON.search("we measured it")
    assert not _FIRST_PERSON.search("Table II and the I/O, with variance 0.3·I")


def test_every_page_is_in_the_nav_and_every_nav_entry_exists(tmp_path: Path) -> None:
    yaml = pytest.importorskip("yaml")
    nav = yaml.safe_load((ROOT / "mkdocs.yml").read_text())["nav"]
    expanded = mkdocs_hooks.expand_nav(nav, DOCS)
    listed = set(mkdocs_hooks.nav_files(expanded))
    pages = {p.relative_to(DOCS).as_posix() for p in DOCS.rglob("*.md")}
    assert pages <= listed
    assert listed - pages <= set(config_docs.pages()), "nav entries without a page"
    assert set(config_docs.pages()) <= listed
    # a page mkdocs.yml does not list yet still reaches the site, under its own title
    (tmp_path / "index.md").write_text("# Home\n")
    (tmp_path / "new-topic.md").write_text("intro\n# A new topic\n")
    more = mkdocs_hooks.expand_nav([{"Home": "index.md"}], tmp_path)[-1]
    assert more == {mkdocs_hooks.MORE_NAV: [{"A new topic": "new-topic.md"}]}


def test_config_reference_lists_every_field_from_the_code() -> None:
    pages = config_docs.pages()
    secs = config_docs.sections()
    names = {s.name for s in secs}
    assert {"team", "sensor", "robot", "map", "frontier", "local", "planner", "perception", "vlm"} <= names
    assert {"noise.depth", "noise.colour", "noise.actuation", "noise.localisation"} <= names

    def walk(obj: Any, prefix: str) -> list[tuple[str, Any]]:
        out = []
        for f in dataclasses.fields(obj):
            v = getattr(obj, f.name)
            out += (
                walk(v, f"{prefix}{f.name}.") if dataclasses.is_dataclass(v) else [(f"{prefix}{f.name}", v)]
            )
        return out

    documented = {f.path: f for s in secs for f in s.fields}
    fields = walk(TeamConfig(), "")
    assert set(documented) == {p for p, _ in fields}
    for path, _ in fields:
        assert f"| `{path}` |" in "".join(pages.values())
        assert documented[path].meaning, f"{path} has no meaning"
    by = documented
    assert (by["map.resolution"].type, by["map.resolution"].default) == ("float", "0.05")
    assert by["map.resolution"].allowed == "(0, 1]; less than `map.size_m`"
    assert by["sensor.hfov_deg"].allowed == "(0, 180)"
    assert by["vlm.image_mode"].allowed == "one of `per_frontier`, `composite`, `none`"
    assert "`realistic`" in by["noise.preset"].allowed  # choices from field metadata
    assert by["map.pixel_stride"].meaning.startswith("back-project every n-th pixel")  # a #: comment
    assert by["map.obstacle_max_height"].meaning == "see `map.obstacle_min_height` above"
    assert by["robots"].meaning  # no comment in the source: the generator's own text
    assert by["perception.label_map"].default == "{}"


def _record(cfg: TeamConfig, **extra: Any) -> dict[str, Any]:
    return {
        "scene": "procedural:100",
        "episode_id": "0",
        "category": "chair",
        "planner": cfg.planner.name,
        "robots": cfg.robots,
        "seed": cfg.seed,
        "config_hash": settings_hash(cfg),
        "settings": non_default_settings(cfg),
        "success": 1,
        "spl": 0.5,
        "spl_team": 0.3,
        "spl_compat": 0.5,
        "spl_min": 0.6,
        "soft_spl": 0.5,
        "dtg": 0.05,
        "d0": 3.0,
        "valid": True,
        "failure": None,
        **extra,
    }


def test_settings_check_matches_the_code_or_names_what_changed() -> None:
    cfg = TeamConfig()
    cfg.planner.name = "greedy"
    other = TeamConfig()
    other.planner.name = "greedy"
    other.map.outlier_filter = True
    meta = {"defaults": effective_settings(cfg)}
    ok = results_tables.settings_check([_record(cfg), _record(other)], meta)
    assert "matches the current code's defaults" in ok and "all 2 lines" in ok

    # a file made when local.lookahead defaulted to 0.75: its hash and its meta record that default
    then = TeamConfig()
    then.planner.name = "greedy"
    then.local.lookahead = 0.75
    old = _record(then, settings={})
    old_meta = {"defaults": effective_settings(then)}
    text = results_tables.settings_check([old], old_meta)
    assert "differs from the current code's" in text
    assert "`local.lookahead` (0.75 then, 0.5 now)" in text
    del old_meta["defaults"]["map.fit_scene"]
    assert "`map.fit_scene` (new, default true)" in results_tables.settings_check([old], old_meta)

    bare = {"planner": "greedy", "robots": 2}
    assert "no `config_hash`" in results_tables.settings_check([bare, _record(cfg)], meta)
    # a study's file (decisions, no hash per line): the defaults recorded in its meta are compared
    assert "defaults recorded with the file match" in results_tables.settings_check([bare], meta)
    assert "`local.lookahead` (0.75 then, 0.5 now)" in results_tables.settings_check([bare], old_meta)


def test_results_tables_are_made_from_their_files(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    cfg = TeamConfig()
    cfg.planner.name = "greedy"
    real = TeamConfig()
    real.planner.name = "greedy"
    real.perception.profile = "realistic"
    lines = [
        _record(cfg),
        _record(cfg, episode_id="1", success=0, spl=0.0, failure="false_stop"),
        _record(real),
    ]
    textured = _record(cfg, episode_id="2")
    textured["scene"] = "procedural:0#furniture=textured"
    lines.append(textured)
    (tmp_path / "small_perception.jsonl").write_text("".join(json.dumps(r) + "\n" for r in lines))
    meta = {"command": ["conav eval ..."], "commit": "0123456789abcdef", "date": "2026-12-18"}
    meta["defaults"] = effective_settings(cfg)
    (tmp_path / "small_perception.meta.json").write_text(json.dumps(meta))
    monkeypatch.setattr(results_tables, "RESULTS", tmp_path)
    names = (
        (results_tables.DEFAULT_VARIANT, "oracle"),
        ("perception.profile=realistic", "realistic"),
        ("furniture=textured", "textured"),
    )
    tables = {
        "t-perception": results_tables.TableSpec("small_perception.jsonl", "variants", names),
        "t-missing": results_tables.TableSpec("small_perception.jsonl+absent.jsonl", "variants", names),
    }
    monkeypatch.setattr(results_tables, "TABLES", tables)
    text = results_tables.table_markdown("t-perception")
    assert "`results/small_perception.jsonl` (commit `0123456789`" in text
    assert "conav eval ..." in text and "matches the current code's defaults" in text
    rows = [ln for ln in text.splitlines() if ln.startswith("| ") and "planner" not in ln]
    assert rows[0].startswith("| oracle (`defaults`) | greedy | 2 | 2 | 0.500 | 0.250 |")
    assert "false_stop 1" in rows[0]
    assert rows[1].startswith("| realistic (`perception.profile=realistic`) | greedy | 2 | 1 | 1.000 |")
    assert rows[2].startswith("| textured (`furniture=textured`) | greedy | 2 | 1 |")  # a scene option
    with pytest.raises(results_tables.InputError, match="missing"):
        results_tables.table_markdown("t-missing")


@pytest.mark.parametrize("name", sorted(results_tables.TABLES))
def test_committed_results_tables_build_and_match_the_code(name: str) -> None:
    spec = results_tables.TABLES[name]
    missing = [f for f in spec.files if not (results_tables.RESULTS / f).is_file()]
    assert not missing, f"table {name}: results/{', '.join(missing)} not committed"
    text = results_tables.table_markdown(name)
    assert "Settings check:" in text
    marker = f"<!-- results-table: {name} -->"
    pages = [*DOCS.rglob("*.md"), DOCS.parent / "README.md"]
    assert any(marker in p.read_text() for p in pages), f"no page shows {name}"


def test_readme_results_blocks_are_made_by_the_script() -> None:
    readme = DOCS.parent / "README.md"
    text = readme.read_text()
    assert results_tables.refresh_blocks(text) == text, (
        "README.md: a results table is stale; run python scripts/results_tables.py --write README.md"
    )


def test_compare_table_pairs_episodes_and_states_the_oracle_share(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    cfg = TeamConfig()
    lines = []
    for i, (g, s, o) in enumerate([(0.5, 0.7, 0.9), (0.4, 0.4, 0.6), (0.6, 0.8, 0.8)]):
        for planner, spl in (("greedy", g), ("semantic", s), ("oracle", o)):
            cfg.planner.name = planner
            lines.append(_record(cfg, episode_id=str(i), spl=spl))
    cfg.planner.name = "semantic"
    lines.append(_record(cfg, episode_id="9", spl=1.0))  # no greedy run of episode 9: not paired
    (tmp_path / "c.jsonl").write_text("".join(json.dumps(r) + "\n" for r in lines))
    meta = {"command": ["conav eval ..."], "commit": "0123456789abcdef", "date": "2026-12-18"}
    (tmp_path / "c.meta.json").write_text(json.dumps(meta))
    monkeypatch.setattr(results_tables, "RESULTS", tmp_path)
    monkeypatch.setitem(results_tables.TABLES, "c", results_tables.TableSpec("c.jsonl", "compare"))
    text = results_tables.table_markdown("c")
    rows = {ln.split(" | ")[0]: ln for ln in text.splitlines() if ln.startswith("| ")}
    # semantic: +0.2, 0, +0.2 over greedy on the 3 shared episodes (mean +0.133); oracle gain +0.267
    assert rows["| semantic"].startswith("| semantic | 2 | 3 | +0.000 ")
    assert "| +0.133 [" in rows["| semantic"] and "| 2 / 0 | +50% |" in rows["| semantic"]
    assert "| +100% |" in rows["| oracle"]

    page = "x\n<!-- results-table: c -->\nold\n<!-- /results-table -->\ny\n"
    made = results_tables.refresh_blocks(page)
    assert made.startswith("x\n<!-- results-table: c -->\nMade from `results/c.jsonl`") and made.endswith(
        "<!-- /results-table -->\ny\n"
    )
    assert results_tables.refresh_blocks(made) == made


def test_variant_compare_table_pairs_each_variant_with_the_baseline_variant(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    on, off = TeamConfig(), TeamConfig()
    on.planner.name = off.planner.name = "greedy"
    off.verify.enabled = False
    lines = [
        _record(on, episode_id="0", spl=0.6),
        _record(on, episode_id="1", success=0, spl=0.0, failure="target_rejected"),
        _record(off, episode_id="0", spl=0.5),
        _record(off, episode_id="1", success=0, spl=0.0, failure="false_stop"),
        _record(off, episode_id="2", spl=0.9),  # no verified run of episode 2: not paired
    ]
    (tmp_path / "v.jsonl").write_text("".join(json.dumps(r) + "\n" for r in lines))
    meta = {"command": ["conav eval ..."], "commit": "0123456789abcdef", "date": "2026-12-18"}
    (tmp_path / "v.meta.json").write_text(json.dumps(meta))
    monkeypatch.setattr(results_tables, "RESULTS", tmp_path)
    names = (("defaults", "verified"), ("verify.enabled=false", "unverified"))
    spec = results_tables.TableSpec("v.jsonl", "variant-compare", names, "unverified")
    monkeypatch.setitem(results_tables.TABLES, "v", spec)
    rows = [ln for ln in results_tables.table_markdown("v").splitlines() if ln.startswith("| greedy")]
    assert rows == ["| greedy | 2 | verified | 2 | +0.000 [+0.000, +0.000] | +0.050 [+0.000, +0.100] |"]
    monkeypatch.setitem(results_tables.TABLES, "v", results_tables.TableSpec("v.jsonl", "variants", names))
    text = results_tables.table_markdown("v")
    assert "| unverified (`verify.enabled=false`) | greedy | 2 | 3 |" in text
    assert "| 33.3% | false_stop 1 |" in text
