"""Footsteps: where and when each foot lands, and how far a replay's are from its clip's.

A footstep is a touchdown: a foot that was off the floor and then stays on it for at least
:data:`MIN_STANCE_S` (a shorter touch is a bounce or a scuff, not a step), placed where it
landed. A foot already down on the first step has not stepped. :func:`footsteps` reads them
from a stance schedule (a clip's, or the contacts a robot had in physics); :func:`compare`
pairs each footstep of a reference with the same foot's nearest one in time and reports the
placement (on the floor, world frame) and timing errors.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

MIN_STANCE_S = 0.06
"""The shortest stance that counts as a step [s] (three 50 Hz control steps)."""

MATCH_WINDOW_S = 0.5
"""How far in time a footstep may be from the reference's to count as the same step [s]."""


@dataclass(frozen=True)
class Footstep:
    """One touchdown.

    Attributes:
        foot: Index of the foot.
        t_s: When it landed [s].
        xy: Where it landed on the floor ``(2,)`` [m].
    """

    foot: int
    t_s: float
    xy: np.ndarray


def footsteps(down: np.ndarray, xy: np.ndarray, t_s: np.ndarray,
              min_stance_s: float = MIN_STANCE_S) -> list[Footstep]:  # fmt: skip
    """The touchdowns of a stance schedule, in time order.

    Args:
        down: Whether each foot is on the floor ``(T, F)``.
        xy: Each foot's position on the floor ``(T, F, 2)`` [m].
        t_s: The times ``(T,)`` [s].
        min_stance_s: The shortest stance that counts.
    """
    down = np.asarray(down, bool)
    out: list[Footstep] = []
    for f in range(down.shape[1]):
        col = down[:, f]
        edges = np.flatnonzero(col[1:] & ~col[:-1]) + 1
        for i in edges:
            off = np.flatnonzero(~col[i:])
            end = i + (int(off[0]) if off.size else len(col) - i)  # first step up again
            if t_s[end - 1] - t_s[i] + _period(t_s) >= min_stance_s - 1e-9:
                out.append(Footstep(f, float(t_s[i]), np.asarray(xy[i, f], float).copy()))
    return sorted(out, key=lambda s: s.t_s)


def _period(t_s: np.ndarray) -> float:
    return float(np.median(np.diff(t_s))) if len(t_s) > 1 else 0.0


def compare(reference: list[Footstep], got: list[Footstep],
            window_s: float = MATCH_WINDOW_S) -> dict[str, Any]:  # fmt: skip
    """Each reference footstep against the same foot's step in ``got`` nearest in time
    (within ``window_s``): ``footsteps`` (the reference's count), ``matched``,
    ``footstep_error_median_m`` (placement on the floor) and
    ``footstep_timing_error_median_s``, None where nothing matched."""
    place: list[float] = []
    timing: list[float] = []
    for ref in reference:
        same = [g for g in got if g.foot == ref.foot and abs(g.t_s - ref.t_s) <= window_s]
        if not same:
            continue
        near = min(same, key=lambda g: abs(g.t_s - ref.t_s))
        place.append(float(np.linalg.norm(near.xy - ref.xy)))
        timing.append(abs(near.t_s - ref.t_s))
    return {
        "footsteps": len(reference),
        "matched": len(place),
        "footstep_error_median_m": float(np.median(place)) if place else None,
        "footstep_timing_error_median_s": float(np.median(timing)) if timing else None,
    }
