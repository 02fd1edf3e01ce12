"""Command sources behind one interface: a scripted or random timeline, keyboard, gamepad.

A :class:`CommandSource` is polled once per control step with the time since the start and
answers the command in force, or None when it has nothing to say (a gamepad unplugged): a
caller that streams to a rig counts that as silence and stops the robot when it lasts (the
watchdog of :mod:`robopfnn.command.watchdog`). The planned route to a goal is a source too, in
the simulator (it needs the world pose).

The keys (GLFW key codes, as ``mujoco.viewer``'s ``key_callback`` passes them): up / W and down /
S step the forward speed, left / A and right / D the turn rate, Q and E the sideways speed where
the gait has one, the number keys pick a style (1 the first) and the comma and full stop step to
the previous and next one (for more styles than nine), 0 goes back to the default, space
stops, R asks for a reset. Each press steps
a quarter of the range, as a stick has a position: MuJoCo's viewer reports presses, not holds.
"""

from __future__ import annotations

import bisect
import itertools
import logging
import math
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Protocol

import numpy as np

from robopfnn.command.command import STOP, Command, CommandRanges
from robopfnn.errors import ConfigError

log = logging.getLogger(__name__)


class CommandSource(ABC):
    """Where each control step's command comes from."""

    @abstractmethod
    def poll(self, t_s: float) -> Command | None:
        """The command in force ``t_s`` [s] after the start, or None (silent)."""

    def finished(self, t_s: float) -> bool:
        """Whether the source has no more to say at ``t_s`` [s] (a timeline's end)."""
        return False

    def take_reset(self) -> bool:
        """Whether a reset was asked since the last call (the keyboard's R)."""
        return False


class TimelineSource(CommandSource):
    """A command timeline: each command holds from its time until the next one's; before the
    first the robot stands.

    Args:
        entries: ``(t_s, command)`` pairs, times strictly increasing and >= 0.
        duration_s: Where the timeline ends [s] (default: 2 s after the last entry).

    Raises:
        ConfigError: empty, unsorted or negative times, or an end before the last entry.
    """

    def __init__(self, entries: Sequence[tuple[float, Command]], duration_s: float | None = None):
        if not entries:
            raise ConfigError("a command timeline needs at least one command")
        times = [float(t) for t, _ in entries]
        if times[0] < 0 or any(b <= a for a, b in itertools.pairwise(times)):
            raise ConfigError(f"timeline times must be >= 0 and strictly increasing, got {times}")
        end = times[-1] + 2.0 if duration_s is None else float(duration_s)
        if not end > times[-1]:
            raise ConfigError(
                f"timeline duration {end:g} s must be after its last time {times[-1]:g} s"
            )
        self.times = times
        self.commands = [c for _, c in entries]
        self.duration_s = end

    def poll(self, t_s: float) -> Command | None:
        i = bisect.bisect_right(self.times, t_s + 1e-9) - 1
        return STOP if i < 0 else self.commands[i]

    def finished(self, t_s: float) -> bool:
        return t_s >= self.duration_s - 1e-9

    def change_times(self) -> list[float]:
        """When the command changes [s] (every entry's time whose command differs)."""
        out, last = [], None
        for t, c in zip(self.times, self.commands, strict=True):
            if c != last:
                out.append(t)
            last = c
        return out

    def check(self, ranges: CommandRanges) -> None:
        """Refuse a command outside ``ranges``, naming its time.

        Raises:
            ConfigError: the first such command.
        """
        for t, c in zip(self.times, self.commands, strict=True):
            bad = ranges.problems(c)
            if bad:
                raise ConfigError(f"command at t={t:g} s: {'; '.join(bad)}")


@dataclass(frozen=True)
class RandomTimelineConfig:
    """How :func:`random_timeline` draws.

    Attributes:
        hold_s: Each command holds for a time drawn in this range [s].
        stop_share: Share of the commands that stop.
        turn_in_place_share: Share that turn without walking.
        straight_share: Share that walk without turning.
        backward_share: Share that walk backward (where the robot can).
        start_stand_s: Standing time at the start [s].
    """

    hold_s: tuple[float, float] = (2.0, 5.0)
    stop_share: float = 0.1
    turn_in_place_share: float = 0.15
    straight_share: float = 0.25
    backward_share: float = 0.05
    start_stand_s: float = 0.5


def random_command(
    ranges: CommandRanges,
    rng: np.random.Generator,
    style: str | None = None,
    cfg: RandomTimelineConfig | None = None,
) -> Command:
    """One command drawn over ``ranges``: a stop, a turn in place, a straight walk, a backward
    walk or an arc, uniform over what each allows."""
    c = cfg or RandomTimelineConfig()
    u = rng.random()
    w = float(rng.uniform(-ranges.max_yaw_rate, ranges.max_yaw_rate))
    vy = float(rng.uniform(-ranges.max_vy, ranges.max_vy)) if ranges.max_vy else 0.0
    if u < c.stop_share:
        return replace(STOP, style=style)
    u -= c.stop_share
    if u < c.turn_in_place_share:
        return Command(0.0, 0.0, w, style)
    u -= c.turn_in_place_share
    if u < c.straight_share:
        w = 0.0
    elif u < c.straight_share + c.backward_share and ranges.max_vx_back > 0:
        return Command(-float(rng.uniform(0.3, 1.0)) * ranges.max_vx_back, 0.0, w * 0.5, style)
    vx = float(rng.uniform(0.2, 1.0)) * ranges.forward_limit(w)
    return Command(vx, vy, w, style)


def random_timeline(
    ranges: CommandRanges,
    rng: np.random.Generator,
    seconds: float,
    style: str | None = None,
    cfg: RandomTimelineConfig | None = None,
) -> TimelineSource:
    """A seeded random timeline of ``seconds`` [s]: a stand, then commands drawn by
    :func:`random_command`, each held for a time in ``cfg.hold_s``."""
    c = cfg or RandomTimelineConfig()
    if seconds <= c.start_stand_s:
        raise ConfigError(
            f"a random timeline needs more than {c.start_stand_s:g} s, got {seconds:g}"
        )
    entries = [(0.0, replace(STOP, style=style))]
    t = c.start_stand_s
    while t < seconds:
        entries.append((t, random_command(ranges, rng, style, c)))
        t += float(rng.uniform(*c.hold_s))
    return TimelineSource(entries, seconds)


# --- live sources ---------------------------------------------------------------------

KEY_SPACE = 32
KEY_COMMA, KEY_PERIOD = 44, 46
KEY_RIGHT, KEY_LEFT, KEY_DOWN, KEY_UP = 262, 263, 264, 265
"""GLFW key codes (letters and digits are their upper-case ASCII codes)."""
STEPS_PER_RANGE = 4
"""A key press steps a velocity by its range over this."""


class KeyboardSource(CommandSource):
    """Key presses set a command, as a stick would (see the module docstring for the keys).

    Args:
        ranges: What the robot follows; presses beyond it clamp there, with a word.
        styles: Style names the number keys 1.. pick, in order (default: ``ranges.styles``).
    """

    def __init__(self, ranges: CommandRanges, styles: Sequence[str] | None = None) -> None:
        self.ranges = ranges
        self.styles = tuple(ranges.styles if styles is None else styles)
        self.cmd = STOP
        self._reset = False
        self.message = ""
        """What the last key did, for an on-screen line."""

    def press(self, keycode: int) -> None:
        """Take one key press (GLFW ``keycode``)."""
        r, k = self.ranges, int(keycode)
        fwd, turn, side = (
            r.max_vx / STEPS_PER_RANGE,
            r.max_yaw_rate / STEPS_PER_RANGE,
            r.max_vy / STEPS_PER_RANGE,
        )
        steps = {
            KEY_UP: (fwd, 0.0, 0.0), ord("W"): (fwd, 0.0, 0.0),
            KEY_DOWN: (-fwd, 0.0, 0.0), ord("S"): (-fwd, 0.0, 0.0),
            KEY_LEFT: (0.0, 0.0, turn), ord("A"): (0.0, 0.0, turn),
            KEY_RIGHT: (0.0, 0.0, -turn), ord("D"): (0.0, 0.0, -turn),
            ord("Q"): (0.0, side, 0.0), ord("E"): (0.0, -side, 0.0),
        }  # fmt: skip
        if k in steps:
            self._step(k, *steps[k])
        elif k == KEY_SPACE:
            self.cmd, self.message = replace(STOP, style=self.cmd.style), "stop"
        elif k == ord("R"):
            self._reset, self.message = True, "reset"
        elif ord("1") <= k <= ord("9"):
            self._style(k - ord("1"))
        elif k in (KEY_COMMA, KEY_PERIOD) and self.styles:
            self._style(self._next_style(1 if k == KEY_PERIOD else -1))
        elif k == ord("0"):
            self.cmd, self.message = replace(self.cmd, style=None), "default style"

    def _step(self, k: int, dvx: float, dvy: float, dw: float) -> None:
        if k in (ord("Q"), ord("E")) and not self.ranges.max_vy:
            self.message = "this robot's gait takes no sideways step"
            return
        c = self.cmd
        base = (0.0, 0.0, 0.0) if c.stop else (c.vx, c.vy, c.yaw_rate)
        want = Command(base[0] + dvx, base[1] + dvy, base[2] + dw, c.style)
        self.cmd, bad = self.ranges.clamp(want)
        c = self.cmd
        now = f"vx {c.vx:+.2f} m/s, vy {c.vy:+.2f} m/s, turn {c.yaw_rate:+.2f} rad/s"
        self.message = f"at the limit: {bad[0]}" if bad else now

    def _next_style(self, step: int) -> int:
        """The style ``step`` places on from the current one, round the list (from none: the
        first forward, the last backward)."""
        n = len(self.styles)
        if self.cmd.style not in self.styles:
            return 0 if step > 0 else n - 1
        return (self.styles.index(str(self.cmd.style)) + step) % n

    def _style(self, i: int) -> None:
        if i >= len(self.styles):
            self.message = f"no style {i + 1} (this robot has {len(self.styles)})"
            return
        self.cmd = replace(self.cmd, style=self.styles[i])
        self.message = f"style {self.styles[i]}"

    def poll(self, t_s: float) -> Command | None:
        return self.cmd

    def take_reset(self) -> bool:
        asked, self._reset = self._reset, False
        return asked


class GamepadDevice(Protocol):
    """A gamepad as :class:`GamepadSource` reads it (pygame's joystick, or a test's fake)."""

    def axes(self) -> Sequence[float] | None:
        """Axis positions in [-1, 1], or None when the pad is gone."""

    def buttons(self) -> Sequence[bool]:
        """Button states."""


@dataclass(frozen=True)
class GamepadMap:
    """Which axis and button does what (defaults: the layout of an Xbox or PS4 pad under SDL).

    Attributes:
        forward_axis: Axis for forward speed (pushed up reads negative, as SDL reports).
        lateral_axis: Axis for sideways speed (right reads positive).
        turn_axis: Axis for the turn rate (right reads positive, a right turn).
        stop_button: Button that stops.
        style_buttons: Buttons that pick the styles, in order.
        dead_zone: Axis magnitude read as zero.
    """

    forward_axis: int = 1
    lateral_axis: int = 0
    turn_axis: int = 3
    stop_button: int = 0
    style_buttons: tuple[int, ...] = (1, 2, 3)
    dead_zone: float = 0.1


class GamepadSource(CommandSource):
    """A gamepad's sticks as the command, scaled to the ranges (silent when the pad is gone)."""

    def __init__(
        self, device: GamepadDevice, ranges: CommandRanges, mapping: GamepadMap | None = None
    ) -> None:
        self.device = device
        self.ranges = ranges
        self.map = mapping or GamepadMap()
        self.style: str | None = None

    def _axis(self, axes: Sequence[float], i: int) -> float:
        a = float(axes[i]) if i < len(axes) else 0.0
        dz = self.map.dead_zone
        if not math.isfinite(a) or abs(a) <= dz:
            return 0.0
        return math.copysign((min(abs(a), 1.0) - dz) / (1.0 - dz), a)

    def poll(self, t_s: float) -> Command | None:
        axes = self.device.axes()
        if axes is None:
            return None
        buttons = self.device.buttons()
        m, r = self.map, self.ranges
        for name, b in zip(r.styles, m.style_buttons, strict=False):
            if b < len(buttons) and buttons[b]:
                self.style = name
        if m.stop_button < len(buttons) and buttons[m.stop_button]:
            return replace(STOP, style=self.style)
        fwd = -self._axis(axes, m.forward_axis)
        w = -self._axis(axes, m.turn_axis) * r.max_yaw_rate
        vx = fwd * (r.forward_limit(w) if fwd >= 0 else r.max_vx_back)
        vy = -self._axis(axes, m.lateral_axis) * r.max_vy
        return Command(vx, vy, w, self.style)


def pygame_gamepad(index: int = 0) -> GamepadDevice | None:
    """The first connected gamepad through pygame (the ``play`` extra), or None when pygame
    is missing or no pad is connected."""
    try:
        import os

        os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
        import pygame  # type: ignore[import-not-found]
    except ImportError:
        log.info("no gamepad: pygame is not installed (pip install 'robopfnn[play]')")
        return None
    pygame.init()
    pygame.joystick.init()
    if pygame.joystick.get_count() <= index:
        return None
    return _PygamePad(pygame, pygame.joystick.Joystick(index))


class _PygamePad:
    def __init__(self, pygame: object, joystick: object) -> None:
        self._pg = pygame
        self._js = joystick

    def axes(self) -> Sequence[float] | None:
        self._pg.event.pump()  # type: ignore[attr-defined]
        js = self._js
        if not js.get_init():  # type: ignore[attr-defined]
            return None
        return [js.get_axis(i) for i in range(js.get_numaxes())]  # type: ignore[attr-defined]

    def buttons(self) -> Sequence[bool]:
        js = self._js
        return [bool(js.get_button(i)) for i in range(js.get_numbuttons())]  # type: ignore[attr-defined]
