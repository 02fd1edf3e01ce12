"""The character runtime: its loop on a synthetic model whose outputs are known, the refusals of
models that are not a character's, and a tiny model trained on real walks steered forward and
round both ways."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from robopfnn.command.command import STOP, Command
from robopfnn.command.sources import TimelineSource
from robopfnn.errors import ModelMismatchError
from robopfnn.motion.character import Character, CharacterConfig
from robopfnn.motion.character_run import judge_run, measured_velocity, run_character
from robopfnn.motion.character_spec import character_spec
from robopfnn.pfnn.modelfile import load_model
from tests.core.character_models import (
    FPS,
    POSE,
    constant_output,
    synthetic_model,
    tiny_trained_model,
)


def test_root_integrates_the_predicted_motion_and_phase_advances() -> None:
    ch = Character(synthetic_model(constant_output((0.03, 0.01, 0.02), phase_delta=0.2)))
    x, y, yaw = 0.0, 0.0, 0.0
    for _ in range(40):
        ch.step(Command(1.0))
        x += 0.03 * math.cos(yaw) - 0.01 * math.sin(yaw)  # the step in the frame at t
        y += 0.03 * math.sin(yaw) + 0.01 * math.cos(yaw)
        yaw += 0.02
    assert ch.root_xy == pytest.approx([x, y], abs=1e-5)
    assert ch.yaw == pytest.approx(0.8, abs=1e-5)
    assert ch.phase == pytest.approx(math.fmod(40 * 0.2, 2 * math.pi), abs=1e-4)


def test_the_pose_is_the_prediction_in_the_world() -> None:
    ch = Character(synthetic_model(), CharacterConfig(joint_smooth=1.0))
    ch.step(STOP)
    c, s = math.cos(ch.yaw), math.sin(ch.yaw)
    want = POSE @ np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]]) + [*ch.root_xy, 0.0]
    assert ch.world_joints() == pytest.approx(want, abs=1e-6)


def test_past_samples_are_where_the_root_was() -> None:
    ch = Character(synthetic_model(constant_output((0.02, 0.0, 0.0))))
    for _ in range(40):
        ch.step(Command(0.6))
    x = ch._input(*ch.blended_future())
    pos = x[ch._in["traj_pos"]].reshape(-1, 2)
    # offsets -30, -25, ..., 0 frames back: 0.02 m a frame behind, on the line
    assert pos[:7, 0] == pytest.approx(0.02 * np.arange(-30, 1, 5), abs=1e-6)
    assert pos[:7, 1] == pytest.approx(0.0, abs=1e-9)


def test_the_blend_moves_the_future_towards_the_command() -> None:
    # the network predicts a future standing still; the command asks for 1 m/s ahead
    still = constant_output((0.0, 0.0, 0.0))
    still[-20:-10] = 0.0
    ch = Character(synthetic_model(still), CharacterConfig(correct=1.0))  # the demo's blend
    ch.step(STOP)
    for _ in range(30):
        ch.trajectory.set_command(Command(1.0))
    want, _ = ch.trajectory.future()
    got, _ = ch.blended_future()
    assert np.all(got[:, 0] > 1e-3) and np.all(got[:, 0] < want[:, 0])
    assert np.all(np.diff(got[:, 0]) > 0)  # ever further ahead
    # the last step between samples is the desired one: the far future is the command's
    assert got[-1, 0] - got[-2, 0] == pytest.approx(want[-1, 0] - want[-2, 0])
    plain = Character(synthetic_model(still), CharacterConfig(correct=0.0))
    plain.trajectory.target, plain.trajectory.current = ch.trajectory.target, ch.trajectory.current
    assert plain.blended_future()[0] == pytest.approx(want)


def test_a_turn_command_turns_the_future_and_picks_the_gait_by_speed() -> None:
    ch = Character(synthetic_model())
    for _ in range(30):
        ch.step(Command(0.8, 0.0, 0.8))
    pos, dirs = ch.blended_future()
    assert pos[-1, 1] > 0.05 and dirs[-1, 1] > 0.05  # left of straight ahead, facing left
    assert ch.labels["gait"].argmax() == ch.spec.vocab["gait"].index("walk")
    for _ in range(60):
        ch.step(STOP)
    assert ch.labels["gait"].argmax() == ch.spec.vocab["gait"].index("idle")


class _ResetAt(TimelineSource):
    """A timeline that asks for a reset before frame ``frame``, as the keyboard's R does."""

    def __init__(self, frame: int) -> None:
        super().__init__([(0.0, Command(1.0))], 3.0)
        self.frame, self.asked = frame, 0

    def take_reset(self) -> bool:
        self.asked += 1
        return self.asked == self.frame + 1


def test_a_reset_puts_the_character_back_and_keep_going_ends_the_run() -> None:
    ch = Character(synthetic_model(constant_output((0.03, 0.0, 0.0))))
    run = run_character(ch, _ResetAt(30), 3.0)
    x = run.root[:, 0]
    assert x[29] == pytest.approx(30 * 0.03, abs=1e-5)
    assert x[30] == pytest.approx(x[0], abs=1e-6) and x[-1] > x[29]
    frames: list[int] = []
    source = TimelineSource([(0.0, Command(1.0))], 3.0)
    run = run_character(ch, source, 3.0, on_frame=lambda c: frames.append(1),
                        keep_going=lambda: len(frames) < 5)  # fmt: skip
    assert len(run.t) == 5


def test_judge_reports_sliding_bones_and_command_errors() -> None:
    # root 0.03 m a frame ahead = 0.9 m/s against 0.9 m/s asked; the foot predicted down while
    # it travels with the root: it slides 0.03 m a frame
    ch = Character(synthetic_model(constant_output((0.03, 0.0, 0.0))))
    run = run_character(ch, TimelineSource([(0.0, Command(0.9))], 4.0), 4.0)
    j = judge_run(run, ch.spec)
    assert j["foot_sliding_network_median_m_per_frame"] == pytest.approx(0.03, abs=1e-6)
    assert j["foot_sliding_median_m_per_frame"] < 0.03  # the foot IK holds it while it can
    assert j["mocap_foot_sliding_median_m_per_frame"] == 0.001
    assert j["speed_error_median_mps"] == pytest.approx(0.0, abs=1e-6)
    assert j["yaw_rate_error_median_radps"] == pytest.approx(0.0, abs=1e-6)
    assert j["bone_length_error_max_m"] == pytest.approx(0.0, abs=1e-6)
    assert not j["diverged"] and j["frames"] == round(4.0 * FPS)


def test_a_stretched_or_exploding_pose_is_reported() -> None:
    y = constant_output()
    y[9 + 2] = 0.2  # the foot 15 cm above where the mocap has it: the shin stretches
    run = run_character(Character(synthetic_model(y)), TimelineSource([(0.0, STOP)], 1.0), 1.0)
    j = judge_run(run, Character(synthetic_model(y)).spec)
    assert j["bone_length_error_max_m"] > 0.1 and not j["diverged"]
    y[9 + 2] = 5.0  # far outside every foot height of the mocap
    ch = Character(synthetic_model(y))
    assert judge_run(run_character(ch, TimelineSource([(0.0, STOP)], 1.0), 1.0), ch.spec)[
        "diverged"
    ]


def test_robot_and_other_models_are_refused() -> None:
    with pytest.raises(ModelMismatchError, match="model is for robot 'biped', not a mocap"):
        character_spec(synthetic_model(robot="biped"))
    with pytest.raises(ModelMismatchError, match="the dog is a quadruped"):
        character_spec(synthetic_model(), "dog")
    bare = synthetic_model()
    object.__setattr__(bare, "train_config", {})
    with pytest.raises(ModelMismatchError, match="carries no character skeleton"):
        character_spec(bare)


@pytest.fixture(scope="module")
def walker(shared_mocap: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("walker")
    tiny_trained_model(shared_mocap, out)
    return out / "model.npz"


def _median_velocity(model_path: Path, cmd: Command) -> np.ndarray:
    ch = Character(load_model(model_path))
    run = run_character(ch, TimelineSource([(0.0, cmd)], 6.0), 6.0)
    assert not judge_run(run, ch.spec)["diverged"]
    v, ok = measured_velocity(run)
    return np.median(v[ok & (run.t > 2.0)], axis=0)


def test_a_model_trained_on_walks_walks_where_it_is_steered(walker: Path) -> None:
    fwd = _median_velocity(walker, Command(1.0))
    assert 0.6 < fwd[0] < 1.6 and abs(fwd[2]) < 0.15  # the walks go 1.1-1.3 m/s
    left = _median_velocity(walker, Command(0.8, 0.0, 0.6))
    right = _median_velocity(walker, Command(0.8, 0.0, -0.6))
    assert left[0] > 0.5 and right[0] > 0.5
    assert left[2] > 0.1 and right[2] < -0.1


def test_runtime_settings_are_chosen_and_kept_in_the_model(tmp_path: Path) -> None:
    from robopfnn.motion.character_tune import tune_runtime, with_runtime
    from robopfnn.pfnn.modelfile import save_model

    model = synthetic_model(constant_output((0.02, 0.0, 0.0)))
    best, rows = tune_runtime(model, range(3), seconds=3.0, choices=(0.2, 0.5))
    assert [r["joint_smooth"] for r in rows] == [0.2, 0.5] and best["joint_smooth"] in (0.2, 0.5)
    tuned = load_model(save_model(with_runtime(model, {"joint_smooth": 0.2}, "test"),
                                  tmp_path / "m.npz"))  # fmt: skip
    spec = character_spec(tuned)
    assert spec.runtime == {"joint_smooth": 0.2}
    assert Character(tuned).cfg.joint_smooth == 0.2  # the model's choice is the default
    assert Character(tuned, CharacterConfig(joint_smooth=0.7)).cfg.joint_smooth == 0.7
    assert Character(model).cfg.joint_smooth == 0.5  # none chosen: the demo's
