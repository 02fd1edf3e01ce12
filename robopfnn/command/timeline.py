"""Command timeline files: JSON or CSV, each row a time and the command from then on.

JSON (``.json``)::

    {"format": "robopfnn-commands", "version": 1, "duration_s": 20.0,
     "commands": [{"t": 0.0, "vx": 0.2, "yaw_rate": 0.0, "style": "trot-normal"},
                  {"t": 5.0, "vx": 0.1, "yaw_rate": 0.5},
                  {"t": 9.0, "stop": true}]}

CSV (``.csv``): a header naming some of ``t, vx, vy, yaw_rate, style, stop`` (``t`` required),
then one row per command; an empty cell is the default (0, no style, no stop). Keys: ``t`` [s]
(strictly increasing, from 0), ``vx`` / ``vy`` [m/s] (forward / left), ``yaw_rate`` [rad/s]
(positive left), ``style``, ``stop`` (true/false or 1/0); JSON may add ``duration_s`` (default:
2 s after the last row). Unknown keys, wrong types and values outside the robot's ranges are
refused with the file, the row and the key.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

from robopfnn.command.command import Command, CommandRanges
from robopfnn.command.sources import TimelineSource
from robopfnn.errors import ConfigError

FORMAT = "robopfnn-commands"
VERSION = 1
KEYS = ("t", "vx", "vy", "yaw_rate", "style", "stop")


def json_number(path: Path, where: str, key: str, value: Any) -> float:
    """``value`` of ``key`` in row ``where`` of file ``path`` as a finite float; ConfigError
    naming all three otherwise."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{path}: {where}: {key!r} must be a number, got {value!r}")
    if not math.isfinite(value):
        raise ConfigError(f"{path}: {where}: {key!r} must be finite, got {value!r}")
    return float(value)


def _row_command(path: Path, where: str, row: dict[str, Any]) -> tuple[float, Command]:
    unknown = sorted(set(row) - set(KEYS))
    if unknown:
        raise ConfigError(f"{path}: {where}: unknown key {unknown[0]!r} (keys: {', '.join(KEYS)})")
    if "t" not in row:
        raise ConfigError(f"{path}: {where}: missing 't'")
    t = json_number(path, where, "t", row["t"])
    vx, vy, w = (
        json_number(path, where, k, row[k]) if k in row else 0.0 for k in ("vx", "vy", "yaw_rate")
    )
    style = row.get("style")
    if style is not None and not isinstance(style, str):
        raise ConfigError(f"{path}: {where}: 'style' must be a name, got {style!r}")
    stop = row.get("stop", False)
    if not isinstance(stop, bool):
        raise ConfigError(f"{path}: {where}: 'stop' must be true or false, got {stop!r}")
    return t, Command(vx, vy, w, style=style or None, stop=stop)


def _csv_rows(path: Path) -> list[tuple[str, dict[str, Any]]]:
    with path.open(newline="") as f:
        reader = csv.DictReader(f)
        out = []
        for i, raw in enumerate(reader, start=2):
            row: dict[str, Any] = {}
            for k, v in raw.items():
                if k is None:
                    raise ConfigError(f"{path}: line {i}: more cells than the header has")
                k = k.strip()
                v = (v or "").strip()
                if v == "":
                    continue
                if k == "style":
                    row[k] = v
                elif k == "stop":
                    if v.lower() not in ("true", "false", "1", "0"):
                        raise ConfigError(f"{path}: line {i}: 'stop' must be true/false, got {v!r}")
                    row[k] = v.lower() in ("true", "1")
                else:
                    try:
                        row[k] = float(v)
                    except ValueError:
                        row[k] = v  # refused as a wrong type below, with its key
            out.append((f"line {i}", row))
    return out


def _json_rows(path: Path) -> tuple[list[tuple[str, dict[str, Any]]], float | None]:
    try:
        doc = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{path}: not JSON: {exc}") from exc
    if isinstance(doc, list):
        doc = {"commands": doc}
    if not isinstance(doc, dict) or not isinstance(doc.get("commands"), list):
        raise ConfigError(f"{path}: expected an object with a 'commands' list")
    extra = sorted(set(doc) - {"format", "version", "duration_s", "commands"})
    if extra:
        raise ConfigError(f"{path}: unknown key {extra[0]!r}")
    if doc.get("format", FORMAT) != FORMAT or doc.get("version", VERSION) != VERSION:
        raise ConfigError(f"{path}: not a {FORMAT} version {VERSION} file")
    rows = []
    for i, row in enumerate(doc["commands"]):
        if not isinstance(row, dict):
            raise ConfigError(f"{path}: commands[{i}] must be an object, got {row!r}")
        rows.append((f"commands[{i}]", row))
    dur = doc.get("duration_s")
    return rows, None if dur is None else json_number(path, "top level", "duration_s", dur)


def read_timeline(path: str | Path, ranges: CommandRanges | None = None) -> TimelineSource:
    """The timeline in ``path`` (``.json`` or ``.csv``), checked against ``ranges``.

    Raises:
        ConfigError: a missing or malformed file, naming the row and the key.
    """
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"{p}: no such command file")
    if p.suffix.lower() == ".csv":
        rows, duration = _csv_rows(p), None
    elif p.suffix.lower() == ".json":
        rows, duration = _json_rows(p)
    else:
        raise ConfigError(f"{p}: a command timeline is a .json or .csv file")
    entries = [_row_command(p, where, row) for where, row in rows]
    try:
        src = TimelineSource(entries, duration)
        if ranges is not None:
            src.check(ranges)
    except ConfigError as exc:
        raise ConfigError(f"{p}: {exc}") from exc
    return src


def timeline_to_json(src: TimelineSource) -> dict[str, Any]:
    """The JSON document of ``src`` (what :func:`read_timeline` reads back)."""
    return {
        "format": FORMAT,
        "version": VERSION,
        "duration_s": src.duration_s,
        "commands": [{"t": t, **c.to_json()} for t, c in zip(src.times, src.commands, strict=True)],
    }


def write_timeline(src: TimelineSource, path: str | Path) -> Path:
    """Write ``src`` as JSON to ``path`` (``.json``: the format that holds the duration);
    returns the path."""
    return write_json_document(timeline_to_json(src), path, "a timeline (it holds the duration)")


def write_json_document(doc: dict[str, Any], path: str | Path, what: str) -> Path:
    """Write ``doc`` as indented JSON to ``path``, which must end in ``.json`` (``what`` names
    the document in the refusal); returns the path."""
    p = Path(path)
    if p.suffix.lower() != ".json":
        raise ConfigError(f"{p}: {what} is written as .json")
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps(doc, indent=1) + "\n")
    return p
