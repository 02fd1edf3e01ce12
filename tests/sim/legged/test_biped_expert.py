"""The biped's walking expert, its gait clock and its fall-free walks in physics."""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
import pytest

from robopfnn.errors import ConfigError
from robopfnn.geometry import quat_to_rpy
from sim.env import Env, EnvConfig
from sim.legged.biped_expert import BipedExpert, biped_walk
from sim.legged.biped_ik import LEG_JOINTS
from sim.legged.gait import scheduled_contacts
from sim.legged.quadruped_expert import LeggedState, measure
from sim.robot import load_model, reset_home

PERIOD = 0.008


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return load_model("biped")


# -- gait clock -------------------------------------------------------------------------------
def test_phase_zero_is_left_touchdown_and_pi_right() -> None:
    spec = biped_walk(0.6, 0.2)
    eps = 1e-6
    assert not scheduled_contacts(spec, 2 * math.pi - eps)[0]
    assert scheduled_contacts(spec, 0.0)[0]
    assert not scheduled_contacts(spec, math.pi - eps)[1]
    assert scheduled_contacts(spec, math.pi)[1]


def test_double_support_takes_the_dsp_ratio() -> None:
    spec = biped_walk(0.6, 0.2)
    phases = np.linspace(0.0, 2 * math.pi, 1200, endpoint=False)
    c = np.array([scheduled_contacts(spec, p) for p in phases])  # (1200, 2)
    assert np.all(c.any(axis=1))  # never both feet in the air
    assert np.mean(c.all(axis=1)) == pytest.approx(0.2, abs=0.005)
    assert spec.swing_s == pytest.approx(0.24)


def test_bad_dsp_ratio_is_refused() -> None:
    with pytest.raises(ConfigError, match="dsp_ratio"):
        biped_walk(0.6, 1.0)


# -- expert: unit behaviour -------------------------------------------------------------------
def test_control_period_must_be_whole_multiple_of_timestep(model: mujoco.MjModel) -> None:
    with pytest.raises(ConfigError, match="whole multiple"):
        BipedExpert(model, None, 0.005)


def test_commands_are_limited(model: mujoco.MjModel) -> None:
    ex = BipedExpert(model, None, PERIOD)
    ex.command(1.0, -3.0)
    assert ex.commanded == (ex.cfg.max_vx, -ex.cfg.max_yaw_rate)
    # the longest planned step bounds what speed feedback may drive
    assert ex.cfg.max_driven_vx * 0.5 * ex.cfg.period_s == pytest.approx(ex.cfg.max_step_m)


def _standing(model: mujoco.MjModel) -> tuple[mujoco.MjData, LeggedState]:
    data = mujoco.MjData(model)
    reset_home(model, data)
    return data, measure(model, data, "torso")


def test_first_targets_stay_at_the_measured_pose(model: mujoco.MjModel) -> None:
    # The walk-in ramp and the start in double support make the first step continuous.
    _, s = _standing(model)
    ex = BipedExpert(model, None, PERIOD)
    ex.reset(s.q)
    ex.command(0.1, 0.0)
    q = ex.step(s)
    assert np.max(np.abs(q - s.q)) < 0.01


def test_gyro_feedback_shifts_roll_and_pitch_joints(model: mujoco.MjModel) -> None:
    _, s = _standing(model)
    out = []
    for gyro in (np.zeros(3), np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])):
        ex = BipedExpert(model, None, PERIOD)
        ex.reset(s.q)
        st = LeggedState(s.q, s.dq, s.quat, gyro, s.lin_vel)
        out.append(ex.kin.leg_q(ex.step(st)))
    c = ex.cfg
    roll, pitch = out[1] - out[0], out[2] - out[0]
    k = {j: LEG_JOINTS.index(j) for j in LEG_JOINTS}
    np.testing.assert_allclose(roll[:, k["hip_roll"]], c.gyro_hip_roll, atol=1e-9)
    np.testing.assert_allclose(roll[:, k["ankle_roll"]], c.gyro_ankle_roll, atol=1e-9)
    np.testing.assert_allclose(pitch[:, k["knee"]], c.gyro_knee, atol=1e-9)
    np.testing.assert_allclose(pitch[:, k["ankle_pitch"]], c.gyro_ankle_pitch, atol=1e-9)


# -- expert in physics ------------------------------------------------------------------------
@dataclass
class Walk:
    fell: bool
    speed: float  # mean forward speed along the heading after 2 s [m/s]
    yaw_rate: float  # mean yaw rate after 2 s [rad/s]
    contact_match: float  # fraction of (step, foot) where scheduled == simulated contact
    final_qpos: np.ndarray


def _walk(model: mujoco.MjModel, vx: float, wz: float, seconds: float = 10.0) -> Walk:
    env = Env(model, EnvConfig(control_period_s=PERIOD))
    env.reset()
    data = env.data
    reset_home(model, data)
    floor = model.geom("floor").id
    feet = [model.geom("left_foot").id, model.geom("right_foot").id]
    torso = model.body("torso").id
    h0 = float(data.xpos[torso][2])
    ex = BipedExpert(model, None, PERIOD)
    ex.reset(env.state().q)
    ex.command(vx, wz)
    speeds, rates, match = [], [], []
    fell = False
    for _ in range(round(seconds / PERIOD)):
        env.step(ex.step(measure(model, data, "torso")))
        yaw = quat_to_rpy(data.qpos[3:7])[2]
        touch = np.zeros(2, dtype=bool)
        other = False  # a body but the feet on the floor: the biped's fall rule
        for c in data.contact[: data.ncon]:
            pair = {int(c.geom1), int(c.geom2)}
            if floor in pair:
                g = (pair - {floor}).pop()
                if g in feet:
                    touch[feet.index(g)] = True
                else:
                    other = True
        match.append(np.mean(touch == ex.contacts))
        if data.time > 2.0:
            speeds.append(data.qvel[:2] @ [math.cos(yaw), math.sin(yaw)])
            rates.append(data.xmat[torso].reshape(3, 3)[2] @ data.qvel[3:6])
        if data.xmat[torso][8] < 0.85 or data.xpos[torso][2] < 0.4 * h0 or other:
            fell = True
            break
    return Walk(fell, float(np.mean(speeds)), float(np.mean(rates)), float(np.mean(match)),
                data.qpos.copy())


def test_walks_straight_upright_at_the_commanded_speed(model: mujoco.MjModel) -> None:
    w = _walk(model, 0.1, 0.0)
    assert not w.fell
    assert w.speed == pytest.approx(0.1, rel=0.1)  # measured: within 2 %
    assert abs(w.yaw_rate) < 0.02
    assert w.contact_match > 0.8  # measured: 0.93-0.98 on straight walks


@pytest.mark.parametrize("wz", [-0.3, 0.3])
def test_turns_both_ways_upright(model: mujoco.MjModel, wz: float) -> None:
    w = _walk(model, 0.08, wz)
    assert not w.fell
    assert w.yaw_rate == pytest.approx(wz, rel=0.15)
    assert w.speed == pytest.approx(0.08, rel=0.15)
    assert w.contact_match > 0.75  # measured: 0.87-0.9 in turns


def test_deterministic(model: mujoco.MjModel) -> None:
    a = _walk(model, 0.1, 0.2, seconds=2.0)
    b = _walk(model, 0.1, 0.2, seconds=2.5)
    c = _walk(model, 0.1, 0.2, seconds=2.5)
    np.testing.assert_array_equal(b.final_qpos, c.final_qpos)
    assert not np.array_equal(a.final_qpos, b.final_qpos)
