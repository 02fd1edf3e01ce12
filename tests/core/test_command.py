"""Commands, their ranges, the sources, timeline files, the watchdog and the trajectory blend."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from robopfnn.command.command import STOP, Command, CommandRanges
from robopfnn.command.sources import (
    KEY_DOWN,
    KEY_LEFT,
    KEY_SPACE,
    KEY_UP,
    GamepadSource,
    KeyboardSource,
    TimelineSource,
    random_timeline,
)
from robopfnn.command.timeline import read_timeline, write_timeline
from robopfnn.command.trajectory import (
    BlendConfig,
    CommandTrajectory,
    blend_shares,
    integrate_body,
)
from robopfnn.command.watchdog import CommandWatchdog
from robopfnn.errors import ConfigError

QUAD = CommandRanges(0.25, 0.1, 0.0, 1.0, 0.4, ("trot-normal", "trot-slow", "walk-slow"))


# --- ranges -------------------------------------------------------------------------------


def test_forward_limit_falls_with_the_turn() -> None:
    assert QUAD.forward_limit(0.0) == pytest.approx(0.25)
    assert QUAD.forward_limit(0.5) == pytest.approx(0.25 * (1 - 0.4 * 0.5))
    assert QUAD.forward_limit(-1.0) == pytest.approx(0.15)


def test_check_names_every_value_outside() -> None:
    with pytest.raises(ConfigError) as e:
        QUAD.check(Command(0.3, 0.1, 1.5, "gallop"))
    msg = str(e.value)
    assert "style 'gallop'" in msg and "yaw_rate 1.5" in msg
    assert "vx 0.3 m/s is above 0.15 while turning at 1.5 rad/s" in msg
    assert "vy 0.1 m/s: this robot's gait takes no sideways step" in msg
    assert QUAD.check(Command(0.2, 0.0, 0.2)) == Command(0.2, 0.0, 0.2)
    assert QUAD.problems(Command(0.5, 0.0, 0.0, stop=True)) == []


def test_clamp_moves_into_the_ranges_with_a_word() -> None:
    c, words = QUAD.clamp(Command(0.4, 0.2, -2.0, "trot-slow"))
    assert c == Command(0.15, 0.0, -1.0, "trot-slow")
    assert len(words) == 3
    c, words = QUAD.clamp(Command(-0.3, 0.0, 0.0))
    assert c.vx == pytest.approx(-0.1) and "backward" in words[0]
    assert QUAD.clamp(Command(0.1)) == (Command(0.1), [])


def test_a_command_refuses_nan() -> None:
    with pytest.raises(ConfigError, match="finite"):
        Command(math.nan)


# --- the blend ----------------------------------------------------------------------------


def test_blend_shares_by_hand() -> None:
    # 1 - (1 - k/4) ** 0.5 for k = 1..4, and ** 2
    assert blend_shares(4, 0.5) == pytest.approx([1 - 0.75**0.5, 1 - 0.5**0.5, 0.5, 1.0])
    assert blend_shares(4, 2.0) == pytest.approx([1 - 0.5625, 0.75, 1 - 0.0625, 1.0])


def test_integrate_body_straight_and_circle() -> None:
    pts, dirs = integrate_body(np.array([[0.2, 0.0, 0.0]] * 3), 0.5)
    assert pts == pytest.approx(np.array([[0.1, 0], [0.2, 0], [0.3, 0]]))
    assert dirs == pytest.approx(np.array([[1.0, 0.0]] * 3))
    # a quarter circle of radius v / w = 0.5 m in 1 s: ends at (0.5, 0.5) facing +y
    w = math.pi / 2
    pts, dirs = integrate_body(np.array([[0.5 * w, 0.0, w]]), 1.0, substeps=200)
    assert pts[0] == pytest.approx([0.5, 0.5], abs=1e-5)
    assert dirs[0] == pytest.approx([0.0, 1.0], abs=1e-9)
    # sideways: the body's left is the world's +y while it faces +x
    pts, _ = integrate_body(np.array([[0.0, 0.1, 0.0]]), 1.0)
    assert pts[0] == pytest.approx([0.0, 0.1])


def test_trajectory_blends_current_towards_command_by_hand() -> None:
    cfg = BlendConfig(velocity_smooth=1.0, turn_smooth=1.0, current_tau_s=0.0, substeps=1,
                      current_from="measured")  # fmt: skip
    tr = CommandTrajectory(2, 0.5, 0.02, cfg)
    tr.measure(np.array([0.1, 0.0, 0.0]))  # tau 0: the current motion is the measurement
    tr.set_command(Command(0.3, 0.0, 0.0))
    # shares (bias 0.5, n 2): 1 - 0.5 ** 0.5, 1
    s1 = 1 - 0.5**0.5
    v = tr.velocities()
    assert v[:, 0] == pytest.approx([0.1 + s1 * 0.2, 0.3])
    pts, _ = tr.future()
    assert pts[:, 0] == pytest.approx([0.5 * v[0, 0], 0.5 * v[0, 0] + 0.15])
    assert pts[:, 1] == pytest.approx([0.0, 0.0])


def test_the_desired_current_motion_lags_the_target() -> None:
    """By default the samples start from the target low-passed over ``current_tau_s``, and a
    measurement changes nothing."""
    cfg = BlendConfig(velocity_smooth=1.0, turn_smooth=1.0, current_tau_s=0.1)
    tr = CommandTrajectory(3, 1 / 3, 0.02, cfg)
    a = 1 - math.exp(-0.02 / 0.1)
    tr.set_command(Command(0.2, 0.0, 0.5))
    tr.measure(np.array([1.0, 1.0, 1.0]))
    assert tr.current == pytest.approx([0.2 * a, 0.0, 0.5 * a])
    tr.set_command(Command(0.2, 0.0, 0.5))
    assert tr.current == pytest.approx([0.2 * (1 - (1 - a) ** 2), 0.0, 0.5 * (1 - (1 - a) ** 2)])
    assert tr.velocities()[-1] == pytest.approx([0.2, 0.0, 0.5])  # the last sample: the target
    with pytest.raises(ConfigError, match="current_from"):
        BlendConfig(current_from="odometry")


def test_target_smoothing_per_step() -> None:
    tr = CommandTrajectory(6, 1 / 6, 0.02, BlendConfig(velocity_smooth=0.9, turn_smooth=0.5))
    tr.set_command(Command(0.2, 0.0, 1.0))
    assert tr.target == pytest.approx([0.18, 0.0, 0.5])
    tr.set_command(Command(0.2, 0.0, 1.0))
    assert tr.target == pytest.approx([0.198, 0.0, 0.75])
    tr.set_command(STOP)
    assert tr.target == pytest.approx([0.0198, 0.0, 0.375])


def test_turn_command_bends_the_future_left() -> None:
    tr = CommandTrajectory(6, 1 / 6, 0.02)
    for _ in range(20):
        tr.set_command(Command(0.2, 0.0, 0.8))
        tr.measure(np.array([0.2, 0.0, 0.0]))
    pts, dirs = tr.future()
    assert np.all(np.diff(pts[:, 0]) > 0) and np.all(pts[1:, 1] > 0)
    yaw = np.arctan2(dirs[:, 1], dirs[:, 0])
    assert np.all(np.diff(yaw) > 0) and yaw[-1] < 0.8  # turning, less than a full second's worth


# --- sources ------------------------------------------------------------------------------


def test_timeline_holds_each_command_until_the_next() -> None:
    src = TimelineSource([(1.0, Command(0.1)), (3.0, Command(0.0, 0.0, 0.5))], 5.0)
    assert src.poll(0.5) == STOP
    assert src.poll(1.0) == Command(0.1)
    assert src.poll(2.99) == Command(0.1)
    assert src.poll(3.0).yaw_rate == 0.5
    assert not src.finished(4.9) and src.finished(5.0)
    with pytest.raises(ConfigError, match="strictly increasing"):
        TimelineSource([(1.0, STOP), (1.0, STOP)])
    with pytest.raises(ConfigError, match="after its last"):
        TimelineSource([(1.0, STOP)], 1.0)


def test_random_timeline_is_seeded_and_in_range() -> None:
    a = random_timeline(QUAD, np.random.default_rng(7), 60.0, "trot-slow")
    b = random_timeline(QUAD, np.random.default_rng(7), 60.0, "trot-slow")
    assert a.times == b.times and a.commands == b.commands
    a.check(QUAD)
    assert a.duration_s == 60.0 and len(a.commands) >= 12
    assert {c.style for c in a.commands} == {"trot-slow"}
    kinds = {("stop" if c.stop else "turn" if c.vx == 0 else "walk") for c in a.commands[1:]}
    assert {"turn", "walk"} <= kinds


def test_keyboard_steps_clamps_and_stops() -> None:
    kb = KeyboardSource(QUAD)
    assert kb.poll(0.0) == STOP
    kb.press(KEY_UP)
    assert kb.poll(0.0) == Command(0.0625, 0.0, 0.0)
    for _ in range(6):
        kb.press(ord("W"))
    assert kb.poll(0.0).vx == pytest.approx(0.25) and "at the limit" in kb.message
    kb.press(KEY_LEFT)
    assert kb.poll(0.0).yaw_rate == pytest.approx(0.25)
    assert kb.poll(0.0).vx == pytest.approx(QUAD.forward_limit(0.25))  # slowed by the turn
    kb.press(ord("Q"))
    assert "no sideways step" in kb.message and kb.poll(0.0).vy == 0.0
    kb.press(ord("3"))
    assert kb.poll(0.0).style == "walk-slow"
    kb.press(ord("9"))
    assert "no style 9" in kb.message
    kb.press(KEY_SPACE)
    assert kb.poll(0.0).stop and kb.poll(0.0).style == "walk-slow"
    kb.press(KEY_DOWN)
    assert kb.poll(0.0).vx == pytest.approx(-0.0625)
    assert not kb.take_reset()
    kb.press(ord("R"))
    assert kb.take_reset() and not kb.take_reset()


def test_keyboard_steps_through_more_styles_than_number_keys() -> None:
    names = tuple(f"s{i}" for i in range(12))
    kb = KeyboardSource(CommandRanges(1.0, max_yaw_rate=1.0, styles=names))
    kb.press(ord("."))  # from none: the first
    assert kb.poll(0.0).style == "s0"
    kb.press(ord("9"))
    for _ in range(3):
        kb.press(ord("."))
    assert kb.poll(0.0).style == "s11"  # beyond the number keys
    kb.press(ord("."))
    assert kb.poll(0.0).style == "s0"  # round the list
    kb.press(ord(","))
    assert kb.poll(0.0).style == "s11" and kb.message == "style s11"
    kb.press(ord("0"))
    assert kb.poll(0.0).style is None and kb.message == "default style"
    kb.press(ord(","))  # from none backwards: the last
    assert kb.poll(0.0).style == "s11"


class FakePad:
    def __init__(self) -> None:
        self.ax: list[float] | None = [0.0, 0.0, 0.0, 0.0]
        self.bt = [False] * 4

    def axes(self) -> list[float] | None:
        return self.ax

    def buttons(self) -> list[bool]:
        return self.bt


def test_gamepad_axes_dead_zone_buttons_and_silence() -> None:
    pad = FakePad()
    src = GamepadSource(pad, QUAD)
    assert src.poll(0.0) == Command()
    pad.ax = [0.0, -0.05, 0.0, 0.0]  # inside the dead zone
    assert src.poll(0.0) == Command()
    pad.ax = [0.0, -1.0, 0.0, 0.0]  # stick pushed fully up: full speed ahead
    assert src.poll(0.0).vx == pytest.approx(0.25)
    pad.ax = [0.0, -1.0, 0.0, 0.55]  # and right, half-way past the dead zone: a right turn
    c = src.poll(0.0)
    assert c.yaw_rate == pytest.approx(-0.5) and c.vx == pytest.approx(QUAD.forward_limit(0.5))
    pad.ax = [0.0, 1.0, 0.0, 0.0]
    assert src.poll(0.0).vx == pytest.approx(-0.1)
    pad.bt = [False, False, True, False]  # style button 2: the second style
    assert src.poll(0.0).style == "trot-slow"
    pad.bt = [True, False, False, False]
    assert src.poll(0.0).stop
    pad.ax = None
    assert src.poll(0.0) is None


def test_watchdog_holds_then_stops_after_silence() -> None:
    wd = CommandWatchdog(0.3)
    assert wd(0.0, None).stop  # never spoke
    go = Command(0.2)
    assert wd(0.02, go) == go
    assert wd(0.2, None) == go  # a short gap holds
    assert wd(0.32, None).stop and wd.trips == 1
    assert wd(0.4, None).stop and wd.trips == 1
    assert wd(0.42, go) == go and not wd.tripped


# --- timeline files -----------------------------------------------------------------------


def test_timeline_json_round_trip(tmp_path) -> None:
    src = random_timeline(QUAD, np.random.default_rng(3), 20.0)
    back = read_timeline(write_timeline(src, tmp_path / "t.json"), QUAD)
    assert back.times == src.times and back.commands == src.commands
    assert back.duration_s == src.duration_s


def test_timeline_csv(tmp_path) -> None:
    p = tmp_path / "t.csv"
    p.write_text("t,vx,yaw_rate,style,stop\n0,0.1,,trot-slow,\n2.5,,0.3,,\n4,,,,true\n")
    src = read_timeline(p, QUAD)
    assert src.commands == [
        Command(0.1, 0.0, 0.0, "trot-slow"),
        Command(0.0, 0.0, 0.3),
        Command(stop=True),
    ]
    assert src.duration_s == 6.0


@pytest.mark.parametrize(
    ("name", "text", "message"),
    [
        (
            "a.json",
            '{"commands": [{"t": 0, "vx": 0.1, "speed": 1}]}',
            "commands[0]: unknown key 'speed'",
        ),
        ("b.json", '{"commands": [{"t": 0, "vx": "fast"}]}', "commands[0]: 'vx' must be a number"),
        ("c.json", '{"commands": [{"vx": 0.1}]}', "commands[0]: missing 't'"),
        ("d.json", '{"commands": [{"t": 0, "vx": 0.9}]}', "t=0 s: vx 0.9 m/s is above 0.25"),
        ("e.json", '{"commands": [{"t": 1}, {"t": 0}]}', "strictly increasing"),
        ("f.json", '{"commands": [], "fps": 3}', "unknown key 'fps'"),
        ("g.json", "[{", "not JSON"),
        ("h.csv", "t,vx\n0,abc\n", "line 2: 'vx' must be a number"),
        ("i.csv", "t,vx,stop\n0,0.1,maybe\n", "line 2: 'stop' must be true/false"),
        ("j.txt", "t,vx\n", "is a .json or .csv file"),
        ("k.json", '{"commands": [{"t": 0, "stop": 1}]}', "'stop' must be true or false"),
    ],
)
def test_timeline_refusals(tmp_path, name: str, text: str, message: str) -> None:
    p = tmp_path / name
    p.write_text(text)
    with pytest.raises(ConfigError) as e:
        read_timeline(p, QUAD)
    assert message in str(e.value) and str(p) in str(e.value)


def test_timeline_missing_file(tmp_path) -> None:
    with pytest.raises(ConfigError, match="no such command file"):
        read_timeline(tmp_path / "none.json")


def test_timeline_json_is_the_documented_format(tmp_path) -> None:
    src = TimelineSource([(0.0, Command(0.2, style="trot-normal")), (9.0, STOP)], 12.0)
    doc = json.loads(write_timeline(src, tmp_path / "t.json").read_text())
    assert doc == {
        "format": "robopfnn-commands",
        "version": 1,
        "duration_s": 12.0,
        "commands": [
            {"t": 0.0, "vx": 0.2, "vy": 0.0, "yaw_rate": 0.0, "style": "trot-normal"},
            {"t": 9.0, "vx": 0.0, "vy": 0.0, "yaw_rate": 0.0, "stop": True},
        ],
    }


def test_terminal_key_codes_are_the_viewers() -> None:
    from robopfnn.command.sources import KEY_DOWN, KEY_LEFT, KEY_RIGHT, KEY_SPACE, KEY_UP
    from robopfnn.command.terminal import key_codes

    assert key_codes("\x1b[A\x1b[B\x1b[C\x1b[D") == [KEY_UP, KEY_DOWN, KEY_RIGHT, KEY_LEFT]
    assert key_codes("\x1bOA") == [KEY_UP]  # application cursor mode
    assert key_codes("wasd 2r") == [ord("W"), ord("A"), ord("S"), ord("D"), KEY_SPACE,
                                    ord("2"), ord("R")]  # fmt: skip
    assert key_codes("\x1b\t\x07é") == []


def test_terminal_keys_refuse_a_stream_that_is_no_terminal(tmp_path: Path) -> None:
    from robopfnn.command.sources import KeyboardSource
    from robopfnn.command.terminal import TerminalKeys

    with (tmp_path / "f").open("w+") as f, pytest.raises(ConfigError, match="terminal"):
        TerminalKeys(KeyboardSource(CommandRanges(0.25, max_yaw_rate=1.0)), f)
