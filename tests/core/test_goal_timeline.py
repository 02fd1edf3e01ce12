"""Goal timelines and their files (:mod:`robopfnn.command.goals`)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from robopfnn.command.goals import (
    HOLD_S,
    GoalTimeline,
    read_goal_timeline,
    write_goal_timeline,
)
from robopfnn.errors import ConfigError


def test_each_goal_holds_until_the_next_and_none_before_the_first() -> None:
    src = GoalTimeline([(0.5, (0.2, 0.0, 0.1)), (2.0, (0.1, -0.1, 0.2))])
    assert src.poll(0.0) is None and not src.finished(0.0)
    assert np.array_equal(src.poll(0.5), [0.2, 0.0, 0.1])
    assert np.array_equal(src.poll(1.99), [0.2, 0.0, 0.1])
    assert np.array_equal(src.poll(2.0), [0.1, -0.1, 0.2])
    assert src.duration_s == 2.0 + HOLD_S and src.finished(2.0 + HOLD_S)
    polled = src.poll(3.0)
    assert polled is not None
    polled[0] = 9.0  # a caller's copy
    assert src.goals[1][0] == 0.1


@pytest.mark.parametrize(
    ("entries", "duration", "says"),
    [
        ([], None, "at least one goal"),
        ([(1.0, (0, 0, 0)), (1.0, (0, 0, 0))], None, "strictly increasing"),
        ([(-1.0, (0, 0, 0))], None, ">= 0"),
        ([(0.0, (0, 0))], None, "goal at t=0 s must be three finite numbers"),
        ([(0.0, (0, np.inf, 0))], None, "goal at t=0 s must be three finite numbers"),
        ([(0.0, (0, 0, 0)), (3.0, (0, 0, 0))], 2.0, "end 2 s must be after its last time 3 s"),
    ],
)
def test_a_timeline_refuses_what_it_cannot_hold(
    entries: list[tuple[float, tuple[float, ...]]], duration: float | None, says: str
) -> None:
    with pytest.raises(ConfigError, match=says):
        GoalTimeline(entries, duration)  # type: ignore[arg-type]


def test_goal_file_round_trip(tmp_path: Path) -> None:
    src = GoalTimeline([(0.0, (0.2, 0.1, 0.15)), (4.0, (0.15, -0.15, 0.2))], 9.0)
    back = read_goal_timeline(write_goal_timeline(src, tmp_path / "g.json"))
    assert back.times == src.times and back.duration_s == 9.0
    assert all(np.array_equal(a, b) for a, b in zip(back.goals, src.goals, strict=True))


def test_the_documented_goal_file_reads() -> None:
    doc = Path(__file__).resolve().parents[2] / "docs" / "commands" / "arm_goals.json"
    src = read_goal_timeline(doc)
    assert json.loads(doc.read_text())["format"] == "robopfnn-goals"
    assert len(src.times) >= 2 and src.times[0] == 0.0


HEAD = '"format": "robopfnn-goals", "version": 1'


@pytest.mark.parametrize(
    ("text", "says"),
    [
        ("{", "not JSON"),
        (f'{{{HEAD}, "goals": {{}}}}', "expected an object with a 'goals' list"),
        ('{"format": "robopfnn-commands", "version": 1, "goals": []}',
         "not a robopfnn-goals version 1 file"),
        (f'{{{HEAD}, "goals": [], "speed": 1}}', "unknown key 'speed'"),
        (f'{{{HEAD}, "goals": [[0, 1, 2, 3]]}}', "goals[0] must be an object"),
        (f'{{{HEAD}, "goals": [{{"t": 0, "x": 0.1, "y": 0, "z": 0.1, "w": 1}}]}}',
         "goals[0]: unknown key 'w' (keys: t, x, y, z)"),
        (f'{{{HEAD}, "goals": [{{"t": 0, "x": 0.1, "y": 0}}]}}', "goals[0]: missing 'z'"),
        (f'{{{HEAD}, "goals": [{{"t": 0, "x": "far", "y": 0, "z": 0.1}}]}}',
         "goals[0]: 'x' must be a number, got 'far'"),
        (f'{{{HEAD}, "goals": [{{"t": 0, "x": 0, "y": 0, "z": 0}}, '
         f'{{"t": 0, "x": 0, "y": 0, "z": 0}}]}}', "strictly increasing"),
        (f'{{{HEAD}, "goals": [], "duration_s": 3}}', "needs at least one goal"),
    ],
)  # fmt: skip
def test_goal_file_refusals_name_the_file_the_row_and_the_key(
    tmp_path: Path, text: str, says: str
) -> None:
    p = tmp_path / "g.json"
    p.write_text(text)
    with pytest.raises(ConfigError) as e:
        read_goal_timeline(p)
    assert str(e.value).startswith(f"{p}: ") and says in str(e.value)


def test_goal_file_must_exist_and_be_json(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="no such goal file"):
        read_goal_timeline(tmp_path / "none.json")
    (tmp_path / "g.csv").write_text("t,x,y,z\n")
    with pytest.raises(ConfigError, match=r"a goal timeline is a \.json file"):
        read_goal_timeline(tmp_path / "g.csv")
