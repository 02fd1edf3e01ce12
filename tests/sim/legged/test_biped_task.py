"""The biped's walk on the task seam: its stricter fall rule, the expert to a held-out goal,
and a tiny datagen -> train -> rollout run through the same commands as the other robots'."""

from __future__ import annotations

import mujoco
import numpy as np

from sim.env import Env, EnvConfig
from sim.legged.task import LeggedWalkTask
from sim.rollout import run_episode

TASK = LeggedWalkTask("biped")


def _standing(seed: int = 3) -> tuple[object, mujoco.MjData, int]:
    stage = TASK.stage(TASK.scene(seed))
    data = mujoco.MjData(stage.model)
    mujoco.mj_resetDataKeyframe(stage.model, data, 0)
    adr = int(stage.model.jnt_qposadr[stage.model.body_jntadr[stage.spec.base_body]])
    data.qpos[adr : adr + 2] = TASK.scene(seed).start[:2]
    stage.begin(TASK.rollout_config().settings())
    return stage, data, adr


def test_the_fall_rule_reads_the_torsos_tilt_at_0_85() -> None:
    stage, data, adr = _standing()
    # up-axis z = cos(tilt): 0.5 rad -> 0.878 stands, 0.6 rad -> 0.825 has fallen (the
    # quadruped's 0.5 would call both standing)
    for tilt, fell in ((0.0, False), (0.5, False), (0.6, True)):
        data.qpos[adr + 3 : adr + 7] = [np.cos(tilt / 2), 0.0, np.sin(tilt / 2), 0.0]
        mujoco.mj_forward(stage.model, data)
        assert stage.judge(data, stage.observe(data)).fell == fell, tilt


def test_any_body_but_the_feet_on_the_floor_is_a_fall() -> None:
    stage, data, adr = _standing()
    m = stage.model
    mujoco.mj_forward(m, data)
    v = stage.judge(data, stage.observe(data))
    assert not v.fell and not v.floor_contact
    # sink the upright robot into the floor until a body above the feet (an ankle link)
    # touches it: that alone is a fall for the biped, with the torso still upright and high
    for _ in range(40):
        data.qpos[adr + 2] -= 0.005
        mujoco.mj_forward(m, data)
        v = stage.judge(data, stage.observe(data))
        if v.floor_contact:
            break
    assert v.floor_contact and v.fell
    assert data.qpos[adr + 2] > 0.4 * stage.standing_z


def test_the_judge_sees_a_pushed_biped_fall() -> None:
    scene = TASK.scene(3)
    stage = TASK.stage(scene)
    env = Env(stage.model)
    env.reset(np.asarray(scene.q_start))
    stage.begin(TASK.rollout_config().settings())
    obs = stage.observe(env.data)
    assert not stage.judge(env.data, obs).fell
    dof = stage.model.jnt_dofadr[stage.model.body_jntadr[stage.spec.base_body]]
    env.data.qvel[dof] = 1.5  # m/s forward: far beyond the 0.6 N s the expert survives
    verdicts = []
    for _ in range(100):
        env.step(obs.q)
        verdicts.append(stage.judge(env.data, stage.observe(env.data)))
    assert any(v.fell for v in verdicts)


def test_the_expert_walks_a_held_out_scene_to_its_goal() -> None:
    scene = TASK.scene(1_000_001)
    stage = TASK.stage(scene)
    cfg = TASK.rollout_config()
    res = run_episode(scene, stage.expert(cfg.settings()), cfg, stage=stage)
    assert res.success and res.falls == 0, res.summary()
    assert cfg.control_period_s == 0.02


def test_the_shipped_pfnn_rollout_is_deterministic() -> None:
    """Two runs of the shipped biped PFNN on one scene give the same physics to the bit."""
    scene = TASK.scene(1_000_002)
    cfg = TASK.rollout_config()
    runs = []
    for _ in range(2):
        stage = TASK.stage(scene)
        env = Env(stage.model, EnvConfig(control_period_s=cfg.control_period_s))
        env.reset(np.asarray(scene.q_start))
        stage.begin(cfg.settings())
        pol = stage.pfnn()
        obs = stage.observe(env.data)
        pol.reset(obs)
        traj = []
        for _ in range(100):
            env.step(pol.act(obs))
            obs = stage.observe(env.data)
            traj.append(np.array(env.data.qpos))
        runs.append(np.stack(traj))
    np.testing.assert_array_equal(runs[0], runs[1])
    assert not stage.judge(env.data, obs).fell


def test_held_out_scenes_follow_the_bipeds_own_distribution() -> None:
    """The biped's own scenes: the goal 1.5-3 m from the start among 3-5 obstacles (the
    quadruped's: 2-4 m among 3-6), each with a route."""
    for robot, (dlo, dhi), (nlo, nhi) in (("biped", (1.5, 3.0), (3, 5)),
                                          ("quadruped", (2.0, 4.0), (3, 6))):
        task = LeggedWalkTask(robot)
        dist, count = [], []
        for seed in range(1_000_000, 1_000_060):
            sc = task.scene(seed)
            dist.append(float(np.hypot(sc.goal[0] - sc.start[0], sc.goal[1] - sc.start[1])))
            count.append(len(sc.obstacles))
        assert dlo <= min(dist) and max(dist) <= dhi and max(dist) - min(dist) > 0.6 * (dhi - dlo)
        assert nlo == min(count) and max(count) == nhi
