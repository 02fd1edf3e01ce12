"""The deploy seam: a PFNN target source that the hardware streaming loop can call.

:func:`make_target_source` builds the same scene a rollout would (goal, obstacles, seed), a
*kinematic* copy of it (no physics: only forward kinematics of the measured joint angles, for
the end-effector position and the obstacle features) and the same PFNN controller. Each call
takes measured joint angles and velocities and returns joint targets, or None once the end
effector is within tolerance of the goal. ``hardware.stream`` calls it and never imports sim.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import mujoco
import numpy as np

from robopfnn.errors import ConfigError
from sim import arm_features as feats
from sim.goals import scene_for_goal
from sim.pfnn_policy import load_arm_controller
from sim.rollout import observe_data
from sim.scenes import compile_scene

TargetSource = Callable[[np.ndarray, np.ndarray], "np.ndarray | None"]


class PFNNTargetSource:
    """Measured ``(q, dq)`` in, joint targets out (None when the goal is reached).

    Args:
        model: Compiled scene (robot, obstacles, goal).
        controller: The PFNN arm controller.
        tolerance_m: Goal tolerance [m].
        distmax: Feature range [m] (as in training).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        controller: object,
        tolerance_m: float = 0.02,
        distmax: float = 0.25,
    ) -> None:
        self.model = model
        self.data = mujoco.MjData(model)
        mujoco.mj_forward(model, self.data)
        self.controller = controller
        self._jac = bool(getattr(controller, "link_jacobian", False))
        self.tolerance_m = tolerance_m
        self.spec = feats.arm_feature_spec(model, distmax)
        jnt = model.actuator_trnid[:, 0]
        self.qpos_adr = model.jnt_qposadr[jnt]
        self.dof_adr = model.jnt_dofadr[jnt]
        self.n = int(model.nu)
        self._started = False

    def __call__(self, q_meas: np.ndarray, dq_meas: np.ndarray) -> np.ndarray | None:
        q = np.asarray(q_meas, dtype=float)
        dq = np.asarray(dq_meas, dtype=float)
        if q.shape != (self.n,) or dq.shape != (self.n,):
            raise ConfigError(
                f"measured state must be two ({self.n},) arrays, got {q.shape}, {dq.shape}"
            )
        self.data.qpos[self.qpos_adr] = q
        self.data.qvel[self.dof_adr] = dq
        mujoco.mj_kinematics(self.model, self.data)
        obs = observe_data(self.model, self.data, self.spec, self.qpos_adr, self.dof_adr, self._jac)
        if float(np.linalg.norm(obs.goal_offset)) < self.tolerance_m:
            return None
        if not self._started:
            self.controller.reset()  # type: ignore[attr-defined]
            self._started = True
        return np.asarray(self.controller.step(obs))  # type: ignore[attr-defined]


def make_target_source(
    robot: str, goal: np.ndarray, model_path: Path | None, *, obstacles: int, seed: int
) -> TargetSource:
    """PFNN target source for ``robot`` reaching ``goal`` among ``obstacles`` seeded obstacles."""
    scene = scene_for_goal(robot, goal, obstacles=obstacles, seed=seed)
    model = compile_scene(scene)
    return PFNNTargetSource(
        model,
        load_arm_controller(model, model_path, robot=robot, goal_posture=np.asarray(scene.q_goal)),
    )
