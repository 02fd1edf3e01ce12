"""The desired future trajectory from a command, as the original PFNN demo blends it.

Each control step the target velocity and turn rate move towards the command by a share
(``velocity_smooth``, ``turn_smooth``: the demo's 0.9 per frame), and the future samples are
laid out from the *current* motion, each one's velocity blended towards the target the more the
further ahead it lies: sample ``k`` of ``n`` takes the share ``1 - (1 - k/n) ** bias`` of the
target (``bias_pos`` 0.5 for the velocity and ``bias_dir`` 2.0 for the turn rate, the demo's
walking values: the facing turns early, the path bends late). The samples integrate that
velocity profile as a body moving on the floor (its velocity in its own frame), so they are
positions and facings in the current base frame, as the PFNN's trajectory input is.

The current motion is the robot's measured base velocity, low-passed over ``current_tau_s``:
where the original corrects the blend by the network's predicted future trajectory, a robot's
PFNN here predicts its next base velocity, a one-step prediction of that same measurement, so
the correction is the measurement itself, the same in the experts' data and at run time.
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
        current_tau_s: Time constant of the low-pass on the measured velocity [s].
        substeps: Integration steps per sample interval.
    """

    velocity_smooth: float = 0.9
    turn_smooth: float = 0.9
    bias_pos: float = 0.5
    bias_dir: float = 2.0
    current_tau_s: float = 0.2
    substeps: int = 4

    def __post_init__(self) -> None:
        if not (0 < self.velocity_smooth <= 1 and 0 < self.turn_smooth <= 1):
            raise ConfigError("blend smoothing shares must lie in (0, 1]")
        if self.bias_pos <= 0 or self.bias_dir <= 0 or self.substeps < 1:
            raise ConfigError("blend biases must be > 0 and substeps >= 1")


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
        self.command = cmd

    def measure(self, velocity: np.ndarray) -> None:
        """Take one control step's measured base velocity ``(forward, left, yaw rate)``."""
        v = np.asarray(velocity, dtype=float)[:3]
        if np.all(np.isfinite(v)):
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
