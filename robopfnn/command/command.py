"""A command, and the ranges a robot can follow.

A legged robot (or a character) is asked for a body velocity on the floor, forward and to the
left, and a turn rate, in a style (gait and speed class), or to stop; an arm is asked to put its
hand at a goal point that may move. A robot's :class:`CommandRanges` come from what its expert
walks well (the quadruped's and the biped's proven speeds and turn rates); a command outside
them is refused where it was written down (a timeline file) and clamped, with a word, where it
comes live (keyboard, gamepad).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from robopfnn.errors import ConfigError


@dataclass(frozen=True)
class Command:
    """One control step's request.

    Attributes:
        vx: Forward velocity of the base [m/s] (negative: backward).
        vy: Velocity to the base's left [m/s].
        yaw_rate: Turn rate about the vertical [rad/s] (positive: to the left).
        style: Style name (``"trot-slow"``, ...) or None for the robot's default.
        stop: Stand still (velocities are then ignored).
        goal: An arm's goal point ``(x, y, z)`` in the world [m], or None.
    """

    vx: float = 0.0
    vy: float = 0.0
    yaw_rate: float = 0.0
    style: str | None = None
    stop: bool = False
    goal: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        values = (self.vx, self.vy, self.yaw_rate, *(self.goal or ()))
        if not all(math.isfinite(v) for v in values):
            raise ConfigError(f"command values must be finite, got {self}")

    @property
    def velocity(self) -> tuple[float, float, float]:
        """``(vx, vy, yaw_rate)`` [m/s, m/s, rad/s]; zero when stopped."""
        return (0.0, 0.0, 0.0) if self.stop else (self.vx, self.vy, self.yaw_rate)

    def to_json(self) -> dict[str, object]:
        out: dict[str, object] = {"vx": self.vx, "vy": self.vy, "yaw_rate": self.yaw_rate}
        if self.style is not None:
            out["style"] = self.style
        if self.stop:
            out["stop"] = True
        if self.goal is not None:
            out["goal"] = list(self.goal)
        return out


STOP = Command(stop=True)
"""Stand still."""


@dataclass(frozen=True)
class CommandRanges:
    """What a robot follows well.

    Attributes:
        max_vx: Largest forward speed [m/s].
        max_vx_back: Largest backward speed [m/s] (0: forward only).
        max_vy: Largest sideways speed [m/s] (0: the gait walks no sideways step).
        max_yaw_rate: Largest turn rate [rad/s].
        turn_slowdown: While turning at ``w`` the forward limit is
            ``max_vx (1 - turn_slowdown |w| / max_yaw_rate)`` (a gait that turns its feet
            in stance cannot take full strides too).
        styles: The style names a command may name (empty: no styles).
    """

    max_vx: float
    max_vx_back: float = 0.0
    max_vy: float = 0.0
    max_yaw_rate: float = 1.0
    turn_slowdown: float = 0.0
    styles: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.max_vx <= 0 or self.max_yaw_rate <= 0:
            raise ConfigError("command ranges need max_vx > 0 and max_yaw_rate > 0")
        if min(self.max_vx_back, self.max_vy) < 0 or not 0 <= self.turn_slowdown < 1:
            raise ConfigError("command ranges: limits must be >= 0, turn_slowdown in [0, 1)")

    def forward_limit(self, yaw_rate: float) -> float:
        """The largest forward speed [m/s] while turning at ``yaw_rate`` [rad/s]."""
        share = min(1.0, abs(yaw_rate) / self.max_yaw_rate)
        return self.max_vx * (1.0 - self.turn_slowdown * share)

    def problems(self, cmd: Command) -> list[str]:
        """What in ``cmd`` lies outside the ranges, one phrase each (empty: nothing)."""
        out = []
        if cmd.style is not None and cmd.style not in self.styles:
            known = ", ".join(self.styles) or "none"
            out.append(f"style {cmd.style!r} is not one of this robot's ({known})")
        if cmd.stop:
            return out
        w = cmd.yaw_rate
        if abs(w) > self.max_yaw_rate + 1e-9:
            out.append(f"yaw_rate {w:g} rad/s is outside +-{self.max_yaw_rate:g}")
        top = self.forward_limit(min(abs(w), self.max_yaw_rate))
        if cmd.vx > top + 1e-9:
            turning = f" while turning at {w:g} rad/s" if self.turn_slowdown and w else ""
            out.append(f"vx {cmd.vx:g} m/s is above {top:.3g}{turning}")
        if cmd.vx < -self.max_vx_back - 1e-9:
            out.append(f"vx {cmd.vx:g} m/s is below -{self.max_vx_back:g} (backward limit)")
        if abs(cmd.vy) > self.max_vy + 1e-9:
            what = (
                "this robot's gait takes no sideways step"
                if not self.max_vy
                else (f"outside +-{self.max_vy:g}")
            )
            out.append(f"vy {cmd.vy:g} m/s: {what}")
        return out

    def check(self, cmd: Command) -> Command:
        """``cmd`` if it lies in the ranges.

        Raises:
            ConfigError: naming every value outside them.
        """
        bad = self.problems(cmd)
        if bad:
            raise ConfigError("; ".join(bad))
        return cmd

    def clamp(self, cmd: Command) -> tuple[Command, list[str]]:
        """``cmd`` moved into the ranges, and what was moved (the unknown style dropped)."""
        bad = self.problems(cmd)
        if not bad:
            return cmd, []
        w = max(-self.max_yaw_rate, min(self.max_yaw_rate, cmd.yaw_rate))
        vx = max(-self.max_vx_back, min(self.forward_limit(w), cmd.vx))
        vy = max(-self.max_vy, min(self.max_vy, cmd.vy))
        style = cmd.style if cmd.style is None or cmd.style in self.styles else None
        return replace(cmd, vx=vx, vy=vy, yaw_rate=w, style=style), bad
