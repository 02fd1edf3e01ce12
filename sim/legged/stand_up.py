"""The stand-up before a legged deploy: from the limp slump to the start pose."""

from __future__ import annotations

import numpy as np

from robopfnn.errors import ConfigError


class StandUp:
    """The first ticks of a legged deploy: from the pose the robot is found in to its start
    pose, then held there, before the controller takes over.

    A rig's servos are limp until the bridge configures them, so the robot lies slumped on
    its knees when the first tick comes (the quadruped's trunk 4.5 cm low after 1 s). A PFNN
    steps its targets from the measured joints and was trained from the standing start
    pose: begun from a slump, it walks on crouched and scrapes its knees (a fall by the task's
    rule). The ramp is a smoothstep over ``ramp_s``; the hold lets the trunk settle.

    Args:
        q_stand: The start pose in actuator order ``(n,)`` [rad] (the scene's ``q_start``).
        dt: Tick period [s].
        ramp_s: Time to reach ``q_stand`` [s].
        hold_s: Time held at ``q_stand`` before the controller starts [s].
    """

    def __init__(self, q_stand: np.ndarray, dt: float, ramp_s: float = 1.5,
                 hold_s: float = 0.5) -> None:
        if dt <= 0 or ramp_s < 0 or hold_s < 0:
            raise ConfigError("stand-up needs dt > 0 and ramp_s, hold_s >= 0")
        self.q_stand = np.asarray(q_stand, dtype=float).copy()
        self.ramp_ticks = round(ramp_s / dt)
        self.ticks = self.ramp_ticks + round(hold_s / dt)
        self._k = 0
        self._q0: np.ndarray | None = None

    @property
    def done(self) -> bool:
        return self._k >= self.ticks

    def __call__(self, q_meas: np.ndarray) -> np.ndarray | None:
        """This tick's target ``(n,)`` [rad], or None once the stand-up is over."""
        if self.done:
            return None
        if self._q0 is None:
            self._q0 = np.asarray(q_meas, dtype=float).copy()
        u = min(1.0, (self._k + 1) / self.ramp_ticks) if self.ramp_ticks else 1.0
        self._k += 1
        return np.asarray(self._q0 + (3 * u * u - 2 * u**3) * (self.q_stand - self._q0))
