"""Slowing a motion by its zero-moment point: the cart-table ZMP of analytic CoM paths, the
stretch that brings it back inside a square support polygon, and the retimed path."""

from __future__ import annotations

import numpy as np
import pytest

from sim.replay.support import convex_hull, margin
from sim.replay.zmp import GRAVITY, balanced_times, needed_stretch, zmp_offsets

SQUARE = convex_hull(np.array([[-0.05, -0.05], [0.05, -0.05], [0.05, 0.05], [-0.05, 0.05]]))


def test_the_offset_of_a_constant_acceleration_is_the_cart_tables() -> None:
    t = np.linspace(0.0, 1.0, 101)
    com = np.column_stack([t**2, np.zeros_like(t), np.full_like(t, 0.3)])  # a_x = 2 m/s^2
    off = zmp_offsets(com, t)
    np.testing.assert_allclose(off[1:-1, 0], 0.3 * 2.0 / GRAVITY, rtol=1e-9)
    assert np.all(off[[0, -1]] == 0) and np.allclose(off[:, 1], 0)


def test_the_stretch_is_the_least_that_brings_the_zmp_inside() -> None:
    """CoM at the centre, ZMP 6.1 cm behind it: 1 cm inside the 5 cm half-width needs the
    offset down to 4 cm, a slowing of sqrt(6.12 / 4)."""
    offset = np.array([0.3 * 2.0 / GRAVITY, 0.0])
    s = needed_stretch(np.zeros(2), offset, SQUARE, 0.01, 4.0)
    assert s == pytest.approx(np.sqrt(offset[0] / 0.04), rel=1e-6)
    assert margin(-offset / s**2, SQUARE) == pytest.approx(0.01, abs=1e-6)
    assert needed_stretch(np.zeros(2), 0.2 * offset, SQUARE, 0.01, 4.0) == 1.0  # inside already
    assert needed_stretch(np.zeros(2), 100 * offset, SQUARE, 0.01, 4.0) == 4.0  # at most
    assert needed_stretch(np.array([0.045, 0]), offset, SQUARE, 0.01, 4.0) == 1.0  # CoM at the edge
    assert needed_stretch(np.zeros(2), offset, np.zeros((0, 2)), 0.01, 4.0) == 1.0  # a foot up


def test_a_sway_too_fast_to_stand_is_slowed_until_its_zmp_stays_inside() -> None:
    """The CoM swaying 3 cm at 2 Hz, 0.3 m high, over a 10 cm square: its ZMP swings 14.5 cm
    out; retimed, it stays the 1 cm inside asked, and the quiet start keeps its time."""
    t = np.arange(0, 3.0, 1 / 30)
    sway = np.where(t > 1.0, 0.03 * np.sin(2 * np.pi * 2.0 * (t - 1.0)), 0.0)
    com = np.column_stack([sway, np.zeros_like(t), np.full_like(t, 0.3)])
    hulls = [SQUARE] * len(t)
    before = zmp_offsets(com, t)
    assert min(margin(com[i, :2] - before[i], SQUARE) for i in range(len(t))) < -0.05
    out = balanced_times(com, hulls, t, margin_m=0.01, max_stretch=4.0)
    after = zmp_offsets(com, out)
    worst = min(margin(com[i, :2] - after[i], SQUARE) for i in range(len(t)))
    assert worst == pytest.approx(0.01, abs=1e-3)
    np.testing.assert_allclose(np.diff(out)[:20], np.diff(t)[:20])  # nothing to slow there
    assert 1.5 < out[-1] / t[-1] < 4.0
