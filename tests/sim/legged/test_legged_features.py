"""Legged PFNN features on analytic scenes: ray distances, heights, IMU, trajectory, layout."""

from __future__ import annotations

import math
import time

import mujoco
import numpy as np
import pytest

from sim import robot as robotlib
from sim.legged.features import (
    BaseHistory,
    LeggedFeatureConfig,
    base_pose,
    foot_contacts,
    gravity_in_base,
    gyro,
    joint_state,
    legged_feature_groups,
    legged_feature_spec,
    legged_input,
    legged_input_layout,
    legged_output_layout,
    obstacle_fan,
    root_velocity,
    target_lead,
    terrain_heights,
    trajectory_samples,
)
from sim.legged.route import FloorRoute
from sim.legged.scenes import (
    LeggedScene,
    LeggedSceneConfig,
    compile_legged_scene,
    legged_scene_from_seed,
)
from sim.scene import Obstacle

INFO = robotlib.robot_info("quadruped")
CFG = LeggedFeatureConfig()
HOME_Z = 0.152


def _rot(yaw: float, v: tuple[float, float]) -> tuple[float, float]:
    c, s = math.cos(yaw), math.sin(yaw)
    return (c * v[0] - s * v[1], s * v[0] + c * v[1])


def make(obstacles: tuple[Obstacle, ...], yaw: float = 0.0, goal=(3.0, 0.0)):  # type: ignore[no-untyped-def]
    """A scene at the home pose, with base at the origin facing ``yaw``; the goal is given
    in the base's frame."""
    gx, gy = _rot(yaw, goal)
    sc = LeggedScene("quadruped", obstacles, (gx, gy, 0.0), (), start=(0.0, 0.0, yaw))
    model = compile_legged_scene(sc)
    data = mujoco.MjData(model)
    robotlib.reset_home(model, data)
    return sc, model, data, legged_feature_spec(model, INFO)


def wall_and_post(yaw: float) -> tuple[Obstacle, ...]:
    """A box whose near face is 1.0 m straight ahead, a post whose surface is 0.7 m left."""
    bx, by = _rot(yaw, (1.1, 0.0))
    px, py = _rot(yaw, (0.0, 0.8))
    return (
        Obstacle("box", (bx, by, 0.25), (0.1, 0.3, 0.25), yaw),
        Obstacle("cylinder", (px, py, 0.25), (0.1, 0.25, 0.0)),
    )


@pytest.mark.parametrize("yaw", [0.0, 0.7, -2.5])
def test_ray_fan_reads_exact_distances_and_misses_read_the_range(yaw: float) -> None:
    _, model, data, spec = make(wall_and_post(yaw), yaw)
    ang = CFG.fan_angles()
    ahead, left = int(np.argmin(np.abs(ang))), int(np.argmin(np.abs(ang - math.pi / 2)))
    fan = obstacle_fan(model, data, spec, base_pose(data, spec), CFG)
    assert fan[ahead] == pytest.approx(1.0, abs=1e-9)
    assert fan[left] == pytest.approx(0.7, abs=1e-9)
    others = np.delete(fan, [ahead, left])
    np.testing.assert_array_equal(others, CFG.fan_range_m)


def test_ray_fan_stays_horizontal_on_a_pitched_base() -> None:
    _, model, data, spec = make(wall_and_post(0.0))
    q = np.zeros(4)
    mujoco.mju_axisAngle2Quat(q, np.array([0.0, 1.0, 0.0]), 0.3)
    data.qpos[3:7] = q
    mujoco.mj_kinematics(model, data)
    fan = obstacle_fan(model, data, spec, base_pose(data, spec), CFG)
    assert fan[int(np.argmin(np.abs(CFG.fan_angles())))] == pytest.approx(1.0, abs=1e-9)


def test_rays_ignore_the_robot_itself() -> None:
    _, model, data, spec = make(())  # every ray starts inside the trunk's own geoms
    pose = base_pose(data, spec)
    np.testing.assert_array_equal(obstacle_fan(model, data, spec, pose, CFG), CFG.fan_range_m)
    now = np.array([[0.0, 0.0, 1.0, 0.0]])
    np.testing.assert_allclose(
        terrain_heights(model, data, spec, now, pose, CFG), -HOME_Z, atol=1e-9
    )


@pytest.mark.parametrize("base_z", [HOME_Z, 0.30])
def test_heights_over_a_box_top_and_beside_it(base_z: float) -> None:
    top = 0.3
    _, model, data, spec = make((Obstacle("box", (0.6, 0.0, top / 2), (0.2, 0.2, top / 2), 0.0),))
    data.qpos[2] = base_z
    mujoco.mj_kinematics(model, data)
    samples = np.array(
        [
            [0.6, 0.0, 1.0, 0.0],  # all three rays on the top
            [0.6, 0.25, 1.0, 0.0],  # right ray (y = 0.15) on it, centre and left beside it
            [0.85, 0.0, 0.0, 1.0],  # facing +y: only the left ray (x = 0.75) on it
            [-0.5, 0.0, 1.0, 0.0],  # floor all round
        ]
    )
    h = terrain_heights(model, data, spec, samples, base_pose(data, spec), CFG)
    on, off = top - base_z, -base_z
    np.testing.assert_allclose(
        h, [[on, on, on], [on, off, off], [off, off, on], [off, off, off]], atol=1e-9
    )


def _euler_quat(roll: float, pitch: float, yaw: float) -> np.ndarray:
    out = np.array([1.0, 0.0, 0.0, 0.0])
    for axis, a in (([0, 0, 1.0], yaw), ([0, 1.0, 0], pitch), ([1.0, 0, 0], roll)):
        q, r = np.zeros(4), np.zeros(4)
        mujoco.mju_axisAngle2Quat(q, np.array(axis), a)
        mujoco.mju_mulQuat(r, out, q)
        out = r
    return out


@pytest.mark.parametrize(
    "roll,pitch,yaw", [(0.0, 0.0, 1.0), (0.3, 0.0, 0.0), (0.0, -0.4, 2.0), (0.2, 0.5, -1.0)]
)
def test_gravity_in_the_base_frame_of_a_tilted_base(roll: float, pitch: float, yaw: float) -> None:
    _, model, data, spec = make(())
    data.qpos[3:7] = _euler_quat(roll, pitch, yaw)
    mujoco.mj_kinematics(model, data)
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    # R = Rz(yaw) Ry(pitch) Rx(roll); gravity in the base = R^T (0, 0, -1), yaw-free
    expected = -np.array([-sp, cp * sr, cp * cr])
    np.testing.assert_allclose(gravity_in_base(data, spec), expected, atol=1e-12)
    assert base_pose(data, spec)[2] == pytest.approx(yaw, abs=1e-9)


def test_gyro_matches_a_finite_difference_of_the_orientation() -> None:
    _, model, data, spec = make(())
    data.qpos[3:7] = _euler_quat(0.2, -0.3, 0.8)
    data.qvel[:6] = [0.1, -0.2, 0.05, 0.4, -0.7, 1.1]
    mujoco.mj_forward(model, data)
    r0 = data.xmat[spec.base_body].reshape(3, 3).copy()
    qpos = data.qpos.copy()
    h = 1e-6
    mujoco.mj_integratePos(model, qpos, data.qvel, h)
    d2 = mujoco.MjData(model)
    d2.qpos[:] = qpos
    mujoco.mj_kinematics(model, d2)
    dr = (r0.T @ d2.xmat[spec.base_body].reshape(3, 3) - np.eye(3)) / h  # ~ skew(omega)
    omega = np.array([dr[2, 1], dr[0, 2], dr[1, 0]])
    np.testing.assert_allclose(gyro(model, data, spec), omega, atol=1e-5)


def test_root_velocity_joint_state_and_target_lead() -> None:
    _, model, data, spec = make((), yaw=math.pi / 2)
    data.qvel[:3] = [0.3, 0.1, 0.0]  # world linear velocity of the free joint
    data.qvel[5] = 0.5  # level base: the local z rate is the yaw rate
    data.qvel[spec.dof_adr] = np.linspace(-1, 1, spec.n_joints)
    data.ctrl[:] = data.qpos[spec.qpos_adr] + 0.1
    mujoco.mj_forward(model, data)
    np.testing.assert_allclose(root_velocity(model, data, spec), [0.1, -0.3, 0.5], atol=1e-12)
    q, dq = joint_state(data, spec)
    np.testing.assert_allclose(q, model.key_qpos[0][7:])
    np.testing.assert_allclose(dq, np.linspace(-1, 1, spec.n_joints))
    np.testing.assert_allclose(target_lead(data, spec), 0.1, atol=1e-12)


def test_feet_touch_the_floor_standing_and_not_lifted() -> None:
    _, model, data, spec = make(())
    for _ in range(500):
        mujoco.mj_step(model, data)
    np.testing.assert_array_equal(foot_contacts(data, spec), [1, 1, 1, 1])
    data.qpos[2] += 0.1
    mujoco.mj_forward(model, data)
    np.testing.assert_array_equal(foot_contacts(data, spec), [0, 0, 0, 0])


@pytest.mark.parametrize("yaw", [0.0, 2.0])
def test_trajectory_past_from_history_future_from_route(yaw: float) -> None:
    sc, _, data, spec = make((), yaw)
    route = FloorRoute(sc, 0.112, 0.05)
    dt, v = 1 / 60, 0.2  # sample spacing 1/6 s = 10 control steps
    hist = BaseHistory(dt, CFG.window_s)
    c, s = math.cos(yaw), math.sin(yaw)
    for k in range(-90, 1):  # walking straight at v along yaw, arriving at the origin now
        hist.push(np.array([v * k * dt * c, v * k * dt * s, yaw]))
    traj = trajectory_samples(hist, route, base_pose(data, spec), CFG)
    t = CFG.sample_dt * np.arange(-CFG.n_past, CFG.n_future + 1)
    # the past reaches back 1 s but the history holds 1.5 s: 90 steps ago clamps to 60
    speed = np.where(t < 0, v, CFG.nominal_speed)
    expected = np.column_stack([speed * t, np.zeros(12), np.ones(12), np.zeros(12)])
    np.testing.assert_allclose(traj, expected, atol=1e-9)


def test_a_young_history_repeats_its_oldest_pose() -> None:
    hist = BaseHistory(0.02)
    hist.push(np.array([1.0, 2.0, 0.5]))
    hist.push(np.array([1.1, 2.0, 0.5]))
    np.testing.assert_allclose(
        hist.ago(np.array([1.0, 0.5, 0.02, 0.0]))[:, 0], [1.0, 1.0, 1.0, 1.1]
    )


def test_input_vector_follows_the_layout_and_time_it() -> None:
    sc = legged_scene_from_seed("quadruped", 2, LeggedSceneConfig(terrain_amplitude_m=0.02))
    model = compile_legged_scene(sc)
    data = mujoco.MjData(model)
    robotlib.reset_home(model, data)
    spec = legged_feature_spec(model, INFO)
    route = FloorRoute(model, 0.112, 0.05)
    hist = BaseHistory(0.02)
    hist.push(base_pose(data, spec))
    layout = legged_input_layout(spec.n_joints, CFG)
    x = legged_input(model, data, spec, hist, route, CFG)
    groups = legged_feature_groups(model, data, spec, hist, route, CFG)
    assert x.shape == (layout.size,) and np.all(np.isfinite(x))
    for name, sl in layout.slices().items():
        np.testing.assert_array_equal(x[sl], groups[name])
    assert layout.size == 4 * 12 + 36 + CFG.fan_rays + 9 + 3 * spec.n_joints  # IMU 6, base_vel 3
    out = legged_output_layout(spec.n_joints, len(spec.foot_geoms))
    assert out.names == ("dq_target", "phase_delta", "contacts", "root_vel")
    assert out.size == spec.n_joints + 1 + 4 + 3
    styled = LeggedFeatureConfig(n_styles=3, target_lead=False)
    assert "traj_style" in legged_input_layout(12, styled)
    assert legged_input_layout(12, styled).size == layout.size + 36 - 12
    n = 200
    t0 = time.perf_counter()
    for _ in range(n):
        data.qpos[0] += 1e-6  # a new pose each step, as when walking: no cached route
        mujoco.mj_kinematics(model, data)
        hist.push(base_pose(data, spec))
        legged_input(model, data, spec, hist, route, CFG)
    per = (time.perf_counter() - t0) / n
    print(
        f"legged input ({layout.size} values, terrain, {len(sc.obstacles)} obstacles): "
        f"{per * 1e3:.3f} ms per evaluation"
    )


def test_the_biped_gets_the_same_features_with_its_own_sizes() -> None:
    info = robotlib.robot_info("biped")
    sc = legged_scene_from_seed("biped", 1)
    model = compile_legged_scene(sc)
    data = mujoco.MjData(model)
    robotlib.reset_home(model, data)
    spec = legged_feature_spec(model, info)
    hist = BaseHistory(0.02)
    hist.push(base_pose(data, spec))
    x = legged_input(model, data, spec, hist, FloorRoute(sc, 0.15, 0.05), CFG)
    assert x.shape == (legged_input_layout(model.nu, CFG).size,) and np.all(np.isfinite(x))
    assert len(spec.foot_geoms) == 2
    torso_z = float(data.xpos[spec.base_body][2])
    now = legged_feature_groups(model, data, spec, hist, FloorRoute(sc, 0.15, 0.05), CFG)
    assert now["heights"][3 * CFG.n_past + 1] == pytest.approx(-torso_z, abs=1e-9)


def test_analytic_heights_equal_the_ray_casts() -> None:
    """On plane/box/cylinder scenes the heights come from the primitives at once; they equal
    one mj_ray per point (the fallback) over random poses and samples."""
    import dataclasses

    from sim.legged.task import LeggedWalkTask

    task = LeggedWalkTask("quadruped")
    worst = 0.0
    for seed in (1_000_000, 1_000_001, 7):
        scene = task.scene(seed)
        stage = task.stage(scene)
        m = stage.model
        d = mujoco.MjData(m)
        mujoco.mj_resetDataKeyframe(m, d, 0)
        mujoco.mj_forward(m, d)
        assert stage.spec.height_prims is not None
        rays = dataclasses.replace(stage.spec, height_prims=None)
        rng = np.random.default_rng(seed)
        for _ in range(20):
            pose = np.r_[np.asarray(scene.start[:2]) + rng.normal(0, 1.5, 2), rng.uniform(-3, 3)]
            ang = rng.uniform(-3, 3, 12)
            samples = np.column_stack([rng.normal(0, 1.0, (12, 2)), np.cos(ang), np.sin(ang)])
            fast = terrain_heights(m, d, stage.spec, samples, pose, task.features)
            slow = terrain_heights(m, d, rays, samples, pose, task.features)
            worst = max(worst, float(np.abs(fast - slow).max()))
    assert worst < 1e-12
