"""The quadruped's walk on the task seam: the judge's fall rule, the expert to a goal, and a
tiny datagen -> train -> rollout run through the same commands as the arm's."""

from __future__ import annotations

import json
from pathlib import Path

import mujoco
import numpy as np
import pytest

from robopfnn.cli import main
from robopfnn.errors import ModelMismatchError
from sim.env import Env
from sim.legged.task import LeggedWalkTask
from sim.rollout import run_episode

TASK = LeggedWalkTask("quadruped")


def test_the_expert_walks_a_held_out_scene_to_its_goal() -> None:
    scene = TASK.scene(1_000_001)
    stage = TASK.stage(scene)
    cfg = TASK.rollout_config()
    res = run_episode(scene, stage.expert(cfg.settings()), cfg, stage=stage)
    assert res.success and res.falls == 0, res.summary()
    assert res.final_error_m < cfg.tolerance_m
    # the time limit scales with the route: a 2-4 m route gets far more than the default
    assert stage.time_limit_s(cfg.settings()) > 25.0


def test_the_judge_sees_a_robot_pushed_over_as_fallen() -> None:
    scene = TASK.scene(3)
    stage = TASK.stage(scene)
    cfg = TASK.rollout_config()
    env = Env(stage.model)
    env.reset(np.asarray(scene.q_start))
    stage.begin(cfg.settings())
    obs = stage.observe(env.data)
    assert not stage.judge(env.data, obs).fell
    # a hard sideways shove on the free joint (a kick): within a second it is down
    dof = stage.model.jnt_dofadr[stage.model.body_jntadr[stage.spec.base_body]]
    env.data.qvel[dof + 1] = 3.0  # m/s sideways
    env.data.qvel[dof + 3] = 25.0  # rad/s about the trunk's x axis
    verdicts = []
    for _ in range(50):
        env.step(obs.q)
        verdicts.append(stage.judge(env.data, stage.observe(env.data)))
    assert any(v.fell for v in verdicts)
    assert not verdicts[0].obstacle_contact


def test_the_fall_rule_reads_the_trunks_tilt_and_height() -> None:
    stage = TASK.stage(TASK.scene(3))
    data = mujoco.MjData(stage.model)
    mujoco.mj_resetDataKeyframe(stage.model, data, 0)
    adr = stage.model.jnt_qposadr[stage.model.body_jntadr[stage.spec.base_body]]
    data.qpos[adr : adr + 2] = TASK.scene(3).start[:2]
    stage.begin(TASK.rollout_config().settings())
    for roll, z, fell in ((0.0, None, False), (1.2, None, True), (0.0, 0.03, True)):
        data.qpos[adr + 3 : adr + 7] = [np.cos(roll / 2), np.sin(roll / 2), 0.0, 0.0]
        if z is not None:
            data.qpos[adr + 2] = z
        mujoco.mj_forward(stage.model, data)
        assert stage.judge(data, stage.observe(data)).fell == fell, (roll, z)


def test_a_model_for_the_arm_is_refused(tmp_path: Path) -> None:
    from robopfnn.models import default_model_path

    stage = TASK.stage(TASK.scene(0))
    with pytest.raises(ModelMismatchError):
        stage.pfnn(default_model_path("arm"))


def test_the_relabelling_expert_reproduces_its_own_commands() -> None:
    """Run alongside another controller that is the expert itself, the relabelling expert
    (its clock set to the driver's phase every step) gives the driver's own targets."""
    from sim.aggregation.relabel import RelabelPolicy

    scene = TASK.scene(5)
    stage = TASK.stage(scene)
    cfg = TASK.rollout_config(max_time_s=4.0)
    step = 2 * np.pi * cfg.control_period_s / stage.walker.period_s()

    class Driver:  # the expert as the "PFNN": its phase is the one its next targets get
        def __init__(self, policy: object) -> None:
            self.policy, self.phase = policy, step

        def reset(self, obs: object) -> None:
            self.policy.reset(obs)  # type: ignore[attr-defined]

        def act(self, obs: object) -> np.ndarray:
            q = self.policy.act(obs)  # type: ignore[attr-defined]
            self.phase = (self.policy.expert.phase + step) % (2 * np.pi)  # type: ignore[attr-defined]
            return np.asarray(q)

    driver, shadow = stage.expert(cfg.settings()), stage.expert(cfg.settings())
    pol = RelabelPolicy(Driver(driver), shadow)
    res = run_episode(scene, pol, cfg, stage=stage, record=True)
    assert res.falls == 0 and len(res.targets) > 100
    gap = np.abs(np.array(pol.labels) - np.array(res.targets)).max(axis=1)
    assert np.median(gap) < 1e-6 and np.percentile(gap, 95) < 1e-6


def test_deploy_dry_run_streams_the_quadruped_pfnn_through_the_bridge(tmp_path: Path) -> None:
    log = tmp_path / "deploy.csv"
    rc = main(["deploy", "--robot", "quadruped", "--dry-run", "--scene-seed", "1000003",
               "--max-seconds", "0.3", "--log", str(log)])  # fmt: skip
    # a dry run holds the base at the start: it judges the stream, not a walk it cannot make
    assert rc == 0
    summary = json.loads(log.with_suffix(".json").read_text())
    assert summary["ticks"] == 15 and summary["torque_off_failed"] == []
    assert summary["reason"] == "max_ticks" and "no walk" in summary["checked"]
    assert "goal_verdict" not in summary
    # a real rig needs a base-state driver, which is refused before any port opens
    rc = main(["deploy", "--robot", "quadruped", "--port", "/dev/null", "--scene-seed",
               "1000003", "--log", str(tmp_path / "real.csv")])  # fmt: skip
    assert rc == 2


def test_the_target_source_needs_a_base_state_for_a_floating_base() -> None:
    from robopfnn.errors import ConfigError
    from sim.deploy import PFNNTargetSource
    from sim.legged.odometry import StandingBase

    stage = TASK.stage(TASK.scene(1_000_003))
    with pytest.raises(ConfigError, match="needs its base state"):
        PFNNTargetSource(stage, stage.pfnn())
    src = PFNNTargetSource(stage, stage.pfnn(), base_state=StandingBase(stage.model))
    q = np.asarray(TASK.scene(1_000_003).q_start)
    out = src(q, np.zeros_like(q))
    assert out is not None and out.shape == q.shape and np.all(np.isfinite(out))


def test_deploy_dry_run_steered_by_a_timeline_ends_with_it(tmp_path: Path) -> None:
    tl = tmp_path / "walk.csv"
    tl.write_text("t,vx,stop\n0,0.1,\n0.2,,true\n")  # ends 2 s after its last row
    log = tmp_path / "deploy.csv"
    rc = main(["deploy", "--robot", "quadruped", "--dry-run", "--commands", str(tl),
               "--log", str(log)])  # fmt: skip
    assert rc == 0
    summary = json.loads(log.with_suffix(".json").read_text())
    assert summary["reason"] == "done"  # the timeline's end, after the 2 s stand-up
    assert summary["ticks"] == 100 + 110
    changes = summary["commands"]["changes"]
    assert [c["t_s"] for c in changes] == [0.0, 0.2] and changes[1]["stop"]
    assert summary["commands"]["watchdog_trips"] == 0 and "goal_verdict" not in summary


@pytest.mark.parametrize(
    ("extra", "says"),
    [
        (["--goal", "1,0"], "takes no --goal"),
        (["--robot", "arm"], "reaches to a --goal"),
    ],
)
def test_deploy_commands_refusals(
    extra: list[str], says: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    tl = tmp_path / "t.json"
    tl.write_text("{}")
    argv = ["deploy", "--robot", "quadruped", "--dry-run", "--commands", str(tl),
            "--log", str(tmp_path / "d.csv"), *extra]  # fmt: skip
    if "--robot" in extra:
        argv = argv[:1] + argv[3:]
    assert main(argv) == 2
    assert says in capsys.readouterr().err
