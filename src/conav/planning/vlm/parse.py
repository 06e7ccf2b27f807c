"""Strict parsing of a VLM's frontier assignment reply.

The reply should be ``{"robot_0": "frontier_2", ..., "reason": "..."}``; models also wrap it in prose or
code fences, write ``"2"`` or ``2`` for ``"frontier_2"``, or spell keys ``"Robot 0"``. Those are accepted.
What is rejected: no JSON, malformed JSON, a robot missing or named twice, a robot that is not on the
team, a frontier id that was not offered, and two robots on one frontier while there are enough
frontiers for all. Error messages are written to be quoted back to the model in a repair request.
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

_FENCE = re.compile(r"```(?:json|JSON)?\s*(.*?)```", re.DOTALL)
_ROBOT_KEY = re.compile(r"^\s*(?:robot|r)[\s_\-]*(\d+)\s*$", re.IGNORECASE)
_FRONTIER_VALUE = re.compile(r"^\s*(?:frontier|f)?[\s_\-#]*(\d+)\s*$", re.IGNORECASE)
_NESTED_KEYS = ("assignment", "assignments", "robots", "allocation")


class ReplyError(ValueError):
    """A reply that cannot be used; ``str(err)`` says exactly why (for logs and repair requests)."""


@dataclass(frozen=True)
class ParsedReply:
    """A validated reply: the frontier id of every robot (index = robot id) and the model's reason."""

    frontiers: tuple[int, ...]
    reason: str

    def as_dict(self) -> dict[str, str]:
        return {f"robot_{i}": f"frontier_{f}" for i, f in enumerate(self.frontiers)}


class _DuplicateKeyError(ValueError):
    pass


def _pairs_no_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    seen: dict[str, Any] = {}
    for key, value in pairs:
        if key in seen:
            raise _DuplicateKeyError(f"the key {key!r} appears more than once")
        seen[key] = value
    return seen


def _loads(text: str) -> Any:
    return json.loads(text, object_pairs_hook=_pairs_no_duplicates)


def _first_object(text: str) -> tuple[dict[str, Any] | None, str | None]:
    """The first JSON object embedded in ``text`` (prose around it is ignored) and the first decode error."""
    decoder = json.JSONDecoder(object_pairs_hook=_pairs_no_duplicates)
    first_error: str | None = None
    start = text.find("{")
    while start != -1:
        try:
            obj, _ = decoder.raw_decode(text, start)
        except _DuplicateKeyError as exc:
            return None, str(exc)
        except json.JSONDecodeError as exc:
            if first_error is None:
                first_error = f"malformed JSON: {exc.msg} at character {exc.pos - start} of the object"
        else:
            if isinstance(obj, dict):
                return obj, None
        start = text.find("{", start + 1)
    return None, first_error


def extract_json(text: str | None) -> dict[str, Any]:
    """The JSON object in a reply: the whole text, a fenced block, or the first object inside prose."""
    if text is None or not text.strip():
        raise ReplyError("the reply is empty; it must be a JSON object")
    stripped = text.strip()
    candidates = [stripped] + [m.group(1).strip() for m in _FENCE.finditer(text)]
    for cand in candidates:
        try:
            obj = _loads(cand)
        except _DuplicateKeyError as exc:
            raise ReplyError(f"malformed reply: {exc}") from None
        except json.JSONDecodeError:
            continue
        if isinstance(obj, dict):
            return obj
    for cand in candidates[1:] + [stripped]:
        obj, error = _first_object(cand)
        if obj is not None:
            return obj
        if error is not None:
            raise ReplyError(error)
    raise ReplyError("no JSON object found in the reply; reply with only the JSON object")


def _frontier_id(value: Any) -> int | None:
    if isinstance(value, bool):
        return None
    if isinstance(value, int):
        return value if value >= 0 else None
    if isinstance(value, float) and value.is_integer() and value >= 0:
        return int(value)
    if isinstance(value, str):
        m = _FRONTIER_VALUE.match(value)
        if m:
            return int(m.group(1))
    return None


def _names(ids: Iterable[int]) -> str:
    return ", ".join(f"frontier_{i}" for i in sorted(ids))


def validate(obj: dict[str, Any], num_robots: int, frontier_ids: Sequence[int]) -> ParsedReply:
    """Check a decoded reply against the team and the frontiers offered; raises ReplyError."""
    if num_robots < 1:
        raise ValueError("num_robots must be at least 1")
    offered = set(int(f) for f in frontier_ids)
    if not offered:
        raise ValueError("no frontiers were offered")
    body = obj
    if not any(_ROBOT_KEY.match(k) for k in obj):
        for key in _NESTED_KEYS:
            inner = obj.get(key)
            if isinstance(inner, dict) and any(_ROBOT_KEY.match(k) for k in inner):
                body = inner
                break
    errors: list[str] = []
    chosen: dict[int, int] = {}
    team = f"robot_0..robot_{num_robots - 1}" if num_robots > 1 else "robot_0"
    for key, value in body.items():
        m = _ROBOT_KEY.match(key)
        if not m:
            continue
        robot = int(m.group(1))
        if robot >= num_robots:
            errors.append(f"{key!r} is not a robot of this team (the robots are {team})")
            continue
        if robot in chosen:
            errors.append(f"robot_{robot} is assigned more than once")
            continue
        fid = _frontier_id(value)
        if fid is None:
            errors.append(
                f'robot_{robot}: {json.dumps(value)} is not a frontier id (write it as "frontier_<id>")'
            )
            chosen[robot] = -1
            continue
        if fid not in offered:
            errors.append(f"robot_{robot}: frontier_{fid} does not exist (choose from {_names(offered)})")
            chosen[robot] = -1
            continue
        chosen[robot] = fid
    missing = [r for r in range(num_robots) if r not in chosen]
    if missing:
        names = ", ".join(f"robot_{r}" for r in missing)
        errors.append(f"missing {names}: every robot ({team}) needs exactly one frontier")
    if len(offered) >= num_robots:
        by_frontier: dict[int, list[int]] = {}
        for robot, fid in sorted(chosen.items()):
            if fid >= 0:
                by_frontier.setdefault(fid, []).append(robot)
        for fid, robots in sorted(by_frontier.items()):
            if len(robots) > 1:
                who = " and ".join(f"robot_{r}" for r in robots)
                errors.append(
                    f"{who} all got frontier_{fid}; with {len(offered)} frontiers for {num_robots} robots "
                    "every robot needs a different frontier"
                )
    if errors:
        raise ReplyError("; ".join(errors))
    reason = body.get("reason", obj.get("reason", ""))
    if not isinstance(reason, str):
        reason = json.dumps(reason)
    return ParsedReply(tuple(chosen[r] for r in range(num_robots)), reason.strip())


def parse_reply(text: str | None, num_robots: int, frontier_ids: Sequence[int]) -> ParsedReply:
    """Extract and validate a reply; raises ReplyError with a message fit for a repair request."""
    return validate(extract_json(text), num_robots, frontier_ids)
