"""The biped's walk on the task seam: its stricter fall rule, the expert to a held-out goal,
and a tiny datagen -> train -> rollout run through the same commands as the other robots'."""

from __future__ import annotations

import json
from pathlib import Path

import mujoco
import numpy as np

from robopfnn.cli import main
from robopfnn.dataset import Dataset
from sim.env import Env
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


def test_tiny_datagen_train_rollout(tmp_path: Path) -> None:
    data = tmp_path / "data"
    rc = main(["datagen", "--robot", "biped", "--episodes", "1", "--seed", "2",
               "--workers", "1", "--mirror", "-o", str(data)])  # fmt: skip
    assert rc == 0
    ds = Dataset.load(data / "dataset.npz")
    half = ds.n // 2
    assert ds.meta["mirrored"] and ds.n == 2 * half and ds.meta["robot"] == "biped"
    X, _, P = TASK.mirror_rows(ds.X[:half], ds.Y[:half], ds.P[:half], None)
    np.testing.assert_allclose(ds.X[half:], X)
    np.testing.assert_allclose(ds.P[half:], P)
    lay_out = TASK.layouts(None)[1]
    dp = ds.Y[:, lay_out.slice("phase_delta")]
    # the gait clock: 2 pi per 0.6 s cycle, 30 steps of 20 ms
    np.testing.assert_allclose(dp, 2 * np.pi * 0.02 / 0.6, rtol=1e-4)
    model = tmp_path / "b.npz"
    rc = main(["train", str(data / "dataset.npz"), "-o", str(model), "--hidden", "16",
               "--epochs", "1", "--batch-size", "256", "--val-fraction", "0",
               "--device", "cpu"])  # fmt: skip
    assert rc == 0
    out = tmp_path / "r.json"
    rc = main(["rollout", "--robot", "biped", "--seed", "1000000", "--model", str(model),
               "--max-time", "1", "--json", str(out)])  # fmt: skip
    assert rc in (0, 1)
    summary = json.loads(out.read_text())
    assert {"fell", "falls", "reached", "seed"} <= set(summary) and summary["seed"] == 1_000_000
