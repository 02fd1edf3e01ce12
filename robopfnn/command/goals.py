"""Goal timelines: the arm's command is a goal point that may move.

A :class:`GoalSource` is polled once per control step with the time since the start and
answers the goal in force ``(3,)`` [m, world frame], or None where it has no word (keep the
goal there is); it hears of a goal the robot refuses (out of reach, inside an obstacle). A
:class:`GoalTimeline` holds each goal from its time until the next one's.

Goal files (``.json``)::

    {"format": "robopfnn-goals", "version": 1, "duration_s": 12.0,
     "goals": [{"t": 0.0, "x": 0.20, "y": 0.10, "z": 0.15},
               {"t": 4.0, "x": 0.10, "y": -0.20, "z": 0.25}]}

Keys of a row: ``t`` [s] (strictly increasing, from 0) and ``x``, ``y``, ``z`` [m], all
required; ``duration_s`` (optional) ends the timeline, by default :data:`HOLD_S` after the
last row. Unknown keys, missing keys and wrong types are refused naming the file, the row and
the key; whether a goal is reachable is the scene's to say (``sim.arm.goals``).
"""

from __future__ import annotations

import bisect
import itertools
import json
from abc import ABC, abstractmethod
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from robopfnn.command.timeline import json_number, write_json_document
from robopfnn.errors import ConfigError

FORMAT = "robopfnn-goals"
VERSION = 1
KEYS = ("t", "x", "y", "z")
HOLD_S = 4.0
"""How long the last goal of a timeline holds when the file gives no ``duration_s`` [s]."""


class GoalSource(ABC):
    """Where each control step's goal comes from."""

    @abstractmethod
    def poll(self, t_s: float) -> np.ndarray | None:
        """The goal ``(3,)`` [m] in force ``t_s`` [s] after the start, or None (no word)."""

    def finished(self, t_s: float) -> bool:
        """Whether the source has no more to say at ``t_s`` [s] (a timeline's end)."""
        return False

    def refused(self, goal: np.ndarray, why: str) -> None:
        """The robot refused ``goal`` ``(3,)`` [m] for the reason ``why`` (a source that shows
        its goal, a marker in a viewer, puts it back on the goal in force)."""
        return None  # a source that shows nothing has nothing to put back


class GoalTimeline(GoalSource):
    """Goals in time: each holds from its time until the next one's; before the first the
    source has no word.

    Args:
        entries: ``(t_s, (x, y, z))`` pairs [s, m], times strictly increasing and >= 0.
        duration_s: Where the timeline ends [s] (default: :data:`HOLD_S` after the last entry).

    Raises:
        ConfigError: empty, unsorted or negative times, a goal that is not three finite
            numbers, or an end before the last entry.
    """

    def __init__(
        self,
        entries: Sequence[tuple[float, Sequence[float] | np.ndarray]],
        duration_s: float | None = None,
    ) -> None:
        if not entries:
            raise ConfigError("a goal timeline needs at least one goal")
        times = [float(t) for t, _ in entries]
        if times[0] < 0 or any(b <= a for a, b in itertools.pairwise(times)):
            raise ConfigError(f"goal times must be >= 0 and strictly increasing, got {times}")
        goals = [np.asarray(g, dtype=float) for _, g in entries]
        for t, g in zip(times, goals, strict=True):
            if g.shape != (3,) or not np.all(np.isfinite(g)):
                raise ConfigError(f"goal at t={t:g} s must be three finite numbers x, y, z [m]")
        end = times[-1] + HOLD_S if duration_s is None else float(duration_s)
        if not end > times[-1]:
            raise ConfigError(
                f"goal timeline end {end:g} s must be after its last time {times[-1]:g} s"
            )
        self.times = times
        self.goals = goals
        self.duration_s = end

    def poll(self, t_s: float) -> np.ndarray | None:
        i = bisect.bisect_right(self.times, t_s + 1e-9) - 1
        return None if i < 0 else self.goals[i].copy()

    def finished(self, t_s: float) -> bool:
        return t_s >= self.duration_s - 1e-9


def _row_goal(path: Path, where: str, row: Any) -> tuple[float, np.ndarray]:
    if not isinstance(row, dict):
        raise ConfigError(f"{path}: {where} must be an object, got {row!r}")
    unknown = sorted(set(row) - set(KEYS))
    if unknown:
        raise ConfigError(f"{path}: {where}: unknown key {unknown[0]!r} (keys: {', '.join(KEYS)})")
    missing = [k for k in KEYS if k not in row]
    if missing:
        raise ConfigError(f"{path}: {where}: missing {missing[0]!r}")
    t, x, y, z = (json_number(path, where, k, row[k]) for k in KEYS)
    return t, np.array([x, y, z])


def read_goal_timeline(path: str | Path) -> GoalTimeline:
    """The goal timeline in ``path`` (``.json``, the format of the module docstring).

    Raises:
        ConfigError: a missing or malformed file, naming the row and the key.
    """
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"{p}: no such goal file")
    if p.suffix.lower() != ".json":
        raise ConfigError(f"{p}: a goal timeline is a .json file")
    try:
        doc = json.loads(p.read_text())
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{p}: not JSON: {exc}") from exc
    if not isinstance(doc, dict) or not isinstance(doc.get("goals"), list):
        raise ConfigError(f"{p}: expected an object with a 'goals' list")
    extra = sorted(set(doc) - {"format", "version", "duration_s", "goals"})
    if extra:
        raise ConfigError(f"{p}: unknown key {extra[0]!r}")
    if doc.get("format") != FORMAT or doc.get("version") != VERSION:
        raise ConfigError(f"{p}: not a {FORMAT} version {VERSION} file")
    entries = [_row_goal(p, f"goals[{i}]", row) for i, row in enumerate(doc["goals"])]
    dur = doc.get("duration_s")
    duration = None if dur is None else json_number(p, "top level", "duration_s", dur)
    try:
        return GoalTimeline(entries, duration)
    except ConfigError as exc:
        raise ConfigError(f"{p}: {exc}") from exc


def goal_timeline_to_json(src: GoalTimeline) -> dict[str, Any]:
    """The JSON document of ``src`` (what :func:`read_goal_timeline` reads back)."""
    rows = [
        {"t": t, "x": float(g[0]), "y": float(g[1]), "z": float(g[2])}
        for t, g in zip(src.times, src.goals, strict=True)
    ]
    return {"format": FORMAT, "version": VERSION, "duration_s": src.duration_s, "goals": rows}


def write_goal_timeline(src: GoalTimeline, path: str | Path) -> Path:
    """Write ``src`` as JSON to ``path``; returns the path."""
    return write_json_document(goal_timeline_to_json(src), path, "a goal timeline")
