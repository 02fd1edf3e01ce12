"""Steering a legged robot by commands: the loop of ``play``, its judgement, and ``play`` itself."""

from __future__ import annotations

import json
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from robopfnn.cli import main
from robopfnn.command.command import Command
from robopfnn.command.sources import KEY_UP, CommandSource, KeyboardSource, TimelineSource
from robopfnn.command.timeline import write_timeline
from robopfnn.command.watchdog import CommandWatchdog
from sim.legged.guide import CommandGuide
from sim.play import ViewerSession, overlay_lines
from sim.registry import task_for
from sim.steer import SteerRun, command_errors, judged_steps, measured_velocity, run_commands


def _quadruped() -> tuple[Any, Any, Any]:
    task = task_for("quadruped")
    stage = task.stage(task.command_scene(0))
    return task, stage, task.rollout_config().settings()


def test_guide_future_converges_to_a_straight_commanded_walk() -> None:
    """Standing still under a constant command, the blend's target reaches the command and the
    last future sample lies where that speed carries the body in the horizon."""
    g = CommandGuide(6, 1 / 6, 0.02, 0.25, 1.0)
    g.set_command(Command(0.2, 0.0, 0.0))
    for _ in range(200):
        g.set_command(Command(0.2, 0.0, 0.0))
        pts, facing = g.future(np.zeros(3), 6, 1 / 6, 0.25)
    assert g.velocity_command(np.zeros(3)) == pytest.approx((0.2, 0.0))
    # measured speed 0 (the pose never moves): the samples start slow and end at the target
    assert np.all(np.diff(pts[:, 0]) > 0) and np.allclose(pts[:, 1], 0.0)
    assert np.allclose(facing, [[1.0, 0.0]] * 6)
    assert pts[-1, 0] < 0.2 * 1.0  # less than a full second at the commanded speed


def test_expert_follows_a_two_command_timeline() -> None:
    _, stage, settings = _quadruped()
    source = TimelineSource(
        [(0.0, Command(0.15, 0.0, 0.0)), (3.0, Command(0.1, 0.0, 0.5))], duration_s=6.0
    )
    run = run_commands(stage, stage.expert(settings), source, settings, 10.0)
    assert run.t[-1] == pytest.approx(6.0)  # the timeline's end stops it
    assert run.changes == pytest.approx([0.0, 3.0])
    assert not run.fell.any()
    err = command_errors(run, stage.period_s())
    assert err["judged_steps"] > 50
    assert err["velocity_error_mps"] < 0.04 and err["yaw_rate_error_radps"] < 0.1
    keep = judged_steps(run, stage.period_s())
    assert not keep[(run.t > 3.0) & (run.t <= 4.0)].any()  # the settle after a change


def test_measured_velocity_of_a_drawn_circle() -> None:
    """A pose moving on a circle at 0.2 m/s and 0.5 rad/s reads as exactly that."""
    dt, n = 0.02, 300
    t = np.arange(1, n + 1) * dt
    yaw = 0.5 * t
    r = 0.2 / 0.5
    pose = np.stack([r * np.sin(yaw), r * (1 - np.cos(yaw)), yaw], axis=1)
    e = np.zeros(n)
    run = SteerRun(dt, t, np.tile([0.2, 0.0, 0.5], (n, 1)), pose, e, e.astype(bool),
                   e.astype(bool))  # fmt: skip
    vel, ok = measured_velocity(run, 0.6)
    assert ok.sum() == n - 2 * 15
    # the chord of the window is slightly shorter than the arc: 0.2 * sinc
    assert vel[ok, 0] == pytest.approx(0.2 * np.sin(0.15) / 0.15, rel=1e-6)
    assert vel[ok, 1] == pytest.approx(0.0, abs=1e-9)
    assert vel[ok, 2] == pytest.approx(0.5)


class _FakeViewer:
    """What ``launch_passive`` returns, as far as the session uses it."""

    def __init__(self) -> None:
        self.texts: list[Any] = []
        self.syncs = 0
        self.locked = False

    @contextmanager
    def lock(self) -> Any:
        self.locked = True
        try:
            yield
        finally:
            self.locked = False

    def set_texts(self, texts: Any) -> None:
        # the binding's set_texts waits for the render thread, which needs the lock first
        assert not self.locked, "set_texts under the viewer's lock never returns"
        self.texts.append(texts)

    def sync(self) -> None:
        self.syncs += 1

    def is_running(self) -> bool:
        return True

    def close(self) -> None:
        pass


def _viewer_run(press_at: int | None) -> tuple[SteerRun, ViewerSession, _FakeViewer]:
    _, stage, settings = _quadruped()
    viewer = _FakeViewer()
    keys = KeyboardSource(stage.command_ranges())
    session = ViewerSession(keys, stage.spec.base_body, None, realtime=False,
                            launch=lambda m, d, key_callback: viewer)  # fmt: skip
    frames = [0]

    def frame(model: Any, data: Any) -> None:
        if frames[0] == press_at:
            session.keys.put(KEY_UP)  # as the viewer's key callback does
        frames[0] += 1
        session.frame(model, data)

    policy = stage.expert(settings)
    session.policy = policy
    run = run_commands(stage, policy, keys, settings, 0.6, on_frame=frame,
                       on_command=session.command, keep_going=session.running,
                       record=True)  # fmt: skip
    return run, session, viewer


def test_a_key_press_changes_the_next_steps_trajectory() -> None:
    """A key taken while step k is shown is in the input of the very next action."""
    k = 10
    quiet, _, _ = _viewer_run(None)
    pressed, session, viewer = _viewer_run(k)
    pairs = zip(quiet.observations, pressed.observations, strict=True)
    same = [np.array_equal(a.x, b.x) for a, b in pairs]
    assert all(same[:k]) and not same[k]
    assert quiet.commanded[k - 1, 0] == 0.0 and pressed.commanded[k, 0] > 0.0
    assert viewer.syncs == len(pressed.t) + 1
    labels, values = viewer.texts[-1][2:]
    assert labels.startswith("command") and "m/s" in values.splitlines()[0]
    assert session.keyboard.message.startswith("vx +")


def test_overlay_names_stop_and_phase() -> None:
    labels, values = overlay_lines(Command(stop=True), (0.1, 0.0, -0.2), 1.5, "trot-slow", "")
    assert labels.split("\n") == ["command", "measured", "phase", "style", "keys"]
    lines = values.split("\n")
    assert lines[0] == "stop" and lines[1].startswith("+0.10 m/s") and lines[2] == "1.50 rad"
    assert lines[3] == "trot-slow"


class _SilentAfter(CommandSource):
    """Speaks a command until ``quiet_s``, then nothing."""

    def __init__(self, cmd: Command, quiet_s: float) -> None:
        self.cmd, self.quiet_s = cmd, quiet_s

    def poll(self, t_s: float) -> Command | None:
        return self.cmd if t_s < self.quiet_s else None


def test_a_silent_source_stops_the_robot_after_the_watchdogs_timeout() -> None:
    _, stage, settings = _quadruped()
    source = _SilentAfter(Command(0.15, 0.0, 0.0), 1.0)
    run = run_commands(stage, stage.expert(settings), source, settings, 2.0,
                       watchdog=CommandWatchdog(0.3))  # fmt: skip
    vx = run.commanded[:, 0]
    assert np.all(vx[run.t <= 1.0 + 0.3 - 1e-6] == 0.15)  # the gap holds the last command
    assert np.all(vx[run.t >= 1.3 + 0.02 + 1e-6] == 0.0)
    assert run.watchdog_trips == 1 and not run.fell.any()


def test_headless_play_on_a_timeline_file(tmp_path: Path) -> None:
    tl = tmp_path / "walk.json"
    steps = [(0.0, Command(0.12, 0.0, 0.0)), (2.0, Command(0.1, 0.0, -0.4))]
    write_timeline(TimelineSource(steps, duration_s=4.0), tl)
    out = tmp_path / "run.json"
    rc = main(["play", "--headless", "--expert", "--commands", str(tl), "--json", str(out),
               "--plot", str(tmp_path / "run.png")])  # fmt: skip
    assert rc == 0
    s = json.loads(out.read_text())
    assert s["robot"] == "quadruped" and s["controller"] == "expert" and not s["fell"]
    assert s["seconds"] == pytest.approx(4.0) and s["command_changes"] == 2
    assert s["commands"] == f"timeline {tl}" and s["floor"] == "an open floor"
    assert s["velocity_error_mps"] < 0.05
    assert len(s["trace"]["t"]) == len(s["trace"]["vx_commanded"]) == 40
    assert (tmp_path / "run.png").stat().st_size > 1000


@pytest.mark.parametrize(
    ("argv", "says"),
    [
        (["--headless", "--commands", "keyboard"], "needs the viewer"),
        (["--robot", "arm", "--headless", "--commands", "walk.json"], "takes no velocity commands"),
        (["--video", "x.mp4"], "headless"),
    ],
)
def test_play_refusals(
    argv: list[str], says: str, capsys: pytest.CaptureFixture[str], tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
) -> None:  # fmt: skip
    monkeypatch.chdir(tmp_path)
    assert main(["play", *argv]) == 2
    assert says in capsys.readouterr().err
