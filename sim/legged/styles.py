"""Locomotion styles of a legged robot: a gait and a speed class.

A style fixes what the expert does and what the PFNN is asked for: the expert's gait (and its
timing), the route's speed and turn-rate limits, and the nominal speed of the future
trajectory. A styled PFNN input holds the style's one-hot on every trajectory sample (the
``traj_style`` group, as the original PFNN's gait labels), indexed by the style's place in its
robot's :data:`STYLES` tuple, so every model of a robot reads the same columns whatever styles
its data held.

The quadruped's first style, ``trot-normal``, is the task's unstyled default: the same expert,
route and future trajectory as a model without a style input.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from robopfnn.errors import ConfigError


@dataclass(frozen=True)
class Style:
    """A gait at a speed class.

    Attributes:
        name: ``"<gait>-<speed class>"``, e.g. ``"trot-slow"``.
        gait: The expert's gait (:data:`sim.legged.gait.GAITS`).
        max_speed: Forward speed limit of the route [m/s], also the future trajectory's
            nominal speed.
        max_yaw_rate: Turn-rate limit of the route and the future facing [rad/s].
        swing_s: The gait's swing time of one foot [s].
        overlap_s: The gait's all-feet-down time between swings [s].
    """

    name: str
    gait: str
    max_speed: float
    max_yaw_rate: float
    swing_s: float
    overlap_s: float

    def expert_config(self, base: Any) -> Any:
        """``base`` (a :class:`sim.legged.quadruped_expert.QuadrupedExpertConfig`) with this
        style's gait, timing and limits."""
        return dataclasses.replace(
            base,
            gait=self.gait,
            swing_s=self.swing_s,
            overlap_s=self.overlap_s,
            max_vx=self.max_speed,
            max_yaw_rate=self.max_yaw_rate,
        )


STYLES: dict[str, tuple[Style, ...]] = {
    "quadruped": (
        # the trot the unstyled model was trained on (QuadrupedExpertConfig's defaults)
        Style("trot-normal", "trot", 0.25, 1.0, 0.25, 0.05),
        Style("trot-slow", "trot", 0.12, 0.6, 0.25, 0.05),
        # the walk keeps three feet down; its 0.95 s stance turns a foot 0.29 rad at 0.3 rad/s
        # (bench_quadruped_expert --gait walk: 60 s without a fall up to 0.1 m/s, 0.3 rad/s)
        Style("walk-slow", "walk", 0.10, 0.3, 0.25, 0.05),
    ),
}
"""Each robot's styles, in one-hot order; the first is the default."""


def robot_styles(robot: str) -> tuple[Style, ...]:
    """The styles of ``robot`` (empty for a robot without styles)."""
    return STYLES.get(robot, ())


def style_by_name(robot: str, name: str) -> Style:
    """The style ``name`` of ``robot``.

    Raises:
        ConfigError: the robot has no such style.
    """
    styles = robot_styles(robot)
    for s in styles:
        if s.name == name:
            return s
    if not styles:
        raise ConfigError(f"the {robot} has no styles (got style {name!r})")
    known = ", ".join(s.name for s in styles)
    raise ConfigError(f"unknown {robot} style {name!r}; known styles: {known}")


def style_one_hot(robot: str, name: str, n_samples: int) -> np.ndarray:
    """The style weights of every trajectory sample, ``(n_samples, n_styles)``: 1 in the
    column of ``name``."""
    styles = robot_styles(robot)
    out = np.zeros((n_samples, len(styles)))
    out[:, [s.name for s in styles].index(style_by_name(robot, name).name)] = 1.0
    return out


def style_of_rows(X_style: np.ndarray, n_styles: int, sample: int) -> np.ndarray:
    """Style index of each row ``(T,)`` from its ``traj_style`` columns ``(T, n_samples *
    n_styles)``, read at trajectory sample ``sample``."""
    w = np.asarray(X_style).reshape(len(X_style), -1, n_styles)[:, sample]
    return np.asarray(np.argmax(w, axis=1))
