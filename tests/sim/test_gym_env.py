"""The tasks as Gymnasium environments: the API checker, the judge's reward terms, and the
expert as a policy on the same interface giving the rollout's own result."""

from __future__ import annotations

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")

from gymnasium.utils.env_checker import check_env  # noqa: E402

import sim.gym_env  # noqa: E402
from sim.arm.task import ArmReachTask  # noqa: E402
from sim.registry import task_for  # noqa: E402
from sim.rollout import RolloutConfig, run_episode  # noqa: E402


def test_arm_reach_passes_gymnasiums_checker() -> None:
    env = gymnasium.make("robopfnn/ArmReach-v0")
    check_env(env.unwrapped, skip_render_check=True)
    obs, info = env.reset(seed=1_000_003)
    assert set(obs) >= {"q", "dq", "ee_pos", "goal_offset", "obst_dist", "obst_dir"}
    assert env.action_space.shape == obs["q"].shape
    assert info["scene_seed"] == 1_000_003


def test_make_by_module_path_and_reward_terms_add_up() -> None:
    env = gymnasium.make("sim.gym_env:robopfnn/ArmReach-v0")
    obs, _ = env.reset(seed=7)
    _, reward, terminated, truncated, info2 = env.step(obs["q"])
    terms = info2["reward_terms"]
    assert set(terms) == {"progress", "contact", "fall", "goal"}
    assert reward == pytest.approx(sum(terms.values()))
    # holding still gains (almost) nothing
    assert abs(terms["progress"]) < 0.05 and not terminated and not truncated


def test_the_expert_on_the_gym_interface_matches_the_rollout() -> None:
    seed = 1_000_001
    cfg = RolloutConfig(max_time_s=4.0)
    env = gymnasium.make("robopfnn/ArmReach-v0", config=cfg)
    policy = sim.gym_env.expert_policy(env)
    obs, _ = env.reset(seed=seed)
    steps, done, trunc, info = 0, False, False, {}
    while not (done or trunc):
        obs, _, done, trunc, info = env.step(policy(obs))
        steps += 1
    task = ArmReachTask()
    scene = task.scene(seed)
    stage = task.stage(scene)
    res = run_episode(scene, stage.expert(cfg.settings()), cfg, stage=stage)
    assert info["reached"] == res.reached
    assert steps == res.steps
    np.testing.assert_allclose(info["verdict"]["error_m"], res.final_error_m, atol=1e-12)


def test_quadruped_walk_env_and_its_pfnn_policy_match_the_rollout() -> None:
    seed = 1_000_003
    env = gymnasium.make("robopfnn/QuadrupedWalk-v0")
    check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=seed)
    assert {"x", "pose", "state_q", "state_gyro", "fan"} <= set(obs)
    policy = sim.gym_env.pfnn_policy(env)
    steps, done, trunc, info = 0, False, False, {}
    while not (done or trunc):
        obs, _, done, trunc, info = env.step(policy(obs))
        steps += 1
    # the same episode as the rollout's (whose outcome is pinned in test_shipped_model_pins.py)
    task = task_for("quadruped")
    scene = task.scene(seed)
    stage = task.stage(scene)
    res = run_episode(scene, stage.pfnn(), task.rollout_config(), stage=stage)
    assert info["reached"] and not info["verdict"]["fell"]
    assert (info["reached"], steps) == (res.reached, res.steps)
