"""Strict parsing of VLM replies: formats accepted, faults rejected with precise messages."""

from __future__ import annotations

import pytest

from conav.planning.vlm.parse import ReplyError, extract_json, parse_reply


@pytest.mark.parametrize(
    "text",
    [
        '{"robot_0": "frontier_2", "robot_1": "frontier_0", "reason": "spread out"}',
        'Sure! My plan:\n{"robot_0": "frontier_2", "robot_1": "frontier_0", "reason": "x"}\nGood luck.',
        '```json\n{"robot_0": "frontier_2", "robot_1": "frontier_0", "reason": "x"}\n```',
        '```\n{"robot_0": "2", "robot_1": 0}\n```',
        '{"Robot 0": "Frontier 2", "robot_1": "frontier_0"}',
        '{"assignment": {"robot_0": 2, "robot_1": "0"}, "reason": "nested"}',
        '\n\n{"robot_0": "frontier_2",\n "robot_1": "frontier_0",\n "reason": "newlines"}\n',
    ],
)
def test_accepted_formats(text: str) -> None:
    parsed = parse_reply(text, 2, [0, 1, 2])
    assert parsed.frontiers == (2, 0)
    assert parsed.as_dict() == {"robot_0": "frontier_2", "robot_1": "frontier_0"}


def test_reason_kept_and_optional() -> None:
    assert parse_reply('{"robot_0": 1, "reason": " near "}', 1, [0, 1]).reason == "near"
    assert parse_reply('{"robot_0": 1}', 1, [0, 1]).reason == ""


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("", "empty"),
        ("I think robot 0 should go north.", "no JSON object"),
        ('{"robot_0": "frontier_2", "robot_1": }', "malformed JSON"),
        ('{"robot_0": "frontier_2"', "malformed JSON"),
        ('{"robot_0": "frontier_2", "robot_0": "frontier_1", "robot_1": "frontier_0"}', "more than once"),
    ],
)
def test_extraction_errors(text: str, fragment: str) -> None:
    with pytest.raises(ReplyError, match=fragment):
        parse_reply(text, 2, [0, 1, 2])


def test_missing_robot_is_named() -> None:
    with pytest.raises(ReplyError) as err:
        parse_reply('{"robot_0": "frontier_1", "reason": "x"}', 3, [0, 1, 2, 3])
    assert "missing robot_1, robot_2" in str(err.value)


def test_unknown_frontier_lists_choices() -> None:
    with pytest.raises(ReplyError) as err:
        parse_reply('{"robot_0": "frontier_9", "robot_1": "frontier_0"}', 2, [0, 3, 5])
    msg = str(err.value)
    assert "robot_0: frontier_9 does not exist" in msg
    assert "frontier_0, frontier_3, frontier_5" in msg


def test_robot_not_on_team() -> None:
    with pytest.raises(ReplyError, match="'robot_2' is not a robot of this team"):
        parse_reply('{"robot_0": 0, "robot_1": 1, "robot_2": 2}', 2, [0, 1, 2])


def test_duplicate_frontier_rejected_when_enough() -> None:
    with pytest.raises(ReplyError, match="robot_0 and robot_1 all got frontier_1"):
        parse_reply('{"robot_0": "frontier_1", "robot_1": "frontier_1"}', 2, [0, 1])


def test_sharing_allowed_when_fewer_frontiers_than_robots() -> None:
    parsed = parse_reply('{"robot_0": "frontier_1", "robot_1": "frontier_1", "robot_2": 4}', 3, [1, 4])
    assert parsed.frontiers == (1, 1, 4)


@pytest.mark.parametrize("value", ['"left"', "-1", "true", "null", "1.5", '"frontier_"'])
def test_bad_values(value: str) -> None:
    with pytest.raises(ReplyError, match="is not a frontier id"):
        parse_reply(f'{{"robot_0": {value}}}', 1, [0, 1])


def test_all_errors_reported_together() -> None:
    with pytest.raises(ReplyError) as err:
        parse_reply('{"robot_0": "frontier_7"}', 2, [0, 1])
    msg = str(err.value)
    assert "frontier_7 does not exist" in msg and "missing robot_1" in msg


def test_prose_with_braces_before_json() -> None:
    text = 'Considering {the layout}, my answer: {"robot_0": "frontier_0"}'
    assert extract_json(text) == {"robot_0": "frontier_0"}


@pytest.mark.parametrize("n", [1, 2, 3])
def test_team_sizes(n: int) -> None:
    body = ", ".join(f'"robot_{i}": "frontier_{i + 1}"' for i in range(n))
    parsed = parse_reply("{" + body + "}", n, list(range(n + 1)))
    assert parsed.frontiers == tuple(range(1, n + 1))
