"""Analytic biped leg kinematics against MuJoCo's own forward kinematics."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from robopfnn.errors import ConfigError
from robopfnn.geometry import rot_z
from sim.legged.biped_ik import (
    LEG_JOINTS,
    SIDES,
    BipedKinematics,
    biped_leg_fk,
    biped_leg_geometry,
    biped_leg_ik,
)
from sim.legged.leg_ik import UnreachableError
from sim.robot import load_model, robot_spec


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return load_model("biped")


@pytest.fixture(scope="module")
def kin(model: mujoco.MjModel) -> BipedKinematics:
    return BipedKinematics(model)


def _random_q(model: mujoco.MjModel, kin: BipedKinematics, rng: np.random.Generator,
              n: int) -> np.ndarray:
    """Joint angles ``(n, nu)`` inside the actuators' ctrlrange, knees bent (>= 0)."""
    lo = model.actuator_ctrlrange[:, 0].copy()
    hi = model.actuator_ctrlrange[:, 1]
    lo[kin.actuators[:, LEG_JOINTS.index("knee")]] = 0.0
    return rng.uniform(lo, hi, size=(n, model.nu))


def _mujoco_feet(model: mujoco.MjModel, data: mujoco.MjData,
                 q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Foot sites ``(2, 3)`` and orientations ``(2, 3, 3)`` in the torso frame, by
    mj_kinematics at a tilted, moved base."""
    data.qpos[:3] = [0.3, -0.2, 0.4]
    quat = np.zeros(4)
    mujoco.mju_euler2Quat(quat, np.array([0.2, -0.3, 0.7]), "xyz")
    data.qpos[3:7] = quat
    data.qpos[model.jnt_qposadr[model.actuator_trnid[:, 0]]] = q
    mujoco.mj_kinematics(model, data)
    torso = data.body("torso")
    rot = torso.xmat.reshape(3, 3)
    pos = np.stack([rot.T @ (data.site(f"{s}_foot").xpos - torso.xpos) for s in SIDES])
    rots = np.stack([rot.T @ data.site(f"{s}_foot").xmat.reshape(3, 3) for s in SIDES])
    return pos, rots


def test_geometry_is_read_from_the_model(model: mujoco.MjModel) -> None:
    # The same numbers, read independently through named accessors of the compiled model.
    for side in SIDES:
        g = biped_leg_geometry(model, side)
        yaw = model.body(f"{side}_hip_yaw_link").pos
        np.testing.assert_allclose(g.yaw_point, yaw)
        np.testing.assert_allclose(g.hip, yaw + model.body(f"{side}_hip_roll_link").pos)
        np.testing.assert_allclose(g.knee_offset, model.body(f"{side}_knee_link").pos)
        np.testing.assert_allclose(g.ankle_offset, model.body(f"{side}_ankle_pitch_link").pos)
        np.testing.assert_allclose(g.foot_offset, model.site(f"{side}_foot").pos)
        assert g.thigh_length == pytest.approx(0.095)
        assert g.shin_length == pytest.approx(0.095)
        np.testing.assert_allclose(g.ranges[3], model.joint(f"{side}_knee").range)


def test_fk_matches_mujoco(model: mujoco.MjModel, kin: BipedKinematics) -> None:
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    for q in _random_q(model, kin, rng, 200):
        pos, rots = kin.fk(q)
        ref_pos, ref_rots = _mujoco_feet(model, data, q)
        np.testing.assert_allclose(pos, ref_pos, atol=1e-12)
        np.testing.assert_allclose(rots, ref_rots, atol=1e-12)


def test_ik_inverts_fk(model: mujoco.MjModel, kin: BipedKinematics) -> None:
    rng = np.random.default_rng(1)
    for q in _random_q(model, kin, rng, 2000):
        pos, rots = kin.fk(q)
        np.testing.assert_allclose(kin.ik(pos, rots), kin.leg_q(q), atol=1e-6)


def test_ik_reaches_a_target_pose(model: mujoco.MjModel, kin: BipedKinematics) -> None:
    # A foot pose typed in, not made by FK: the solution must put the foot exactly there.
    leg = kin.legs[0]
    target = leg.hip + np.array([0.03, 0.01, -0.19])
    rot = rot_z(0.2)
    q = biped_leg_ik(leg, target, rot)
    pos, r = biped_leg_fk(leg, q)
    np.testing.assert_allclose(pos, target, atol=1e-12)
    np.testing.assert_allclose(r, rot, atol=1e-12)
    assert q[LEG_JOINTS.index("knee")] > 0.0  # the knee bends forwards
    assert q[LEG_JOINTS.index("hip_yaw")] == pytest.approx(0.2)


def test_unreachable_target_raises(kin: BipedKinematics) -> None:
    leg = kin.legs[1]
    with pytest.raises(UnreachableError, match="outside"):
        biped_leg_ik(leg, leg.hip + np.array([0.0, 0.0, -0.3]), np.eye(3))


def test_rotated_leg_body_is_refused() -> None:
    spec = robot_spec("biped")
    spec.body("left_knee_link").quat = [0.9950042, 0.0, 0.0998334, 0.0]
    with pytest.raises(ConfigError, match="must not be rotated"):
        biped_leg_geometry(spec.compile(), "left")
