"""Slowing a clip until the robot stands through it in physics, before giving up.

The retargeting keeps a legged robot's centre of mass over its feet and slows the clip where
its zero-moment point, from the kinematics alone, would leave them (:mod:`sim.replay.zmp`);
what that underrates (the servos lag a fast bow, and the body's momentum goes on) shows only
in physics. :func:`slowed_until_standing` plays the clip on a free base
(:func:`sim.replay.playback.time_to_fall`) and, where the robot falls at ``t``, plays the
:data:`WINDOW_S` before ``t`` :data:`FACTOR` times slower and tries again, the window one
:data:`WINDOW_S` longer each time (what tips the robot may have begun well before it falls),
up to :data:`TRIES` times;
if the robot still falls the clip is given back as it came, with the word.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from sim.replay.pipeline import RetargetedClip
from sim.replay.playback import time_to_fall

FACTOR = 1.5
"""How much slower each try plays the stretch before the fall [-]."""

WINDOW_S = 1.0
"""How long the stretch before a fall is [s of the clip as played]."""

TRIES = 4
"""Slowed plays tried before giving up."""


@dataclass(frozen=True)
class Slowing:
    """What :func:`slowed_until_standing` did.

    Attributes:
        stood: Whether the robot stood through the clip as given back.
        tries: Slowed plays made.
        falls_s: When it fell on each play that fell [s].
        stretch: Played duration over the clip's before the slowing [-].
    """

    stood: bool
    tries: int
    falls_s: tuple[float, ...]
    stretch: float


def slowed_until_standing(rc: RetargetedClip, control_period_s: float = 0.02,
                          tries: int = TRIES) -> tuple[RetargetedClip, Slowing]:  # fmt: skip
    """``rc`` slowed before each fall until the robot stands through it (see the module
    docstring), and what was done."""
    falls: list[float] = []
    current = rc
    for k in range(tries + 1):
        fall = time_to_fall(current, control_period_s)
        if fall is None:
            return current, Slowing(True, k, tuple(falls), _stretch(current, rc))
        falls.append(fall)
        if k == tries:
            break
        window = WINDOW_S * (k + 1)
        current = replace(current, t_s=slowed_before(current.t_s, fall, window, FACTOR))
    return rc, Slowing(False, tries, tuple(falls), 1.0)


def slowed_before(t_s: np.ndarray, t_fall: float, window_s: float, factor: float
                  ) -> np.ndarray:  # fmt: skip
    """Times ``t_s`` ``(F,)`` [s] with every interval that ends in ``[t_fall - window_s,
    t_fall]`` (and the one the fall is in) ``factor`` times longer."""
    dt = np.diff(t_s)
    start, end = t_s[:-1], t_s[1:]
    inside = (end >= t_fall - window_s) & (start <= t_fall)
    dt = np.where(inside, dt * factor, dt)
    return np.concatenate([[t_s[0]], t_s[0] + np.cumsum(dt)])


def _stretch(now: RetargetedClip, before: RetargetedClip) -> float:
    return float(now.t_s[-1] / before.t_s[-1]) if before.t_s[-1] > 0 else 1.0
