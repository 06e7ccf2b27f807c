"""The documentation's results tables, made from the committed results files under ``results/``.

Every table in the docs that states results is written by this script from one ``results/NAME.jsonl``
(the lines ``conav eval`` wrote) and its ``results/NAME.meta.json`` (the command that made it, the
commit it ran on, and the default settings of that commit). With each table the script states the
command and the commit, and checks the lines' ``config_hash`` against the code as it is now: for every
line it rebuilds the settings (today's defaults plus the line's recorded ``settings``) and compares the
hash; where they differ it names the settings whose defaults changed since the file was made.

The MkDocs build expands ``<!-- results-table: NAME -->`` markers through ``scripts/mkdocs_hooks.py``;
``python scripts/results_tables.py NAME`` prints a table, ``--list`` the tables, and
``meta RESULTS --command "..."`` writes the meta file of a new results file (run it with the code that
made the file). The README is not built by MkDocs: its tables sit between ``<!-- results-table: NAME -->``
and ``<!-- /results-table -->``, and ``--write README.md`` re-makes them (``--check`` fails when one is
stale; the suite checks it).
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from results_specs import TABLES, TableSpec
from study_tables import headroom_table, ros_table

from conav.core.config import TeamConfig, apply_overrides
from conav.core.errors import InputError
from conav.eval.plot_data import DEFAULT_VARIANT, VARIANT_FIELD, variant_label
from conav.eval.results import is_error, read_results
from conav.eval.settings import effective_settings, settings_hash
from conav.eval.stats import paired_difference
from conav.eval.tables import summarize

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "results"


def _fmt(v: Any, digits: int = 3) -> str:
    return "–" if v is None else f"{v:.{digits}f}"


def _ci(v: Any) -> str:
    return "–" if not v else f"[{v[0]:.3f}, {v[1]:.3f}]"


def _failures(row: Mapping[str, Any]) -> str:
    f = row.get("failures") or {}
    return ", ".join(f"{k} {n}" for k, n in sorted(f.items(), key=lambda kv: (-kv[1], kv[0]))) or "–"


def planners_table(records: Sequence[Mapping[str, Any]]) -> str:
    """Table I as Markdown: one row per planner and team size, from ``summarize``."""
    head = (
        "| planner | robots | episodes | SR | SPL | DTG (m) | SR 95 % CI | SPL 95 % CI | SPL team | SPL min |"
    )
    head += " SoftSPL | failures |"
    lines = [head, "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in summarize(records):
        lines.append(
            f"| {r['planner']} | {r['robots']} | {r['episodes']} | {_fmt(r['sr'])} | {_fmt(r['spl'])} | "
            f"{_fmt(r['dtg'])} | {_ci(r['sr_ci'])} | {_ci(r['spl_ci'])} | {_fmt(r['spl_team'])} | "
            f"{_fmt(r.get('spl_min'))} | {_fmt(r['soft_spl'])} | {_failures(r)} |"
        )
    return "\n".join(lines)


def _scene_variant_label(record: Mapping[str, Any]) -> str:
    """The settings' label, with the scene's options (``procedural:3#furniture=textured``) after it: a
    scene option is a variant too."""
    label = variant_label(record)
    _, _, options = str(record.get("scene", "")).partition("#")
    if not options:
        return label
    return options if label == DEFAULT_VARIANT else f"{label}, {options}"


def variants_table(records: Sequence[Mapping[str, Any]], names: Mapping[str, str]) -> str:
    """One row per variant of the settings and planner (variants in the order of ``names``)."""
    tagged = [{**r, VARIANT_FIELD: _scene_variant_label(r)} for r in records]
    rows = summarize(tagged, by=("planner", "robots", VARIANT_FIELD))
    order = list(names)
    rows.sort(key=lambda r: order.index(r[VARIANT_FIELD]) if r[VARIANT_FIELD] in order else len(order))
    lines = [
        "| settings | planner | robots | episodes | SR | SPL | DTG (m) | SR 95 % CI | SPL 95 % CI "
        "| false stops | failures |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        v = r[VARIANT_FIELD]
        label = names.get(v, v)
        shown = f"{label} (`{v}`)" if label != v else f"`{v}`"
        false_stops = (r.get("failures") or {}).get("false_stop", 0) / max(int(r["episodes"]), 1)
        lines.append(
            f"| {shown} | {r['planner']} | {r['robots']} | {r['episodes']} | {_fmt(r['sr'])} | "
            f"{_fmt(r['spl'])} | {_fmt(r['dtg'])} | {_ci(r['sr_ci'])} | {_ci(r['spl_ci'])} | "
            f"{false_stops:.1%} | {_failures(r)} |"
        )
    return "\n".join(lines)


def _diff(d: Mapping[str, Any], metric: str) -> str:
    """``+0.012 [-0.003, +0.027]``: a paired difference of ``paired_difference`` with its interval."""
    low, high = d[f"{metric}_diff_ci"]
    return f"{d[f'{metric}_diff']:+.3f} [{low:+.3f}, {high:+.3f}]"


def variant_compare_table(
    records: Sequence[Mapping[str, Any]], names: Mapping[str, str], baseline: str
) -> str:
    """Per planner and team size, every variant against the variant ``baseline`` (a name of ``names``)
    on the episodes both ran: paired SR and SPL differences with 95 % intervals (``conav compare``)."""
    tagged = [
        {**r, "planner": names.get(variant_label(r), variant_label(r)), "_planner": r["planner"]}
        for r in records
        if not is_error(r)
    ]
    lines = [
        f"| planner | robots | settings − {baseline} | paired episodes | SR diff [95 % CI] "
        "| SPL diff [95 % CI] |",
        "|---|---|---|---|---|---|",
    ]
    for planner in dict.fromkeys(str(r["_planner"]) for r in tagged):
        mine = [r for r in tagged if r["_planner"] == planner]
        for robots in sorted({int(r["robots"]) for r in mine}):
            team = [r for r in mine if int(r["robots"]) == robots]
            shown = {str(r["planner"]) for r in team}
            if baseline not in shown:
                continue
            for name in names.values():
                if name == baseline or name not in shown:
                    continue
                d = paired_difference(team, name, baseline, robots)
                diffs = f"{_diff(d, 'sr')} | {_diff(d, 'spl')}"
                lines.append(f"| {planner} | {robots} | {name} | {d['episodes']} | {diffs} |")
    return "\n".join(lines)


def compare_table(records: Sequence[Mapping[str, Any]], baseline: str) -> str:
    """Every planner against ``baseline`` on the episodes both ran (``conav compare``), per team size:
    the paired SR and SPL differences with 95 % intervals, and the SPL difference as a share of the
    frontier oracle's own paired gain over the baseline (where the file has oracle runs)."""
    ok = [r for r in records if not is_error(r)]
    planners = list(dict.fromkeys(str(r["planner"]) for r in ok))
    teams = sorted({int(r["robots"]) for r in ok})
    lines = [
        f"| planner − {baseline} | robots | paired episodes | SR diff [95 % CI] | SPL diff [95 % CI] "
        "| SPL better / worse | share of the oracle's SPL gain |",
        "|---|---|---|---|---|---|---|",
    ]
    for robots in teams:
        team = [r for r in ok if int(r["robots"]) == robots]
        names = {str(r["planner"]) for r in team}
        if baseline not in names:
            continue
        gain = paired_difference(team, "oracle", baseline, robots)["spl_diff"] if "oracle" in names else None
        for name in planners:
            if name == baseline or name not in names:
                continue
            d = paired_difference(team, name, baseline, robots)
            share = f"{d['spl_diff'] / gain:+.0%}" if gain is not None and gain > 0 else "–"
            lines.append(
                f"| {name} | {robots} | {d['episodes']} | {_diff(d, 'sr')} | {_diff(d, 'spl')} | "
                f"{d['a_better']} / {d['b_better']} | {share} |"
            )
    return "\n".join(lines)


def _config_of(record: Mapping[str, Any]) -> TeamConfig:
    cfg = TeamConfig()
    cfg.planner.name = str(record.get("planner"))
    cfg.robots = int(record.get("robots", cfg.robots))
    cfg.seed = int(record.get("seed", cfg.seed))
    settings = record.get("settings") or {}
    apply_overrides(cfg, dict(settings), where="recorded settings")
    return cfg


def settings_check(records: Sequence[Mapping[str, Any]], meta: Mapping[str, Any]) -> str:
    """One sentence: whether every line's ``config_hash`` matches today's code (defaults plus the line's
    recorded settings), else which defaults changed since the file was made."""
    recs = [r for r in records if not is_error(r)]
    missing = sum(1 for r in recs if "config_hash" not in r)
    if missing == len(recs) and meta.get("defaults"):  # a study's file: compare the recorded defaults
        diffs = _changed_defaults(meta["defaults"], effective_settings(TeamConfig()))
        if not diffs:
            return "Settings check: the defaults recorded with the file match the current code's."
        return f"Settings check: defaults changed since the file was made: {'; '.join(diffs)}."
    if missing:
        return f"Settings check: {missing} line(s) record no `config_hash` (written by an older conav)."
    mismatched: list[Mapping[str, Any]] = []
    unknown: set[str] = set()
    for r in recs:
        try:
            cfg = _config_of(r)
        except InputError:
            unknown.update(str(k) for k in (r.get("settings") or {}))
            mismatched.append(r)
            continue
        if settings_hash(cfg) != r["config_hash"]:
            mismatched.append(r)
    if not mismatched:
        return (
            f"Settings check: the `config_hash` of all {len(recs)} lines matches the current code's defaults "
            "plus the settings named in the table."
        )
    then = meta.get("defaults") or {}
    cfg = TeamConfig()
    cfg.planner.name = str(mismatched[0].get("planner"))
    now = effective_settings(cfg)
    diffs = _changed_defaults(then, now)
    why = "; ".join(diffs) if diffs else "no default differs from the meta file's record"
    if unknown:
        why += f"; recorded settings this code does not know: {', '.join(sorted(unknown))}"
    return (
        f"Settings check: the `config_hash` of {len(mismatched)} of {len(recs)} lines differs from the "
        f"current code's; defaults changed since the file was made: {why}."
    )


_ABSENT = object()


def _changed_defaults(then: Mapping[str, Any], now: Mapping[str, Any], limit: int = 12) -> list[str]:
    """The defaults that differ between the meta file's record and today's code: changed values first,
    then fields added and removed since."""
    changed, added, removed = [], [], []
    for k in sorted(set(then) | set(now)):
        a, b = then.get(k, _ABSENT), now.get(k, _ABSENT)
        if a == b:
            continue
        if a is _ABSENT:
            added.append(f"`{k}` (new, default {json.dumps(b)})")
        elif b is _ABSENT:
            removed.append(f"`{k}` (removed; was {json.dumps(a)})")
        else:
            changed.append(f"`{k}` ({json.dumps(a)} then, {json.dumps(b)} now)")
    diffs = changed + added + removed
    if len(diffs) > limit:
        diffs = diffs[:limit] + [f"and {len(diffs) - limit} more"]
    return diffs


def load(name: str) -> tuple[TableSpec, list[tuple[str, list[dict[str, Any]], dict[str, Any]]]]:
    """The table's spec and, per results file, its name, lines and meta."""
    if name not in TABLES:
        raise InputError(f"unknown results table {name!r} (tables: {', '.join(TABLES)})")
    spec = TABLES[name]
    parts = []
    for file in spec.files:
        path = RESULTS / file
        meta_path = path.with_suffix(".meta.json")
        if not path.is_file() or not meta_path.is_file():
            raise InputError(f"results table {name!r}: {path} or {meta_path.name} is missing")
        parts.append((file, read_results(path), json.loads(meta_path.read_text())))
    return spec, parts


def table_body(spec: TableSpec, records: Sequence[Mapping[str, Any]]) -> str:
    if spec.planners:
        records = [r for r in records if r.get("planner") in spec.planners]
    if spec.kind == "headroom":  # decision files: the study analyses each file itself
        return headroom_table([RESULTS / f for f in spec.files], dict(spec.names))
    if spec.kind == "ros":
        return ros_table(records)
    if spec.kind == "planners":
        return planners_table(records)
    if spec.kind == "compare":
        return compare_table(records, spec.baseline)
    if spec.kind == "variant-compare":
        return variant_compare_table(records, dict(spec.names), spec.baseline)
    return variants_table(records, dict(spec.names))


def table_markdown(name: str, compact: bool = False) -> str:
    """The table ``name`` with its provenance (command and commit per file) and the settings check;
    ``compact``: one line per file (for the README)."""
    spec, parts = load(name)
    out: list[str] = []
    for file, records, meta in parts:
        commands = meta["command"] if isinstance(meta["command"], list) else [meta["command"]]
        if compact:
            made = "; ".join(f"`{c}`" for c in commands)
            out.append(
                f"Made from `results/{file}` (commit `{str(meta['commit'])[:10]}`) by {made}. "
                f"{settings_check(records, meta)}"
            )
            continue
        out += [
            f"Made from `results/{file}` (commit `{str(meta['commit'])[:10]}`, {meta.get('date', '')}) by:",
            "",
            "```",
            "\n".join(commands),
            "```",
            "",
            settings_check(records, meta),
            "",
        ]
    records = [r for _, recs, _ in parts for r in recs]
    body = table_body(spec, records)
    if compact:
        return "\n".join(["\n\n".join(out), "", body, ""])
    return "\n".join([*out, body, ""])


#: a generated block in a Markdown file that MkDocs does not build (the README): the marker, the
#: table as this script made it, and the closing marker; ``--write`` refreshes it, ``--check`` compares
_BLOCK = re.compile(r"^<!-- results-table: ([a-z0-9-]+) -->\n(.*?)^<!-- /results-table -->$", re.M | re.S)


def refresh_blocks(text: str) -> str:
    """``text`` with every generated block re-made from its results files."""

    def block(m: re.Match[str]) -> str:
        made = table_markdown(m.group(1), compact=True)
        return f"<!-- results-table: {m.group(1)} -->\n{made}<!-- /results-table -->"

    return _BLOCK.sub(block, text)


def write_meta(results: Path, commands: list[str]) -> Path:
    """``results/NAME.meta.json`` beside a results file: the commands, the commit of the code that ran,
    the date, and that code's default settings (for the settings check once defaults change)."""
    import conav

    src = Path(conav.__file__).resolve().parents[2]
    commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=src, capture_output=True, text=True, check=True)
    dirty = subprocess.run(
        ["git", "status", "--porcelain", "--untracked-files=no", "src"],
        cwd=src,
        capture_output=True,
        text=True,
    )
    if dirty.stdout.strip():
        raise InputError(f"{src}: the code has uncommitted changes; results must come from a commit")
    date = subprocess.run(
        ["git", "log", "-1", "--format=%cs"], cwd=src, capture_output=True, text=True, check=True
    ).stdout.strip()
    cfg = TeamConfig()
    cfg.planner.name = "greedy"
    meta = {
        "command": commands,
        "commit": commit.stdout.strip(),
        "date": date,
        "defaults": effective_settings(cfg),
    }
    out = results.with_suffix(".meta.json")
    out.write_text(json.dumps(meta, indent=1, sort_keys=True) + "\n")
    return out


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("name", nargs="?", help="table name (see --list), or 'meta'")
    parser.add_argument("results", nargs="?", help="with 'meta': the results file")
    parser.add_argument("--command", action="append", default=[], help="with 'meta': a command that made it")
    parser.add_argument("--list", action="store_true", help="list the tables")
    parser.add_argument("--write", nargs="+", metavar="MD", help="re-make the generated blocks of MD")
    parser.add_argument("--check", nargs="+", metavar="MD", help="exit 1 if a generated block is stale")
    args = parser.parse_args(argv)
    try:
        if args.write or args.check:
            stale = []
            for md in map(Path, args.write or args.check):
                text = md.read_text()
                new = refresh_blocks(text)
                if new != text:
                    stale.append(str(md))
                    if args.write:
                        md.write_text(new)
            verb = "rewrote" if args.write else "stale (run: python scripts/results_tables.py --write ...)"
            if stale:
                print(f"{verb}: {', '.join(stale)}")
            return 1 if stale and args.check else 0
        if args.list or not args.name:
            for name, spec in TABLES.items():
                print(f"{name}: results/{spec.file}")
            return 0
        if args.name == "meta":
            if not args.results or not args.command:
                raise InputError("meta RESULTS --command '...' (one --command per command)")
            print(f"wrote {write_meta(Path(args.results), args.command)}")
            return 0
        print(table_markdown(args.name))
    except InputError as e:
        print(f"results_tables: error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
