"""The gait clock and the quadruped expert, in physics on flat ground."""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
import pytest

from robopfnn.errors import ConfigError
from robopfnn.geometry import quat_to_rpy
from sim.env import Env, EnvConfig
from sim.legged.gait import GaitClock, scheduled_contacts, trot, walk
from sim.legged.leg_ik import LEGS
from sim.legged.quadruped_expert import (
    LeggedState,
    QuadrupedExpert,
    QuadrupedExpertConfig,
    measure,
)
from sim.robot import load_model, reset_home

PERIOD = 0.01


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return load_model("quadruped")


# -- gait clock -------------------------------------------------------------------------------
def test_phase_zero_is_the_touchdown_of_fl() -> None:
    for spec in (trot(), walk()):
        eps = 1e-6
        assert not scheduled_contacts(spec, 2 * math.pi - eps)[0], spec.name
        assert scheduled_contacts(spec, 0.0)[0], spec.name


def test_trot_moves_diagonal_pairs_with_an_all_feet_overlap() -> None:
    spec = trot(swing_s=0.25, overlap_s=0.05)
    assert spec.period_s == pytest.approx(0.6)
    assert spec.swing_s == pytest.approx(0.25)
    phases = np.linspace(0.0, 2 * math.pi, 600, endpoint=False)
    c = np.array([scheduled_contacts(spec, p) for p in phases])  # (600, 4): fl fr hl hr
    np.testing.assert_array_equal(c[:, 0], c[:, 3])
    np.testing.assert_array_equal(c[:, 1], c[:, 2])
    assert np.all(c[:, 0] | c[:, 1])  # a diagonal pair is always down
    # all four down for 2 x 0.05 s of the 0.6 s cycle
    assert np.mean(c.all(axis=1)) == pytest.approx(0.1 / 0.6, abs=0.01)


def test_walk_keeps_three_feet_down_in_lateral_sequence() -> None:
    spec = walk()
    phases = np.linspace(0.0, 2 * math.pi, 1000, endpoint=False)
    c = np.array([scheduled_contacts(spec, p) for p in phases])
    assert np.all(c.sum(axis=1) >= 3)
    lifts = [int(np.flatnonzero(~c[:, i])[0]) for i in range(4)]
    assert [LEGS[i] for i in np.argsort(lifts)] == ["hr", "fr", "hl", "fl"]


def test_clock_advances_and_wraps() -> None:
    clock = GaitClock(trot(), phase=6.0)
    dphi = clock.advance(0.1)
    assert dphi == pytest.approx(2 * math.pi * 0.1 / 0.6)
    assert 0.0 <= clock.phase < 2 * math.pi
    assert clock.phase == pytest.approx((6.0 + dphi) % (2 * math.pi))
    swing = clock.swing_progress()
    assert np.all((swing >= 0) & (swing <= 1))
    assert np.all(swing[clock.contacts()] == 0.0)


# -- expert: unit behaviour -------------------------------------------------------------------
def test_control_period_must_be_whole_multiple_of_timestep(model: mujoco.MjModel) -> None:
    with pytest.raises(ConfigError, match="whole multiple"):
        QuadrupedExpert(model, None, 0.005)


def test_commands_are_limited_and_slower_in_turns(model: mujoco.MjModel) -> None:
    ex = QuadrupedExpert(model, None, PERIOD)
    ex.command(1.0, 0.0)
    assert ex.commanded == (0.25, 0.0)
    ex.command(1.0, -3.0)
    vx, wz = ex.commanded
    assert wz == -1.0 and vx < 0.25


def _standing_state(model: mujoco.MjModel, pitch: float) -> LeggedState:
    data = mujoco.MjData(model)
    reset_home(model, data)
    quat = np.zeros(4)
    mujoco.mju_euler2Quat(quat, np.array([0.0, pitch, 0.0]), "xyz")
    s = measure(model, data)
    return LeggedState(s.q, s.dq, quat, s.gyro, s.lin_vel)


def test_nose_down_pitch_extends_the_front_legs(model: mujoco.MjModel) -> None:
    # In MuJoCo a positive pitch (about +y) puts the nose down; levelling it takes longer front
    # legs, i.e. front feet lower in the trunk frame than the hind ones.
    ex = QuadrupedExpert(model, None, PERIOD)
    feet = []
    for pitch in (0.0, 0.1):
        ex.reset(_standing_state(model, pitch).q)
        feet.append(ex.kin.fk(ex.step(_standing_state(model, pitch))))
    dz = feet[1][:, 2] - feet[0][:, 2]
    assert dz[0] < -0.005 and dz[1] < -0.005  # fl, fr down
    assert dz[2] > 0.005 and dz[3] > 0.005  # hl, hr up


# -- expert in physics ------------------------------------------------------------------------
@dataclass
class Walk:
    fell: bool
    speed: float  # mean forward speed along the heading after 2 s [m/s]
    yaw_rate: float  # mean yaw rate after 2 s [rad/s]
    heading_err: float  # mean yaw minus the expert's reference heading after 2 s [rad]
    contact_match: float  # fraction of (step, foot) where scheduled == simulated contact
    final_qpos: np.ndarray


def _walk(model: mujoco.MjModel, vx: float, wz: float, seconds: float = 10.0,
          cfg: QuadrupedExpertConfig | None = None, period: float = PERIOD,
          phase: float = 0.0) -> Walk:
    env = Env(model, EnvConfig(control_period_s=period))
    env.reset()
    data = env.data
    reset_home(model, data)
    floor = model.geom("floor").id
    feet = [model.geom(f"{leg}_foot").id for leg in LEGS]
    h0 = float(data.body("trunk").xpos[2])
    ex = QuadrupedExpert(model, cfg, period)
    ex.reset(env.state().q, phase)
    ex.command(vx, wz)
    speeds, rates, herr, match = [], [], [], []
    fell = False
    for _ in range(round(seconds / period)):
        env.step(ex.step(measure(model, data)))
        yaw = quat_to_rpy(data.qpos[3:7])[2]
        touch = np.zeros(4, dtype=bool)
        for c in data.contact[: data.ncon]:
            for i, f in enumerate(feet):
                touch[i] |= {int(c.geom1), int(c.geom2)} == {f, floor}
        match.append(np.mean(touch == ex.contacts))
        if data.time > 2.0:
            speeds.append(data.qvel[:2] @ [math.cos(yaw), math.sin(yaw)])
            # free joint angular velocity is in the trunk frame; the world z component is yaw rate
            rates.append(data.xmat[model.body("trunk").id].reshape(3, 3)[2] @ data.qvel[3:6])
            herr.append((yaw - float(ex.heading_ref or 0.0) + math.pi) % (2 * math.pi) - math.pi)
        if data.xmat[model.body("trunk").id][8] < 0.5 or data.qpos[2] < 0.4 * h0:
            fell = True
            break
    return Walk(fell, float(np.mean(speeds)), float(np.mean(rates)), float(np.mean(herr)),
                float(np.mean(match)), data.qpos.copy())


SPEED_TOL = 0.10
"""Achieved speed within 10 % of the command (measured: within 1 % on flat ground)."""


@pytest.mark.parametrize("vx", [0.1, 0.25])
def test_walks_straight_upright_at_the_commanded_speed(model: mujoco.MjModel, vx: float) -> None:
    w = _walk(model, vx, 0.0)
    assert not w.fell
    assert w.speed == pytest.approx(vx, rel=SPEED_TOL)
    # The heading wobbles +-0.1 rad at the stride frequency in a fast trot; its mean holds.
    assert abs(w.heading_err) < 0.05
    assert w.contact_match > 0.7


@pytest.mark.parametrize("wz", [-1.0, 1.0])
def test_turns_both_ways_upright(model: mujoco.MjModel, wz: float) -> None:
    w = _walk(model, 0.1, wz)
    assert not w.fell
    assert w.yaw_rate == pytest.approx(wz, rel=SPEED_TOL)
    assert w.speed == pytest.approx(0.1, rel=SPEED_TOL)
    assert w.contact_match > 0.7


def test_walk_gait_walks_slowly(model: mujoco.MjModel) -> None:
    # The walk's speed feedback settles more slowly (one cycle is 1.04 s): 20 % in 10 s.
    w = _walk(model, 0.05, 0.0, cfg=QuadrupedExpertConfig(gait="walk"))
    assert not w.fell
    assert w.speed == pytest.approx(0.05, rel=0.2)


@pytest.mark.parametrize("wz", [-0.3, 0.3])
@pytest.mark.parametrize("phase", [0.0, math.pi])
def test_walk_style_turns_both_ways_from_either_half_cycle(
    model: mujoco.MjModel, wz: float, phase: float
) -> None:
    # Low-passed speed feedback fought the walk's own sway: turning right at 0.1 m/s from
    # phase 0 fell at 3.1 s (and left from phase pi, its mirror image); with the cycle mean
    # the walk-slow style's sharpest turn (0.3 rad/s, at 0.06 m/s after the turn slowdown)
    # holds both ways. 15 s here: five times the old time to fall.
    from sim.legged.styles import style_by_name

    cfg = style_by_name("quadruped", "walk-slow").expert_config(QuadrupedExpertConfig())
    w = _walk(model, 0.1, wz, seconds=15.0, cfg=cfg, period=0.02, phase=phase)
    assert not w.fell
    assert w.yaw_rate == pytest.approx(wz, rel=SPEED_TOL)
    assert w.speed == pytest.approx(0.06, rel=SPEED_TOL)


def test_walk_smooths_speed_over_a_cycle_and_the_trot_low_passes() -> None:
    assert QuadrupedExpertConfig(gait="walk").velocity_filter() == "cycle"
    assert QuadrupedExpertConfig().velocity_filter() == "lowpass"
    with pytest.raises(ConfigError, match="unknown vel_filter 'median'"):
        QuadrupedExpertConfig(vel_filter="median").velocity_filter()


def test_an_unreachable_foot_stays_at_its_height(model: mujoco.MjModel) -> None:
    ex = QuadrupedExpert(model, None, PERIOD)
    far = ex.neutral[0] + np.array([-0.2, 0.05, 0.0])  # 20 cm behind neutral: out of reach
    q = ex._reach(0, far)
    got = ex.kin.fk(np.concatenate([q, np.zeros(9)]))[0]
    assert got[2] == pytest.approx(far[2], abs=1e-6)  # on the floor, not pulled up to the hip
    # on the way from neutral to the target, at the edge of the workspace
    d = (got - ex.neutral[0])[:2] / (far - ex.neutral[0])[:2]
    assert d[0] == pytest.approx(d[1], abs=1e-6) and 0.0 < d[0] < 1.0


def test_feedback_closes_the_open_loop_shortfall(model: mujoco.MjModel) -> None:
    # Without feedback the trot falls short of the command (measured without it: 15-30 %).
    open_loop = QuadrupedExpertConfig(vel_kp=0.0, vel_ki=0.0)
    w = _walk(model, 0.2, 0.0, seconds=6.0, cfg=open_loop)
    assert not w.fell
    assert w.speed < 0.9 * 0.2


def test_deterministic(model: mujoco.MjModel) -> None:
    a = _walk(model, 0.15, 0.5, seconds=2.0)
    b = _walk(model, 0.15, 0.5, seconds=2.5)
    c = _walk(model, 0.15, 0.5, seconds=2.5)
    np.testing.assert_array_equal(b.final_qpos, c.final_qpos)
    assert not np.array_equal(a.final_qpos, b.final_qpos)
