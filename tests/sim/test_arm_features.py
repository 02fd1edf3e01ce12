"""Arm features against analytic scenes: a sphere link beside a box at a known distance."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from sim.arm.features import (
    arm_feature_spec,
    ee_position,
    goal_offset,
    link_obstacle_features,
    link_obstacle_geometry,
)
from sim.arm.task import observe_data
from sim.env import Env


def _scene(base_yaw_deg: float = 0.0, box_x: float = 0.4, extra: str = "") -> mujoco.MjModel:
    # link: a sphere of radius 0.05 at x = 0.1 (plus the slide); obstacle: a box with its
    # near face at x = box_x - 0.05; a second link (capsule) far away from everything.
    xml = f"""
    <mujoco>
      <worldbody>
        <geom name="floor" type="plane" size="1 1 0.1" contype="2" conaffinity="1"/>
        <geom name="box" type="box" size="0.05 0.2 0.2" pos="{box_x} 0 0.3" group="1"
              contype="2" conaffinity="1"/>
        {extra}
        <body name="goalbody" mocap="true" pos="0.3 0.2 0.5"><site name="goal" size="0.01"/></body>
        <body name="base" pos="0 0 0.3" euler="0 0 {base_yaw_deg}">
          <body name="link1" pos="0.1 0 0">
            <joint name="slide" type="slide" axis="1 0 0" range="-0.2 0.2"/>
            <geom name="ball" type="sphere" size="0.05" contype="1" conaffinity="1"/>
            <site name="ee" pos="0 0 0.1"/>
            <body name="link2" pos="0 0 0">
              <joint name="spin" axis="0 0 1"/>
              <geom name="stick" type="capsule" fromto="0 0 0.5 0 0 0.6" size="0.01"
                    contype="1" conaffinity="1"/>
            </body>
          </body>
        </body>
      </worldbody>
      <actuator>
        <position joint="slide" kp="100"/>
        <position joint="spin" kp="1"/>
      </actuator>
    </mujoco>"""
    return mujoco.MjModel.from_xml_string(xml)


def _fwd(model: mujoco.MjModel, slide: float = 0.0) -> mujoco.MjData:
    data = mujoco.MjData(model)
    data.qpos[0] = slide
    mujoco.mj_forward(model, data)
    return data


def test_distance_and_direction_to_a_box_at_known_distance() -> None:
    model = _scene()
    spec = arm_feature_spec(model, distmax=0.5)
    assert spec.link_names == ("link1", "link2")
    for slide in (0.0, 0.05, 0.1):
        data = _fwd(model, slide)
        dist, direc = link_obstacle_features(model, data, spec)
        # ball surface at 0.1 + slide + 0.05; box face at 0.35
        assert dist[0] == pytest.approx(0.35 - (0.15 + slide), abs=1e-6)
        np.testing.assert_allclose(direc[0], [1.0, 0.0, 0.0], atol=1e-6)
        # the stick (segment from world z 0.8 up, radius 0.01) is above and beside the box
        # (top face at z 0.5, near face at x 0.35): nearest box point is the top near edge
        expected = np.hypot(0.35 - (0.1 + slide), 0.8 - 0.5) - 0.01
        assert dist[1] == pytest.approx(min(expected, 0.5), abs=1e-5)


def test_nearest_point_on_the_link_in_the_base_frame() -> None:
    # base at world z 0.3: the ball (centre x 0.1 + slide) is nearest the box face at its
    # +x pole; the stick is nearest at the bottom of its segment, offset by its radius toward
    # the box's top near edge
    model = _scene()
    spec = arm_feature_spec(model, distmax=0.5)
    for slide in (0.0, 0.08):
        data = _fwd(model, slide)
        dist, direc, point = link_obstacle_geometry(model, data, spec)
        np.testing.assert_allclose(point[0], [0.15 + slide, 0.0, 0.0], atol=1e-6)
        edge = np.array([0.35, 0.0, 0.2])  # box top near edge, base frame
        seg = np.array([0.1 + slide, 0.0, 0.5])
        toward = (edge - seg) / np.linalg.norm(edge - seg)
        np.testing.assert_allclose(point[1], seg + 0.01 * toward, atol=1e-5)
        # point + dist * direction is the obstacle's nearest point
        np.testing.assert_allclose(point[1] + dist[1] * direc[1], edge, atol=1e-5)
        d2, r2 = link_obstacle_features(model, data, spec)
        np.testing.assert_array_equal(d2, dist)
        np.testing.assert_array_equal(r2, direc)


def test_distance_is_capped_and_direction_zero_beyond_range() -> None:
    model = _scene(box_x=0.9)
    spec = arm_feature_spec(model, distmax=0.2)
    dist, direc, point = link_obstacle_geometry(model, _fwd(model), spec)
    np.testing.assert_array_equal(dist, [0.2, 0.2])
    np.testing.assert_array_equal(direc, np.zeros((2, 3)))
    np.testing.assert_array_equal(point, np.zeros((2, 3)))


def test_penetration_is_negative_and_points_to_the_obstacle() -> None:
    model = _scene(box_x=0.27)  # box face at 0.22, ball reaches 0.15 + 0.1 = 0.25
    spec = arm_feature_spec(model, distmax=0.5)
    dist, direc = link_obstacle_features(model, _fwd(model, 0.1), spec)
    assert dist[0] == pytest.approx(-0.03, abs=1e-6)
    np.testing.assert_allclose(direc[0], [1.0, 0.0, 0.0], atol=1e-6)


@pytest.mark.parametrize("yaw", [90.0, -30.0])
def test_features_are_in_the_base_frame(yaw: float) -> None:
    # rotate the whole arm; the box is placed where the link now points, so in the base frame
    # nothing changes
    c, s = np.cos(np.radians(yaw)), np.sin(np.radians(yaw))
    box = (
        f'<geom type="box" size="0.05 0.2 0.2" pos="{0.4 * c} {0.4 * s} 0.3" '
        f'euler="0 0 {yaw}" group="1" contype="2" conaffinity="1"/>'
    )
    model = _scene(base_yaw_deg=yaw, box_x=5.0, extra=box)
    spec = arm_feature_spec(model, distmax=0.5)
    data = _fwd(model, 0.0)
    dist, direc, point = link_obstacle_geometry(model, data, spec)
    assert dist[0] == pytest.approx(0.2, abs=1e-6)
    np.testing.assert_allclose(direc[0], [1.0, 0.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(point[0], [0.15, 0.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(ee_position(data, spec), [0.1, 0.0, 0.1], atol=1e-9)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    world_offset = np.array([0.3, 0.2, 0.5]) - (np.array([0, 0, 0.3]) + rot @ [0.1, 0.0, 0.1])
    np.testing.assert_allclose(goal_offset(data, spec), rot.T @ world_offset, atol=1e-9)


def test_observation_reads_measured_state() -> None:
    model = _scene()
    env = Env(model)
    env.reset(np.array([0.05, 0.0]))
    obs = observe_data(env.model, env.data, arm_feature_spec(model, 0.5), env.qpos_adr, env.dof_adr)
    assert obs.q[0] == pytest.approx(0.05)
    assert obs.obst_dist[0] == pytest.approx(0.15, abs=1e-6)
    assert obs.obst_dir.shape == (2, 3)
    assert obs.obst_point is not None
    np.testing.assert_allclose(obs.obst_point[0], [0.2, 0.0, 0.0], atol=1e-6)


def test_link_distance_jacobian_matches_finite_differences() -> None:
    import mujoco

    from sim.arm.features import arm_feature_spec, link_distance_jacobian, link_obstacle_geometry
    from sim.arm.scenes import scene_from_seed
    from sim.scene import compile_scene

    model = compile_scene(scene_from_seed("arm", 1_000_004))
    data = mujoco.MjData(model)
    spec = arm_feature_spec(model)
    jnt = model.actuator_trnid[:, 0]
    adr, dofs = model.jnt_qposadr[jnt], model.jnt_dofadr[jnt]
    data.qpos[adr] = [0.3, 0.6, 0.9, 0.2, 0.8, 0.1, 0.3]  # leaning over the obstacles
    mujoco.mj_kinematics(model, data)
    geometry = link_obstacle_geometry(model, data, spec)
    near = geometry[0] < spec.distmax
    assert near.sum() >= 3
    jac = link_distance_jacobian(model, data, spec, geometry, dofs)
    assert jac.shape == (spec.n_links, len(jnt)) and np.all(jac[~near] == 0)
    h = 1e-5
    fd = np.zeros_like(jac)
    q0 = data.qpos.copy()
    for k, a in enumerate(adr):
        for sign in (1, -1):
            data.qpos[:] = q0
            data.qpos[a] += sign * h
            mujoco.mj_kinematics(model, data)
            fd[:, k] += sign * link_obstacle_geometry(model, data, spec)[0] / (2 * h)
    np.testing.assert_allclose(jac[near], fd[near], atol=2e-3)
