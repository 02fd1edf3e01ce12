"""The navigation-field guide: signed distances, routes around obstacles, future points."""

from __future__ import annotations

import numpy as np
import pytest

from robopfnn.controller import (
    ArmFeatureConfig,
    ArmInputBuilder,
    arm_input_layout,
    feature_config_for,
    future_trajectory,
)
from robopfnn.errors import ConfigError
from sim.arm.expert import Expert
from sim.arm.guide import GuideConfig, GuideField, _geom_sdf
from sim.arm.scenes import scene_from_seed
from sim.arm.task import ArmExpertPolicy as ExpertPolicy
from sim.rollout import RolloutConfig, run_episode
from sim.scene import Obstacle, Scene, compile_scene

HOME_EE = np.array([0.0, 0.0, 0.457])


def _scene(obstacles: tuple[Obstacle, ...], goal: tuple[float, float, float]) -> Scene:
    base = scene_from_seed("arm", 1_000_002)
    return Scene("arm", obstacles, goal, base.q_start)


def test_signed_distance_matches_the_obstacle_geometry() -> None:
    import mujoco

    obstacles = (
        Obstacle("box", (0.2, 0.1, 0.15), (0.03, 0.05, 0.04), yaw=0.7),
        Obstacle("cylinder", (-0.15, 0.2, 0.1), (0.04, 0.06, 0.0)),
        Obstacle("sphere", (0.1, -0.2, 0.25), (0.05, 0.0, 0.0)),
    )
    model = compile_scene(_scene(obstacles, (0.2, 0.2, 0.3)))
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    world = model.geom_bodyid == 0
    geoms = [g for g in range(model.ngeom) if model.geom_group[g] == 1 and world[g]]
    assert len(geoms) == 3
    rng = np.random.default_rng(0)
    for g, ob in zip(geoms, obstacles, strict=True):
        pts = np.asarray(ob.pos) + rng.uniform(-0.12, 0.12, (200, 3))
        ours = _geom_sdf(model, data, g, pts)
        ref = np.array([ob.distance_to_point(p) for p in pts])
        np.testing.assert_allclose(ours, ref, atol=1e-6)  # MJCF rounds sizes


def test_empty_scene_route_is_the_straight_line_and_ends_at_the_goal() -> None:
    goal = (0.25, -0.1, 0.2)
    field = GuideField(compile_scene(_scene((), goal)))
    poly = field.path(HOME_EE, 2.0)
    np.testing.assert_allclose(poly[-1], goal, atol=1e-12)
    length = np.linalg.norm(np.diff(poly, axis=0), axis=1).sum()
    straight = np.linalg.norm(np.asarray(goal) - HOME_EE)
    np.testing.assert_allclose(length, straight, rtol=1e-9)  # pulled taut: the straight line
    # every point lies within a cell of the straight segment
    d = np.asarray(goal) - HOME_EE
    s = np.clip((poly - HOME_EE) @ d / (d @ d), 0, 1)
    off = np.linalg.norm(poly - (HOME_EE + s[:, None] * d), axis=1)
    assert off.max() < 2 * field.cfg.cell_m


def test_route_bends_around_a_wall_and_keeps_clear() -> None:
    # a wide wall between a point in front of the arm and a goal behind it
    start = np.array([0.3, 0.0, 0.2])
    goal = (0.12, 0.0, 0.2)
    wall = Obstacle("box", (0.21, 0.0, 0.2), (0.01, 0.12, 0.12))
    field = GuideField(compile_scene(_scene((wall,), goal)))
    poly = field.path(start, 3.0)
    np.testing.assert_allclose(poly[-1], goal, atol=1e-12)
    clear = np.array([wall.distance_to_point(p) for p in poly])
    assert clear.min() > field.cfg.closed_m
    length = np.linalg.norm(np.diff(poly, axis=0), axis=1).sum()
    assert length > 1.5 * np.linalg.norm(np.asarray(goal) - start)
    # the field falls along the route
    vals = [field.value(p) for p in poly]
    assert np.all(np.diff(vals) < 1e-9)


def test_routes_are_no_longer_than_the_tree_and_follow_it_from_anywhere() -> None:
    scene = scene_from_seed("arm", 1_000_003)
    field = GuideField(compile_scene(scene))
    rng = np.random.default_rng(1)
    for _ in range(20):
        p = np.array([*rng.uniform(-0.3, 0.3, 2), rng.uniform(0.05, 0.4)])
        poly = field.path(p)
        np.testing.assert_allclose(poly[0], p)
        np.testing.assert_allclose(poly[-1], field.goal, atol=1e-12)
        length = np.linalg.norm(np.diff(poly, axis=0), axis=1).sum()
        # pulling taut only shortens the chain (whose cost-to-go bounds its length)
        node = field._entry_node(p)
        if node is not None:
            pos = field.origin + field.cfg.cell_m * np.array(np.unravel_index(node, field.shape))
            assert length <= np.linalg.norm(pos - p) + field.field.ravel()[node] + 1e-9
        assert length >= np.linalg.norm(field.goal - p) - 1e-9


def test_future_points_are_spaced_at_nominal_speed_and_stop_at_the_goal() -> None:
    goal = (0.2, 0.15, 0.25)
    field = GuideField(compile_scene(_scene((), goal)))
    cfg = ArmFeatureConfig(guide="field")
    dt = 0.04
    far = field.future(HOME_EE, np.asarray(goal) - HOME_EE, dt, cfg)
    assert far.shape == (cfg.n_samples, 3)
    step = cfg.nominal_speed * dt * cfg.stride
    gaps = np.linalg.norm(np.diff(np.vstack([np.zeros(3), far]), axis=0), axis=1)
    np.testing.assert_allclose(gaps, step, rtol=0.05)
    # the straight guide agrees in an empty scene
    straight = future_trajectory(HOME_EE, np.asarray(goal) - HOME_EE, dt, ArmFeatureConfig())
    np.testing.assert_allclose(far, straight, atol=1e-9)
    near_ee = np.asarray(goal) + np.array([0.03, 0.0, 0.0])
    near = field.future(near_ee, np.asarray(goal) - near_ee, dt, cfg)
    np.testing.assert_allclose(near[-1], np.asarray(goal) - near_ee, atol=1e-9)


def test_field_is_deterministic() -> None:
    model = compile_scene(scene_from_seed("arm", 1_000_005))
    a, b = GuideField(model), GuideField(model)
    np.testing.assert_array_equal(a.field, b.field)


def test_enclosed_goal_and_bad_config_are_refused() -> None:
    goal = (0.2, 0.0, 0.2)
    cage = Obstacle("sphere", goal, (0.08, 0.0, 0.0))
    with pytest.raises(ConfigError, match="enclosed"):
        GuideField(compile_scene(_scene((cage,), goal)))
    with pytest.raises(ConfigError, match="margin_m"):
        GuideConfig(margin_m=0.005, closed_m=0.01)


def test_layout_names_the_guide_and_the_builder_needs_its_function() -> None:
    cfg = ArmFeatureConfig(guide="field")
    layout = arm_input_layout(7, 7, cfg)
    assert "guide_future" in layout.names and "traj_future" not in layout.names
    assert feature_config_for(layout).guide == "field"
    assert feature_config_for(arm_input_layout(7, 7)).guide == "straight"
    with pytest.raises(ConfigError, match="future_fn"):
        ArmInputBuilder(7, 7, 0.04, cfg)


def test_guided_expert_goes_around_a_wall() -> None:
    goal = np.array([0.05, 0.22, 0.12])
    wall = Obstacle("box", (0.17, 0.13, 0.09), (0.02, 0.02, 0.09), yaw=-0.6)
    scene = _scene((wall,), tuple(goal))
    model = compile_scene(scene)
    cfg = RolloutConfig(max_time_s=10.0)
    expert = Expert(model, goal, cfg.control_period_s, guide=GuideField(model))
    res = run_episode(scene, ExpertPolicy(expert), cfg, model=model)
    assert res.success, res.summary()
    assert expert.fallbacks == 0
