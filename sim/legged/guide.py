"""What steers a legged robot on the floor: the planned route to a goal, or a user's commands.

A :class:`FloorGuide` gives the two things a walk needs each control step: the desired future
trajectory samples of the PFNN input (:func:`sim.legged.features.trajectory_samples`) and the
velocity command of the gait expert. :class:`sim.legged.route.FloorRoute` is one (the goal
mode); :class:`CommandGuide` is the other: it turns each step's
:class:`robopfnn.command.command.Command` into the future trajectory by the demo's blend
(:class:`robopfnn.command.trajectory.CommandTrajectory`) and hands the expert the blend's
target, so that the expert's data and the PFNN's run time see the same trajectory from the
same commands.
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np

from robopfnn.command.command import Command
from robopfnn.command.trajectory import BlendConfig, CommandTrajectory
from robopfnn.geometry import wrap_angles
from sim.legged.route import RouteConfig


class FloorGuide(Protocol):
    """The route's interface as the features and the expert use it."""

    cfg: RouteConfig

    def future(
        self,
        base_pose: np.ndarray,
        n_samples: int,
        dt_per_sample: float,
        speed: float,
        max_yaw_rate: float | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Future points and unit facings ``(n, 2)`` each, in the base frame."""

    def velocity_command(self, base_pose: np.ndarray) -> tuple[float, float]:
        """Forward speed [m/s] and turn rate [rad/s] for the expert."""

    def path(self, p_xy: np.ndarray, length: float | None = None) -> np.ndarray:
        """World points ``(K, 2)`` to draw ahead of ``p_xy``."""


class CommandGuide:
    """Commands as a floor guide.

    The blend starts from the desired motion (:class:`robopfnn.command.trajectory.BlendConfig`
    ``current_from``); where it is set to start from the measured one, that is the base pose's
    change over one control step in the base frame (what odometry gives a rig), taken when the
    features ask for the future (once per control step). The last pose seen places
    :meth:`path` in the world.

    Args:
        n_future: Future samples of the PFNN input.
        sample_dt: Time between samples [s].
        control_dt: Control period [s].
        max_speed, max_yaw_rate: The robot's limits (for the expert's clipping) [m/s, rad/s].
        blend: Blend settings.
    """

    def __init__(
        self,
        n_future: int,
        sample_dt: float,
        control_dt: float,
        max_speed: float,
        max_yaw_rate: float,
        blend: BlendConfig | None = None,
    ) -> None:
        self.cfg = RouteConfig(max_speed=max_speed, max_yaw_rate=max_yaw_rate)
        self.trajectory = CommandTrajectory(n_future, sample_dt, control_dt, blend)
        self.control_dt = float(control_dt)
        self._last_pose: np.ndarray | None = None

    @property
    def command(self) -> Command:
        return self.trajectory.command

    def reset(self) -> None:
        self.trajectory.reset()
        self._last_pose = None

    def set_command(self, cmd: Command) -> None:
        """This control step's command."""
        self.trajectory.set_command(cmd)

    def _measure(self, pose: np.ndarray) -> None:
        if self._last_pose is not None:
            d = pose[:2] - self._last_pose[:2]
            c, s = math.cos(float(self._last_pose[2])), math.sin(float(self._last_pose[2]))
            dyaw = float(wrap_angles(np.array([pose[2] - self._last_pose[2]]))[0])
            v = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1], dyaw]) / self.control_dt
            self.trajectory.measure(v)
        self._last_pose = np.array(pose[:3], dtype=float)

    def future(
        self,
        base_pose: np.ndarray,
        n_samples: int,
        dt_per_sample: float,
        speed: float,
        max_yaw_rate: float | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """The blended future (``speed`` and ``max_yaw_rate`` are the command's business)."""
        self._measure(np.asarray(base_pose, dtype=float))
        return self.trajectory.future()

    def velocity_command(self, base_pose: np.ndarray) -> tuple[float, float]:
        """The blend's target forward speed and turn rate (the gait walks no sideways step)."""
        t = self.trajectory.target
        return float(t[0]), float(t[2])

    def path(self, p_xy: np.ndarray, length: float | None = None) -> np.ndarray:
        """The future samples in the world, from the last pose seen."""
        pose = self._last_pose
        if pose is None:
            return np.asarray(p_xy, dtype=float)[None, :2]
        pts, _ = self.trajectory.future()
        c, s = math.cos(float(pose[2])), math.sin(float(pose[2]))
        world = pts @ np.array([[c, s], [-s, c]]) + pose[:2]
        return np.vstack([pose[:2], world])
