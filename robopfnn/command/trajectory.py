"""The desired future trajectory from a command, as the original PFNN demo blends it.

Each control step the target velocity and turn rate move towards the command by a share
(``velocity_smooth``, ``turn_smooth``: the demo's 0.9 per frame), and the future samples are
laid out from the *current* motion, each one's velocity blended towards the target the more the
further ahead it lies: sample ``k`` of ``n`` takes the share ``1 - (1 - k/n) ** bias`` of the
target (``bias_pos`` 0.5 for the velocity and ``bias_dir`` 2.0 for the turn rate, the demo's
walking values: the facing turns early, the path bends late). The samples integrate that
velocity profile as a body moving on the floor (its velocity in its own frame), so they are
positions and facings in the current base frame, as the PFNN's trajectory input is.

The *current* motion the samples start from is the blend's own: the target, low-passed over
``current_tau_s`` (``current_from="desired"``), so that the future trajectory says where the
user wants the robot to go, as the route's samples do in the goal mode, and the PFNN's past
trajectory and base-velocity inputs say where it actually goes. Starting from the robot's
measured velocity instead (``current_from="measured"``, closer to the demo's correction by the
network's own predicted trajectory) feeds the robot's speed back as the desired one: a
quadruped PFNN trained that way walked 0.2-0.3 m/s whatever it was asked (0.1 m/s, or a stop),
a median velocity error of 0.072 m/s on 20 validation timelines against its expert's 0.011.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from robopfnn.command.command import Command
from robopfnn.errors import ConfigError


@dataclass(frozen=True)
class BlendConfig:
    """The blend's settings.

    Attributes:
        velocity_smooth: Share of the way the target velocity moves to the command per step.
        turn_smooth: The same for the target turn rate.
        bias_pos: Exponent of the velocity blend over the samples (< 1: late).
        bias_dir: Exponent of the turn-rate blend (> 1: early).
        current_tau_s: Time constant of the current motion's low-pass [s].
        substeps: Integration steps per sample interval.
        current_from: What the current motion follows: ``"desired"`` (the target) or
            ``"measured"`` (the robot's measured velocity, :meth:`CommandTrajectory.measure`).
    """

    velocity_smooth: float = 0.9
    turn_smooth: float = 0.9
    bias_pos: float = 0.5
    bias_dir: float = 2.0
    current_tau_s: float = 0.2
    substeps: int = 4
    current_from: str = "desired"

    def __post_init__(self) -> None:
        if not (0 < self.velocity_smooth <= 1 and 0 < self.turn_smooth <= 1):
            raise ConfigError("blend smoothing shares must lie in (0, 1]")
        if self.bias_pos <= 0 or self.bias_dir <= 0 or self.substeps < 1:
            raise ConfigError("blend biases must be > 0 and substeps >= 1")
        if self.current_from not in ("desired", "measured"):
            raise ConfigError(
                f"current_from must be 'desired' or 'measured', got {self.current_from!r}"
            )


def blend_shares(n: int, bias: float) -> np.ndarray:
    """Share of the target in each of ``n`` future samples, ``(n,)``: ``1 - (1 - k/n)**bias``
    for ``k = 1..n`` (the last sample is all target)."""
    k = np.arange(1, n + 1, dtype=float)
    return np.asarray(1.0 - (1.0 - k / n) ** bias)


def integrate_body(vel: np.ndarray, dt: float, substeps: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """Positions and facings of a body moving on the floor from the origin facing +x.

    Args:
        vel: ``(n, 3)`` per sample interval the velocity in the body's own frame
            ``(forward, left, yaw rate)`` [m/s, m/s, rad/s], held over the interval.
        dt: Interval [s].
        substeps: Integration steps per interval (midpoint heading).

    Returns:
        Points ``(n, 2)`` [m] and unit facings ``(n, 2)`` at the end of each interval.
    """
    pts, dirs = np.empty((len(vel), 2)), np.empty((len(vel), 2))
    x = y = yaw = 0.0
    h = dt / substeps
    for i, (vf, vl, wz) in enumerate(np.asarray(vel, dtype=float)):
        for _ in range(substeps):
            mid = yaw + 0.5 * wz * h
            c, s = math.cos(mid), math.sin(mid)
            x += (c * vf - s * vl) * h
            y += (s * vf + c * vl) * h
            yaw += wz * h
        pts[i] = x, y
        dirs[i] = math.cos(yaw), math.sin(yaw)
    return pts, dirs


class CommandTrajectory:
    """Future trajectory samples that blend the current motion into the command.

    Args:
        n_future: Number of future samples.
        sample_dt: Time between samples [s].
        control_dt: Control period [s] (the smoothing runs once per control step).
        cfg: Blend settings.
    """

    def __init__(
        self, n_future: int, sample_dt: float, control_dt: float, cfg: BlendConfig | None = None
    ) -> None:
        if n_future < 1 or sample_dt <= 0 or control_dt <= 0:
            raise ConfigError("a command trajectory needs n_future >= 1 and positive times")
        self.cfg = c = cfg or BlendConfig()
        self.n_future, self.sample_dt, self.control_dt = n_future, sample_dt, control_dt
        self._pos_share = blend_shares(n_future, c.bias_pos)
        self._dir_share = blend_shares(n_future, c.bias_dir)
        self._alpha = 1.0 - math.exp(-control_dt / c.current_tau_s) if c.current_tau_s > 0 else 1.0
        self.reset()

    def reset(self) -> None:
        """Standing still, no command."""
        self.target = np.zeros(3)  # (forward, left, yaw rate) the blend aims at
        self.current = np.zeros(3)  # low-passed measured velocity
        self.command = Command(stop=True)

    def set_command(self, cmd: Command) -> None:
        """Move the target one control step towards ``cmd``."""
        c = self.cfg
        want = np.asarray(cmd.velocity, dtype=float)
        self.target[:2] += c.velocity_smooth * (want[:2] - self.target[:2])
        self.target[2] += c.turn_smooth * (want[2] - self.target[2])
        if c.current_from == "desired":
            self.current += self._alpha * (self.target - self.current)
        self.command = cmd

    def measure(self, velocity: np.ndarray) -> None:
        """Take one control step's measured base velocity ``(forward, left, yaw rate)`` (the
        current motion where ``current_from`` is ``"measured"``; else unused)."""
        v = np.asarray(velocity, dtype=float)[:3]
        if self.cfg.current_from == "measured" and np.all(np.isfinite(v)):
            self.current += self._alpha * (v - self.current)

    def velocities(self) -> np.ndarray:
        """The blended velocity of each future sample interval, ``(n_future, 3)``."""
        ps, ds = self._pos_share[:, None], self._dir_share
        out = np.empty((self.n_future, 3))
        out[:, :2] = (1.0 - ps) * self.current[:2] + ps * self.target[:2]
        out[:, 2] = (1.0 - ds) * self.current[2] + ds * self.target[2]
        return out

    def future(self) -> tuple[np.ndarray, np.ndarray]:
        """Future points ``(n, 2)`` [m] and unit facings ``(n, 2)`` in the base frame
        ``(forward, left)``."""
        return integrate_body(self.velocities(), self.sample_dt, self.cfg.substeps)
