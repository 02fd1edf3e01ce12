"""The ``--commands`` flag of ``play`` and ``deploy``: which command source it names."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from robopfnn.errors import ConfigError

LIVE_SOURCES = ("keyboard", "gamepad")

COMMANDS_HELP = ("a timeline file (.json/.csv: time and command per row), or live keys or a "
                 "gamepad")  # fmt: skip


def timeline_or_live(given: str, ranges: Any) -> tuple[Any, str] | None:
    """A timeline file's source and its name, or None where ``given`` names a live source."""
    from robopfnn.command.timeline import read_timeline

    if given in LIVE_SOURCES:
        return None
    return read_timeline(Path(given), ranges), f"timeline {given}"


def gamepad(ranges: Any, required: bool) -> Any:
    """The first connected gamepad's source; None (or, ``required``, a refusal) without one."""
    from robopfnn.command.sources import GamepadSource, pygame_gamepad

    pad = pygame_gamepad()
    if pad is not None:
        return GamepadSource(pad, ranges)
    if required:
        raise ConfigError("no gamepad found (connect one; pip install 'robopfnn[play]')")
    return None
