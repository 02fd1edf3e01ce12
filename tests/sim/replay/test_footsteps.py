"""Footstep extraction on a synthetic walk with known footfalls, and the comparison of two
walks' footsteps."""

from __future__ import annotations

import numpy as np
import pytest

from sim.replay.footsteps import Footstep, compare, footsteps

DT = 0.02


def _walk(shift_s: float = 0.0, offset_m: float = 0.0, seconds: float = 4.0):
    """Two feet, 0.5 s strides, each down 0.3 s of every 0.5 s, the right half a stride
    after the left; each lands 0.2 m further on than its last step (plus ``offset_m`` to the
    side) and stays there. Returns ``(down, xy, t, landings)``; the landings as
    ``(foot, t, x, y)``."""
    t = np.arange(0.0, seconds, DT)
    down = np.zeros((len(t), 2), bool)
    xy = np.zeros((len(t), 2, 2))
    landings = []
    for foot, phase in ((0, 0.1), (1, 0.35)):
        x = 0.0
        for k, land in enumerate(np.arange(phase, seconds - 0.3, 0.5) + shift_s):
            on = (t >= land - 1e-9) & (t < land + 0.3 - 1e-9)
            down[on, foot] = True
            x = 0.2 * (k + 1)
            rest = t >= land - 1e-9
            xy[rest, foot] = (x, 0.1 * (1 - 2 * foot) + offset_m)
            landings.append((foot, float(t[np.flatnonzero(on)[0]]), x,
                             0.1 * (1 - 2 * foot) + offset_m))  # fmt: skip
    return down, xy, t, sorted(landings, key=lambda s: s[1])


def test_the_touchdowns_are_found_where_and_when_the_feet_land() -> None:
    down, xy, t, landings = _walk()
    got = footsteps(down, xy, t)
    assert len(got) == len(landings) == 15  # 8 left, 7 right
    for s, (foot, t_land, x, y) in zip(got, landings, strict=True):
        assert (s.foot, s.t_s) == (foot, pytest.approx(t_land))
        np.testing.assert_allclose(s.xy, [x, y])


def test_a_foot_down_from_the_start_and_a_bounce_are_no_steps() -> None:
    t = np.arange(0.0, 1.0, DT)
    down = np.zeros((len(t), 1), bool)
    down[:10] = True  # standing at the start
    down[20:22] = True  # 0.04 s: a bounce
    down[30:40] = True  # a step at 0.6 s
    got = footsteps(down, np.zeros((len(t), 1, 2)), t)
    assert [(s.foot, round(s.t_s, 6)) for s in got] == [(0, 0.6)]


def test_a_walk_against_its_shifted_copy() -> None:
    """The same walk 0.04 s later and 3 cm to the side: every step matched, placement
    error 3 cm, timing error 0.04 s; the reference's own steps match with no error."""
    down, xy, t, _ = _walk()
    ref = footsteps(down, xy, t)
    down2, xy2, t2, _ = _walk(shift_s=0.04, offset_m=0.03)
    late = footsteps(down2, xy2, t2)
    same = compare(ref, ref)
    assert same["matched"] == same["footsteps"] == 15
    assert same["footstep_error_median_m"] == 0.0 and same["footstep_timing_error_median_s"] == 0.0
    got = compare(ref, late)
    assert got["matched"] == 15
    assert got["footstep_error_median_m"] == pytest.approx(0.03, abs=1e-9)
    assert got["footstep_timing_error_median_s"] == pytest.approx(0.04, abs=1e-9)


def test_steps_too_far_in_time_or_of_the_other_foot_are_not_matched() -> None:
    ref = [Footstep(0, 1.0, np.zeros(2))]
    assert compare(ref, [Footstep(0, 1.6, np.zeros(2)), Footstep(1, 1.0, np.zeros(2))])[
        "matched"] == 0  # fmt: skip
    assert compare(ref, [])["footstep_error_median_m"] is None
