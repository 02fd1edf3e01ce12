"""A user's arm goal: its witness posture turned towards the goal, as a person would reach."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from sim.arm.goals import default_scene, goal_witness, scene_for_goal, turned_to
from sim.robot import EE_SITE
from sim.scene import Scene, compile_scene


def _ee(model: mujoco.MjModel, q: np.ndarray) -> np.ndarray:
    data = mujoco.MjData(model)
    data.qpos[model.jnt_qposadr[model.actuator_trnid[:, 0]]] = q
    mujoco.mj_kinematics(model, data)
    return data.site_xpos[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, EE_SITE)].copy()


@pytest.mark.parametrize("azimuth_deg", [0.0, 90.0, -120.0, 160.0, 178.0])
def test_the_witness_turns_the_arm_towards_the_goal(azimuth_deg: float) -> None:
    """Behind the base too: the pan turns towards the goal (up to where its servo can be
    sent) and the shoulder does not fold back over the top, the least change from home
    would give (shoulder lift -1.5 to -1.9 rad for goals behind)."""
    home = np.asarray(default_scene().q_start)
    a = math.radians(azimuth_deg)
    goal = np.array([0.25 * math.cos(a), 0.25 * math.sin(a), 0.15])
    model = compile_scene(Scene("arm", (), tuple(goal), tuple(home)))
    q = goal_witness(model, goal, home)
    assert q is not None
    assert np.linalg.norm(_ee(model, q) - goal) < 0.005
    lo, hi = model.actuator_ctrlrange[0]
    assert abs(q[0] - np.clip(a, lo, hi)) < 0.35, q
    assert q[1] > -0.8, q  # leaning forward or a little back, not folded over the shoulder
    start = turned_to(model, goal, home)
    assert start is not None and lo <= start[0] <= hi
    # a start already facing the goal is not turned
    facing = turned_to(model, _ee(model, start), start)
    assert facing is not None and abs(facing[0] - start[0]) < 1e-9


def test_a_goal_behind_the_base_draws_obstacles_clear_of_the_turned_posture() -> None:
    scene = scene_for_goal("arm", (-0.27, 0.03, 0.18), obstacles=5, seed=11)
    assert abs(scene.q_goal[0]) > 2.0  # swung round
    model = compile_scene(scene)
    assert np.linalg.norm(_ee(model, np.asarray(scene.q_goal)) - scene.goal) < 0.005
