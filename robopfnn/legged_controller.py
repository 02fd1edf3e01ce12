"""The PFNN controller of a legged robot (numpy only).

Every control step the caller builds the PFNN input from what the robot measures (joint
encoders, an IMU, the base pose from odometry, the obstacle and terrain features and the
desired trajectory; ``sim.legged.features`` computes it in simulation) and the controller runs
the network at its phase. Output groups (``sim.legged.features.legged_output_layout``):
``dq_target`` (joint target minus measured angle [rad]), ``phase_delta`` (phase increment per
step [rad]), ``contacts`` (predicted foot contacts) and ``root_vel`` (predicted base velocity);
the controller returns the joint targets and advances the phase by the predicted increment, so
the network carries the gait clock the expert taught it (0 at the first front-left
touchdown of a cycle).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robopfnn.controller import Network
from robopfnn.errors import ModelMismatchError
from robopfnn.geometry import TWO_PI
from robopfnn.layout import Layout


@dataclass(frozen=True)
class LeggedControllerConfig:
    """Run-time limits.

    Attributes:
        max_step_rad: Largest joint target increment over the measured angle [rad].
        max_phase_step: Largest phase increment per step [rad].
    """

    max_step_rad: float = 0.5
    max_phase_step: float = 1.0


class LeggedPFNNController:
    """Legged controller driven by a PFNN runtime.

    Args:
        network: The runtime (raw input and phase in, raw output out).
        input_layout, output_layout: The model's layouts; they must equal ``expected_in`` and
            ``expected_out`` (what the task builds).
        expected_in, expected_out: The task's layouts for this robot.
        cfg: Run-time limits.

    Raises:
        ModelMismatchError: the model's layouts are not the task's.
    """

    def __init__(
        self,
        network: Network,
        input_layout: Layout,
        output_layout: Layout,
        expected_in: Layout,
        expected_out: Layout,
        cfg: LeggedControllerConfig | None = None,
    ) -> None:
        for what, got, want in (
            ("input", input_layout, expected_in),
            ("output", output_layout, expected_out),
        ):
            if got.to_json() != want.to_json():
                raise ModelMismatchError(
                    f"model {what} layout {got.names} (size {got.size}) does not fit this "
                    f"robot's task (expected {want.names}, size {want.size})"
                )
        self.network = network
        self.cfg = cfg or LeggedControllerConfig()
        sl = output_layout.slices()
        self._dq, self._dp = sl["dq_target"], sl["phase_delta"]
        self._contacts, self._vel = sl["contacts"], sl["root_vel"]
        self.phase = 0.0
        self.contacts = np.zeros(self._contacts.stop - self._contacts.start)
        self.root_vel = np.zeros(3)

    def reset(self, phase: float = 0.0) -> None:
        """Start walking at ``phase`` [rad]."""
        self.phase = float(phase) % TWO_PI

    def step(self, x: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Joint targets ``(n,)`` [rad] for input ``x`` and measured angles ``q``; advances
        the phase and keeps the predicted ``contacts`` and ``root_vel``."""
        y = self.network(x, self.phase)
        delta = np.clip(y[self._dq], -self.cfg.max_step_rad, self.cfg.max_step_rad)
        dp = float(np.clip(y[self._dp][0], 0.0, self.cfg.max_phase_step))
        self.phase = (self.phase + dp) % TWO_PI
        self.contacts = np.asarray(y[self._contacts], dtype=float).copy()
        self.root_vel = np.asarray(y[self._vel], dtype=float).copy()
        return np.asarray(q + delta, dtype=float)
