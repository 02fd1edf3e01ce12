"""Silence means stop: a command holds until its source goes quiet for too long.

Stanford Pupper's controller stops when the pad's messages stop for 0.3 s; a robot streaming
from a command source here does the same: :class:`CommandWatchdog` passes each control step's
command through, holds the last one across short gaps, and answers a stop (with a logged word)
once the source has been silent for ``timeout_s``.
"""

from __future__ import annotations

import logging
from dataclasses import replace

from robopfnn.command.command import STOP, Command

log = logging.getLogger(__name__)

SILENCE_TIMEOUT_S = 0.3
"""Silence after which the robot is stopped [s]."""


class CommandWatchdog:
    """The command to act on, given what the source said this step.

    Args:
        timeout_s: Silence [s] after which the answer is a stop.
    """

    def __init__(self, timeout_s: float = SILENCE_TIMEOUT_S) -> None:
        self.timeout_s = float(timeout_s)
        self.last: Command = STOP
        self.heard_s: float | None = None
        self.tripped = False
        self.trips = 0

    def __call__(self, t_s: float, said: Command | None) -> Command:
        """``said`` (the source's answer at ``t_s`` [s]) or, across a gap, the last command;
        a stop once silent for ``timeout_s`` (or before the source first spoke)."""
        if said is not None:
            if self.tripped:
                log.info("command source speaks again at %.2f s", t_s)
            self.last, self.heard_s, self.tripped = said, t_s, False
            return said
        if self.heard_s is None:
            return STOP  # not started: stand, no trip
        silent = t_s - self.heard_s >= self.timeout_s - 1e-9
        if silent and not self.tripped:
            self.tripped = True
            self.trips += 1
            log.warning("command source silent for %.2f s: stopping", self.timeout_s)
        return replace(STOP, style=self.last.style) if silent else self.last
