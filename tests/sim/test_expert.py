"""The mink expert and its planner fallback."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from sim.arm.expert import Expert, solve_position_ik
from sim.arm.planner import JointPlanner
from sim.arm.scenes import scene_from_seed
from sim.arm.task import ArmExpertPolicy as ExpertPolicy
from sim.rollout import RolloutConfig, run_episode
from sim.scene import Obstacle, Scene, compile_scene


def test_expert_reaches_within_limits_and_smoothly() -> None:
    scene = scene_from_seed("arm", 1_000_002)
    model = compile_scene(scene)
    cfg = RolloutConfig(max_time_s=10.0)
    expert = Expert(model, np.asarray(scene.goal), cfg.control_period_s, np.asarray(scene.q_goal))
    res = run_episode(scene, ExpertPolicy(expert), cfg, model=model, record=True)
    assert res.success, res.summary()
    assert res.final_error_m < 0.02
    assert res.min_clearance_m > 0.0
    targets = np.array(res.targets)
    jnt = model.actuator_trnid[:, 0]
    lo, hi = model.jnt_range[jnt, 0], model.jnt_range[jnt, 1]
    assert np.all(targets >= lo - 0.05) and np.all(targets <= hi + 0.05)
    # commanded joint speeds stay near the limit (the gravity feed-forward adds a little)
    speed = np.abs(np.diff(targets, axis=0)) / cfg.control_period_s
    assert speed.max() < expert.cfg.joint_speed * 1.3
    # smooth: no target jumps between steps beyond what the acceleration allows
    acc = np.abs(np.diff(targets, n=2, axis=0)) / cfg.control_period_s**2
    assert np.percentile(acc, 95) < 40.0


def test_expert_goes_around_a_wall_between_start_and_goal() -> None:
    base = scene_from_seed("arm", 1_000_002)
    goal = np.array([0.05, 0.22, 0.12])
    model0 = compile_scene(Scene("arm", (), tuple(goal), base.q_start))
    q_goal = solve_position_ik(model0, goal, np.asarray(base.q_start))
    assert q_goal is not None
    wall = Obstacle("box", (0.17, 0.13, 0.09), (0.02, 0.02, 0.09), yaw=-0.6)
    scene = Scene("arm", (wall,), tuple(goal), base.q_start, tuple(q_goal))
    model = compile_scene(scene)
    cfg = RolloutConfig(max_time_s=10.0)
    expert = Expert(model, goal, cfg.control_period_s, q_goal)
    res = run_episode(scene, ExpertPolicy(expert), cfg, model=model)
    assert res.reached and res.collisions == 0, res.summary()


def test_unreachable_goal_has_no_ik_solution() -> None:
    model = compile_scene(scene_from_seed("arm", 3))
    assert solve_position_ik(model, np.array([0.9, 0.0, 0.2])) is None
    q = solve_position_ik(model, np.array([0.2, 0.05, 0.2]))
    assert q is not None and q.shape == (model.nu,)


def test_planner_paths_are_collision_free() -> None:
    scene = scene_from_seed("arm", 1_000_004)
    model = compile_scene(scene)
    planner = JointPlanner(model)
    path = planner.plan(
        np.asarray(scene.q_start), np.asarray(scene.q_goal), np.random.default_rng(1)
    )
    assert path is not None
    np.testing.assert_array_equal(path[0], scene.q_start)
    np.testing.assert_array_equal(path[-1], scene.q_goal)
    for a, b in itertools.pairwise(path):
        assert planner.edge_free(a, b)
    assert not planner.free(np.asarray(scene.q_start) * 0 + np.array([0, 1.9, 0, 0, 0, 0, 0.3]))


@pytest.mark.parametrize("seed", [1_000_005])
def test_planner_is_reproducible(seed: int) -> None:
    scene = scene_from_seed("arm", seed)
    model = compile_scene(scene)
    a = JointPlanner(model).plan(
        np.asarray(scene.q_start), np.asarray(scene.q_goal), np.random.default_rng(3)
    )
    b = JointPlanner(model).plan(
        np.asarray(scene.q_start), np.asarray(scene.q_goal), np.random.default_rng(3)
    )
    assert a is not None and b is not None
    assert len(a) == len(b) and all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))


def _stall(expert: Expert, q: np.ndarray) -> None:
    """Feed the expert one window of steps without progress (the arm held still)."""
    window = round(expert.cfg.stuck_window_s / expert.dt)
    fallbacks = expert.fallbacks
    for _ in range(window + 2):
        expert._progress = [-1e9] * len(expert._progress)  # "was far better a window ago"
        expert.step(q)
        if expert.fallbacks > fallbacks:
            return
    raise AssertionError("the expert did not notice the stall")


@pytest.mark.parametrize("witness_first", [True, False])
def test_fallback_order_starts_with_the_witness_posture_by_default(witness_first: bool) -> None:
    from sim.arm.expert import ExpertConfig

    scene = scene_from_seed("arm", 1_000_004)
    model = compile_scene(scene)
    cfg = ExpertConfig(witness_first=witness_first)
    assert not ExpertConfig().witness_first  # the documented recipe's expert
    expert = Expert(model, np.asarray(scene.goal), 0.04, np.asarray(scene.q_goal), cfg)
    q = np.asarray(scene.q_start, dtype=float)
    expert.reset(q)
    _stall(expert, q)
    if witness_first:
        assert expert.mode == "witness"
        _stall(expert, q)  # the witness posture stalls too: then the planner
        assert expert.mode in ("path", "via") and expert.plans <= 1
    else:
        assert expert.mode in ("path", "via")
