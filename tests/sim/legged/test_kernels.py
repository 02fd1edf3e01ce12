"""The compiled legged feature loops (sim.legged.kernels) against their numpy versions.

Each function of the route and the features runs once with the kernels and once with
``kernels.AVAILABLE`` off (the numpy code a machine without numba runs), on random queries in
held-out-style scenes, including points inside grown footprints, far outside the scene and
histories younger than their window."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from sim.legged import kernels
from sim.legged.features import (
    BaseHistory,
    LeggedFeatureConfig,
    foot_contacts,
    legged_feature_groups,
    obstacle_fan,
    terrain_heights,
    trajectory_samples,
)
from sim.legged.route import FloorRoute
from sim.legged.task import LeggedWalkTask

pytestmark = pytest.mark.skipif(not kernels.AVAILABLE, reason="numba is not installed")


def both(monkeypatch: pytest.MonkeyPatch, fn, *args):  # type: ignore[no-untyped-def]
    """``fn(*args)`` with the kernels, then with the numpy versions."""
    fast = fn(*args)
    with monkeypatch.context() as m:
        m.setattr(kernels, "AVAILABLE", False)
        slow = fn(*args)
    return fast, slow


@pytest.mark.parametrize("seed", [1_000_000, 1_000_001, 1_000_002, 5])
def test_route_queries_equal_the_numpy_route(seed: int, monkeypatch: pytest.MonkeyPatch) -> None:
    task = LeggedWalkTask("quadruped")
    route = task.stage(task.scene(seed)).route
    rng = np.random.default_rng(seed)
    kinds = {"straight": 0, "detour": 0, "inside": 0}
    for p in np.concatenate([rng.uniform(-3, 3, (150, 2)), rng.uniform(-30, 30, (10, 2))]):
        (pts, length), (pts0, length0) = both(monkeypatch, route._route, p)
        np.testing.assert_allclose(pts, pts0, rtol=0, atol=1e-12)
        assert length == pytest.approx(length0, abs=1e-12) or (
            math.isinf(length) and math.isinf(length0)
        )
        kinds["straight" if len(pts) == 2 else "detour"] += 1
        kinds["inside"] += bool(len(route._inside_which(p)))
    assert all(kinds.values()), kinds  # every branch of the query was taken


def test_route_without_obstacles_is_straight(monkeypatch: pytest.MonkeyPatch) -> None:
    from sim.scene import Scene

    route = FloorRoute(Scene("quadruped", (), (2.0, 1.0, 0.0), ()), 0.1, 0.05)
    (pts, length), (pts0, length0) = both(monkeypatch, route._route, np.array([-1.0, 0.0]))
    np.testing.assert_array_equal(pts, pts0)
    assert length == length0 == pytest.approx(math.hypot(3.0, 1.0))


@pytest.mark.parametrize("yaw_limit", [None, 1.0, 0.2])
def test_future_samples_equal_the_numpy_future(
    yaw_limit: float | None, monkeypatch: pytest.MonkeyPatch
) -> None:
    task = LeggedWalkTask("quadruped")
    scene = task.scene(1_000_003)
    route = task.stage(scene).route
    rng = np.random.default_rng(3)
    for _ in range(100):
        pose = np.r_[rng.uniform(-3, 3, 2), rng.uniform(-4, 4)]
        speed = rng.choice([0.0, 0.25, 5.0])  # 5 m/s runs past the goal: samples held there
        (a, b), (a0, b0) = both(monkeypatch, route.future, pose, 6, 1 / 6, speed, yaw_limit)
        np.testing.assert_allclose(a, a0, rtol=0, atol=1e-12)
        np.testing.assert_allclose(b, b0, rtol=0, atol=1e-12)
    # at the goal the route has zero length: the facing holds the heading
    goal_pose = np.r_[route.goal, 0.3]
    (a, b), (a0, b0) = both(monkeypatch, route.future, goal_pose, 6, 1 / 6, 0.25, yaw_limit)
    np.testing.assert_allclose(a, a0, atol=1e-12)
    np.testing.assert_allclose(b, np.tile([1.0, 0.0], (6, 1)), atol=1e-12)


def _scene_data(seed: int) -> tuple:  # type: ignore[type-arg]
    task = LeggedWalkTask("quadruped")
    scene = task.scene(seed)
    stage = task.stage(scene)
    data = mujoco.MjData(stage.model)
    mujoco.mj_resetDataKeyframe(stage.model, data, 0)
    mujoco.mj_forward(stage.model, data)
    return task, scene, stage, data


def test_heights_and_fan_equal_the_numpy_versions(monkeypatch: pytest.MonkeyPatch) -> None:
    task, scene, stage, data = _scene_data(1_000_004)
    cfg = task.features
    rng = np.random.default_rng(4)
    for _ in range(50):
        pose = np.r_[np.asarray(scene.start[:2]) + rng.normal(0, 1.5, 2), rng.uniform(-3, 3)]
        ang = rng.uniform(-3, 3, 12)
        samples = np.column_stack([rng.normal(0, 1.0, (12, 2)), np.cos(ang), np.sin(ang)])
        args = (stage.model, data, stage.spec, samples, pose, cfg)
        h, h0 = both(monkeypatch, terrain_heights, *args)
        np.testing.assert_allclose(h, h0, rtol=0, atol=1e-12)
        f, f0 = both(monkeypatch, obstacle_fan, stage.model, data, stage.spec, pose, cfg)
        np.testing.assert_allclose(f, f0, rtol=0, atol=1e-12)


def test_a_ray_starting_inside_an_obstacle_falls_back_to_mj_ray() -> None:
    """With the probe below an obstacle's top, over it, the kernel declines (as the numpy
    version does) and the rays go to ``mj_ray``, which reads through to the floor."""
    _, scene, stage, data = _scene_data(1_000_004)
    ob = scene.obstacles[0]
    base_z = float(data.xpos[stage.spec.base_body][2])
    z0 = ob.pos[2] + ob.size[2] - 0.01  # just below the top: the ray starts inside
    cfg = LeggedFeatureConfig(probe_m=z0 - base_z)
    pose = np.array([ob.pos[0], ob.pos[1], 0.0])
    samples = np.tile([0.0, 0.0, 1.0, 0.0], (12, 1))
    prims = stage.spec.height_prims
    assert prims is not None
    assert prims.tops(np.tile(pose[:2], (36, 1)), z0) is None
    out = np.empty((12, 3))
    assert not kernels.sample_heights(
        samples, pose, cfg.side_m, z0, cfg.probe_m, cfg.drop_m, prims.plane_z, prims.box_pos,
        prims.box_rot, prims.box_half, prims.cyl_pos, prims.cyl_radius, prims.cyl_half,
        prims.cyl_cap, out,
    )  # fmt: skip
    h = terrain_heights(stage.model, data, stage.spec, samples, pose, cfg)
    assert h[0, 1] == pytest.approx(-base_z, abs=1e-6)  # mj_ray from inside: the floor


@pytest.mark.parametrize("pushes", [1, 5, 200])
def test_past_samples_equal_history_in_the_root_frame(
    pushes: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    rng = np.random.default_rng(pushes)
    hist = BaseHistory(0.02, 1.0)
    for _ in range(pushes):
        hist.push(np.r_[rng.normal(0, 1, 2), rng.uniform(-4, 4)])
    task, _, stage, _ = _scene_data(1_000_005)
    pose = np.r_[rng.normal(0, 1, 2), rng.uniform(-4, 4)]
    s, s0 = both(monkeypatch, trajectory_samples, hist, stage.route, pose, task.features)
    np.testing.assert_allclose(s, s0, rtol=0, atol=1e-12)


def test_the_whole_input_equals_the_numpy_input(monkeypatch: pytest.MonkeyPatch) -> None:
    """A walking episode's inputs (the PFNN driving) with and without the kernels."""
    from sim.env import Env, EnvConfig

    task = LeggedWalkTask("quadruped")
    scene = task.scene(1_000_006)
    stage = task.stage(scene)
    env = Env(stage.model, EnvConfig(control_period_s=0.02))
    env.reset(np.asarray(scene.q_start))
    stage.begin(task.rollout_config().settings())
    policy = stage.pfnn()
    obs = stage.observe(env.data)
    policy.reset(obs)
    hist = BaseHistory(0.02, task.features.window_s)
    worst = 0.0
    for _ in range(100):
        env.step(policy.act(obs))
        obs = stage.observe(env.data)
        hist.push(obs.pose)
        g, g0 = both(
            monkeypatch, legged_feature_groups, stage.model, env.data, stage.spec, hist,
            stage.route, stage.features,
        )  # fmt: skip
        assert g.keys() == g0.keys()
        worst = max(worst, max(float(np.abs(g[k] - g0[k]).max()) for k in g))
        f, f0 = both(monkeypatch, foot_contacts, env.data, stage.spec)
        np.testing.assert_array_equal(f, f0)
        v, v0 = both(monkeypatch, stage.judge, env.data, obs)
        assert v == v0
    assert worst < 1e-12


@pytest.mark.parametrize("robot", ["quadruped", "biped"])
def test_the_judge_equals_the_python_judge_on_a_fallen_robot(
    robot: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Tipped over onto the floor and into an obstacle: every contact class shows, the same
    with and without the kernel."""
    from sim.env import Env, EnvConfig

    task = LeggedWalkTask(robot)
    scene = task.scene(1_000_007)
    stage = task.stage(scene)
    env = Env(stage.model, EnvConfig(control_period_s=0.02))
    env.reset(np.asarray(scene.q_start))
    stage.begin(task.rollout_config().settings())
    d = env.data
    ob = scene.obstacles[0]
    seen = set()
    for tilt in np.linspace(0.0, math.pi, 7):
        for at_obstacle in (False, True):
            env.reset(np.asarray(scene.q_start))
            if at_obstacle:
                d.qpos[:2] = ob.pos[0] - ob.size[0] - 0.05, ob.pos[1]
            d.qpos[3:7] = math.cos(tilt / 2), math.sin(tilt / 2), 0.0, 0.0
            d.qpos[2] = 0.12
            mujoco.mj_forward(stage.model, d)
            obs = stage.observe(d)
            v, v0 = both(monkeypatch, stage.judge, d, obs)
            assert v == v0
            f, f0 = both(monkeypatch, foot_contacts, d, stage.spec)
            np.testing.assert_array_equal(f, f0)
            seen |= {k for k in ("obstacle_contact", "floor_contact", "fell") if getattr(v, k)}
    assert {"floor_contact", "fell"} <= seen
