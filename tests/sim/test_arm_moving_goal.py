"""The arm following a goal that moves (``ArmStage.move_goal``, :mod:`sim.arm.follow`).

On a held-out scene the shipped PFNN and the expert reach the scene's goal, then a second goal
drawn in that scene by the scenes' own goal sampler (:func:`sim.arm.scenes.draw_scene_goal`);
the reach is judged from the end effector's recorded positions. A goal that never moves, or
that moves only into a refusal, leaves the run step for step the plain rollout's. Goals inside
an obstacle, out of reach or below the floor are refused and leave the stage as it was.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pytest

from robopfnn.cli import main
from robopfnn.command.goals import GoalTimeline, write_goal_timeline
from robopfnn.errors import ConfigError
from sim.arm import features as feats
from sim.arm.expert import solve_position_ik
from sim.arm.follow import MAX_TRAVEL_M, follow_goals
from sim.arm.planner import JointPlanner
from sim.arm.scenes import SceneConfig, draw_scene_goal
from sim.arm.viewer import GoalViewer, draggable_goal_model
from sim.env import Env
from sim.registry import task_for
from sim.rollout import run_episode

SEED = 1_000_002
"""A held-out scene (seeds from 1,000,000 are never trained on)."""
MOVE_S = 3.0
"""When the goal moves [s] (the scene's own goal takes the shipped PFNN 2.1 s)."""
HOLD_S = 3.6
"""How long the second goal holds [s] (times are whole control steps of 40 ms)."""


@pytest.fixture(scope="module")
def arm() -> dict[str, Any]:
    task = task_for("arm")
    scene = task.scene(SEED)
    first = np.asarray(scene.goal)
    second, _ = draw_scene_goal(scene, np.random.default_rng(SEED), first,
                                max_travel_m=MAX_TRAVEL_M)  # fmt: skip
    return {"task": task, "scene": scene, "settings": task.rollout_config().settings(),
            "second": second}  # fmt: skip


def _policy(arm: dict[str, Any], stage: Any, controller: str) -> Any:
    return stage.pfnn() if controller == "pfnn" else stage.expert(arm["settings"])


@pytest.mark.parametrize("controller", ["pfnn", "expert"])
def test_the_arm_reaches_a_goal_then_the_goal_it_moves_to(
    arm: dict[str, Any], controller: str
) -> None:
    scene, settings, second = arm["scene"], arm["settings"], arm["second"]
    first = np.asarray(scene.goal)
    assert SceneConfig().min_goal_travel <= np.linalg.norm(second - first) <= MAX_TRAVEL_M
    stage = arm["task"].stage(scene)
    timeline = GoalTimeline([(0.0, first), (MOVE_S, second)], MOVE_S + HOLD_S)
    run = follow_goals(stage, _policy(arm, stage, controller), timeline, settings, 60.0)
    assert run.t[-1] == pytest.approx(MOVE_S + HOLD_S)  # the timeline's end, not the 60 s
    err = np.linalg.norm(run.ee - np.where((run.t < MOVE_S - 1e-9)[:, None], first, second),
                         axis=1)  # fmt: skip
    tol = settings.tolerance_m
    for seg, during in zip(run.segments, (run.t < MOVE_S - 1e-9, run.t >= MOVE_S - 1e-9),
                           strict=True):  # fmt: skip
        hit = np.flatnonzero(during & (err < tol))
        assert len(hit), f"{controller}: goal {seg.goal} not reached (closest {err[during].min()})"
        assert seg.reached_s == pytest.approx(run.t[hit[0]] - seg.start_s)
        assert seg.obstacle_contact_steps == 0
    assert [s.goal for s in run.segments] == [tuple(first), tuple(second)]
    assert err[-1] < tol  # it stays at the second goal
    assert np.array_equal(stage.goal, second) and stage.scene.goal == tuple(second)


@pytest.mark.parametrize("controller", ["pfnn", "expert"])
def test_a_goal_that_never_moves_gives_the_plain_rollout_step_for_step(
    arm: dict[str, Any], controller: str
) -> None:
    task, scene, settings = arm["task"], arm["scene"], arm["settings"]
    plain_stage = task.stage(scene)
    plain = run_episode(scene, _policy(arm, plain_stage, controller), task.rollout_config(),
                        stage=plain_stage, record=True)  # fmt: skip
    stage = task.stage(scene)
    same = GoalTimeline([(0.0, scene.goal), (1.0, scene.goal)])  # repeating the goal in force
    run = follow_goals(stage, _policy(arm, stage, controller), same, settings, plain.time_s)
    assert len(run.targets) == plain.steps
    assert np.array_equal(run.targets, np.asarray(plain.targets))  # bit for bit
    assert len(run.segments) == 1 and run.segments[0].reached_s == pytest.approx(plain.time_s)


@pytest.mark.parametrize(
    ("point", "says"),
    [
        ("obstacle", r"^goal \(.*\) is inside obstacle 0 \(.* at \(.*\)\)$"),
        ((2.0, 0.0, 0.2), r"^goal \(2, 0, 0.2\) is out of the arm's reach: its end effector "
                          r"cannot get within 5 mm of it$"),
        ((0.2, 0.0, -0.05), r"^goal \(0.2, 0, -0.05\) is below the floor \(z < 0\)$"),
        ((0.2, np.nan, 0.1), r"^malformed goal"),
    ],
)  # fmt: skip
def test_a_goal_moved_into_an_obstacle_out_of_reach_or_below_the_floor_is_refused(
    arm: dict[str, Any], point: Any, says: str
) -> None:
    scene = arm["scene"]
    stage = arm["task"].stage(scene)
    policy = stage.pfnn()
    guide, future = stage.guide, policy.controller.builder.future_fn
    body_pos = stage.model.body_pos.copy()
    where = scene.obstacles[0].pos if point == "obstacle" else point
    with pytest.raises(ConfigError, match=says):
        stage.move_goal(where)
    assert stage.scene == scene and np.array_equal(stage.goal, scene.goal)
    assert stage.guide is guide and policy.controller.builder.future_fn == future
    assert np.array_equal(stage.model.body_pos, body_pos)


def test_a_refused_move_leaves_the_run_that_of_a_goal_that_never_moved(
    arm: dict[str, Any],
) -> None:
    task, scene, settings = arm["task"], arm["scene"], arm["settings"]
    seconds = 2.0
    stage = task.stage(scene)
    still = follow_goals(stage, stage.pfnn(), GoalTimeline([(0.0, scene.goal)]), settings, seconds)
    stage = task.stage(scene)
    blocked = GoalTimeline([(0.0, scene.goal), (0.4, scene.obstacles[0].pos)])
    run = follow_goals(stage, stage.pfnn(), blocked, settings, seconds)
    assert np.array_equal(run.targets, still.targets)
    ((t, goal, why),) = run.refused
    assert t == pytest.approx(0.4) and goal == scene.obstacles[0].pos and "inside obstacle 0" in why
    assert len(run.segments) == 1


def test_a_moved_goal_is_where_features_reset_guide_and_policies_see_it(
    arm: dict[str, Any],
) -> None:
    scene, settings, second = arm["scene"], arm["settings"], arm["second"]
    stage = arm["task"].stage(scene)
    pfnn, expert = stage.pfnn(), stage.expert(settings)
    env = Env(stage.model)
    env.reset(np.asarray(scene.q_start))
    stage.move_goal(second, env.data)
    assert np.array_equal(feats.goal_world(env.data, stage.spec), second)  # at once
    env.reset(np.asarray(scene.q_start))
    assert np.array_equal(feats.goal_world(env.data, stage.spec), second)  # and after a reset
    base = stage.guide.base_pos + stage.guide.base_rot @ stage.guide.goal
    assert np.allclose(base, second, atol=1e-12)
    assert pfnn.controller.builder.future_fn == stage.guide.future
    assert np.array_equal(expert.expert.goal, second) and expert.expert.guide is stage.guide
    # the witness reaches the goal and is free (the IK from it stays put; the planner's check)
    witness = np.asarray(stage.scene.q_goal)
    assert JointPlanner(stage.model).free(witness)
    data = mujoco.MjData(stage.model)
    data.qpos[stage.qpos_adr] = witness
    mujoco.mj_kinematics(stage.model, data)
    assert np.linalg.norm(data.site_xpos[stage.spec.ee_site] - second) < 0.005
    assert solve_position_ik(stage.model, second, witness) is not None


class _DraggingHandle:
    """A stand-in for ``launch_passive``'s handle whose user drags the goal marker to
    ``to`` at ``at_s`` [s] of simulated time (the viewer applies a drag in ``sync``)."""

    def __init__(self, model: Any, data: Any, mocap: int, drags: list[tuple[float, Any]]) -> None:
        self.data, self.mocap, self.drags = data, mocap, list(drags)
        self.texts: list[Any] = []
        self.seen: list[tuple[float, np.ndarray]] = []
        """Where the marker was at each sync [s, m], before the user's drag."""

    def sync(self) -> None:
        self.seen.append((float(self.data.time), self.data.mocap_pos[self.mocap].copy()))
        while self.drags and self.data.time >= self.drags[0][0] - 1e-9:
            self.data.mocap_pos[self.mocap] = self.drags.pop(0)[1]

    def set_texts(self, texts: Any) -> None:
        self.texts.append(texts)

    def is_running(self) -> bool:
        return True

    def close(self) -> None:
        pass


def test_dragging_the_viewers_marker_moves_the_goal_and_a_refused_drag_snaps_back(
    arm: dict[str, Any],
) -> None:
    task, scene, settings, second = arm["task"], arm["scene"], arm["settings"], arm["second"]
    stage = task.stage(scene, draggable_goal_model(scene))
    mocap = int(stage.model.body_mocapid[stage.model.site_bodyid[stage.spec.goal_site]])
    drags = [(1.0, scene.obstacles[0].pos), (1.6, second)]
    handles: list[_DraggingHandle] = []

    def launch(model: Any, data: Any) -> _DraggingHandle:
        handles.append(_DraggingHandle(model, data, mocap, drags))
        return handles[-1]

    viewer = GoalViewer(stage, realtime=False, launch=launch)
    run = follow_goals(stage, stage.expert(settings), viewer, settings, 3.5,
                       on_frame=viewer.frame, keep_going=viewer.running)  # fmt: skip
    ((t, _, why),) = run.refused
    assert t == pytest.approx(1.0) and "inside obstacle 0" in why
    assert [s.goal for s in run.segments] == [scene.goal, tuple(second)]
    assert run.segments[1].start_s == pytest.approx(1.6) and run.segments[1].reached_s
    at = {round(t, 2): pos for t, pos in handles[0].seen}
    assert np.array_equal(at[1.04], scene.obstacles[0].pos)  # where the user left it
    assert np.array_equal(at[1.08], scene.goal)  # put back on the goal in force
    shown = [t[3] for t in handles[0].texts]
    assert any(why in v for v in shown)  # the refusal's reason was on the overlay
    assert shown[-1].startswith(" ".join(f"{v:+.3f}" for v in second))  # then the new goal
    assert why not in shown[-1] and "Ctrl+right-drag" in shown[-1]


def test_headless_play_follows_a_goal_file(arm: dict[str, Any], tmp_path: Path) -> None:
    scene, second = arm["scene"], arm["second"]
    goals = tmp_path / "goals.json"
    write_goal_timeline(GoalTimeline([(0.0, scene.goal), (MOVE_S, second)], MOVE_S + HOLD_S),
                        goals)  # fmt: skip
    out = tmp_path / "run.json"
    rc = main(["play", "--robot", "arm", "--headless", "--expert", "--seed", str(SEED),
               "--goals", str(goals), "--json", str(out)])  # fmt: skip
    s = json.loads(out.read_text())
    assert rc == 0 and s["goals"] == s["goals_reached"] == 2 and s["refused"] == []
    assert s["seconds"] == pytest.approx(MOVE_S + HOLD_S) and s["controller"] == "expert"
    assert [seg["start_s"] for seg in s["segments"]] == [0.0, MOVE_S]
    assert len(s["trace"]["t"]) == len(s["trace"]["goal_x"]) > 0


def test_headless_play_refuses_a_goal_file_with_a_blocked_goal(
    arm: dict[str, Any], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    scene = arm["scene"]
    goals = tmp_path / "goals.json"
    write_goal_timeline(GoalTimeline([(0.0, scene.goal), (2.0, scene.obstacles[0].pos)]), goals)
    rc = main(["play", "--robot", "arm", "--headless", "--seed", str(SEED), "--goals",
               str(goals)])  # fmt: skip
    err = capsys.readouterr().err
    assert rc == 2 and f"{goals}: goals[1] (t=2 s): goal (" in err and "inside obstacle 0" in err


def test_play_refuses_goals_for_a_robot_steered_by_commands(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    goals = write_goal_timeline(GoalTimeline([(0.0, (0.2, 0.0, 0.1))]), tmp_path / "g.json")
    assert main(["play", "--robot", "quadruped", "--headless", "--goals", str(goals)]) == 2
    assert "--goals moves a goal; the quadruped takes --commands" in capsys.readouterr().err
