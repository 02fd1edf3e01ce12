"""Absolute poses fused into a legged robot's odometry: the delay taken out, the offset pulled
by the gain, stale and old poses ignored (against a scripted odometry and pose feed)."""

from __future__ import annotations

import numpy as np
import pytest

from hardware.pose_source import PoseSample
from robopfnn.errors import ConfigError
from sim.deploy import BaseState
from sim.legged.odometry import PoseFused


class DriftingOdometry:
    """Believes it walks 0.10 m/s along x while truly walking 0.12 m/s (20 % short)."""

    imu = None

    def __init__(self, clock: list[float]) -> None:
        self.clock = clock

    def __call__(self, q: np.ndarray, dq: np.ndarray) -> BaseState:
        x = 0.10 * self.clock[0]
        return BaseState(position=np.array([x, 0.0, 0.15]), quat=np.array([1.0, 0, 0, 0]),
                         lin_vel=np.array([0.10, 0, 0]), gyro=np.zeros(3))  # fmt: skip


class Feed:
    def __init__(self) -> None:
        self.pose: PoseSample | None = None

    def latest(self) -> PoseSample | None:
        return self.pose


def _run(gain: float, delay_s: float) -> tuple[PoseFused, list[float], list[float]]:
    clock, feed = [0.0], Feed()
    fused = PoseFused(DriftingOdometry(clock), feed, gain=gain, clock=lambda: clock[0])  # type: ignore[arg-type]
    errors, q = [], np.zeros(12)
    for k in range(1, 501):  # 10 s at 50 Hz; a pose every 0.1 s, captured delay_s ago
        clock[0] = 0.02 * k
        if k % 5 == 0 and clock[0] > delay_s:
            t = clock[0] - delay_s
            feed.pose = PoseSample(t, 0.12 * t, 0.0, 0.0)
        s = fused(q, q)
        errors.append(float(s.position[0] - 0.12 * clock[0]))
    return fused, errors, clock


def test_the_fused_position_follows_the_truth_despite_the_delay() -> None:
    fused, errors, _ = _run(gain=0.5, delay_s=0.05)
    assert abs(errors[0]) < 1e-3 and abs(errors[-1]) < 0.005  # [m]; dead reckoning: 0.20 m
    assert fused.used == 100 and len(fused.trace) == 500
    # the attitude, gyro and velocity are the odometry's own
    assert np.allclose(fused.trace[-1].lin_vel, [0.10, 0, 0])


def test_a_smaller_gain_converges_slower_but_still_does() -> None:
    _, fast, _ = _run(gain=0.8, delay_s=0.05)
    _, slow, _ = _run(gain=0.1, delay_s=0.05)
    assert abs(slow[100]) > abs(fast[100]) and abs(slow[-1]) < 0.02


def test_a_pose_older_than_the_history_or_seen_before_is_ignored() -> None:
    clock, feed = [0.0], Feed()
    fused = PoseFused(DriftingOdometry(clock), feed, clock=lambda: clock[0], history_s=0.5)  # type: ignore[arg-type]
    q = np.zeros(12)
    for k in range(1, 101):
        clock[0] = 0.02 * k
        fused(q, q)
    feed.pose = PoseSample(0.5, 9.0, 9.0, 0.0)  # 1.5 s old: beyond the history
    fused(q, q)
    assert fused.used == 0 and np.all(fused.offset == 0)
    feed.pose = PoseSample(clock[0] - 0.1, 1.0, 0.0, 0.0)
    fused(q, q)
    fused(q, q)  # the same pose again: used once
    assert fused.used == 1


def test_the_gain_is_checked() -> None:
    with pytest.raises(ConfigError, match=r"gain 0 must be in \(0, 1\]"):
        PoseFused(DriftingOdometry([0.0]), Feed(), gain=0)  # type: ignore[arg-type]
