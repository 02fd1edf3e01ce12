"""Loading a PFNN model file into the arm controller, checked against the scene it will drive."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from robopfnn.controller import ArmControllerConfig, ArmPFNNController, FutureFn, feature_config_for
from robopfnn.errors import ConfigError
from robopfnn.models import default_model_path
from robopfnn.pfnn.modelfile import load_model
from robopfnn.pfnn.runtime import PFNNRuntime
from sim.arm.features import arm_feature_spec, goal_world
from sim.arm.guide import GuideField
from sim.config import Mode
from sim.robot import actuated_joint_names


def load_arm_controller(
    model: mujoco.MjModel,
    model_path: Path | None = None,
    *,
    robot: str = "arm",
    mode: Mode = "cubic",
    distmax: float = 0.25,
    config: ArmControllerConfig | None = None,
    guide: GuideField | None = None,
    goal_posture: np.ndarray | None = None,
) -> ArmPFNNController:
    """The PFNN controller of ``model_path`` (default: the shipped model) for scene ``model``.

    A model trained with the obstacle-aware guide (input group ``guide_future``) gets the
    scene's :class:`sim.arm.guide.GuideField` (goal from the scene's goal site): ``guide`` when
    the caller already has it, else one built here. A model with a goal-posture input gets
    ``goal_posture`` (the scene's goal witness, :attr:`sim.scene.Scene.q_goal`) when given,
    else an IK solution for the scene's goal site from the home pose
    (:func:`sim.arm.expert.solve_position_ik`, kinematic: it ignores obstacles).

    Raises:
        ModelMismatchError: the file is for another robot, joint order or feature layout.
    """
    path = default_model_path(robot) if model_path is None else Path(model_path)
    joints = actuated_joint_names(model)
    pfnn = load_model(path, robot=robot, joint_names=joints)
    spec = arm_feature_spec(model, distmax)
    runtime = PFNNRuntime(pfnn, mode=mode)
    feature_cfg = feature_config_for(pfnn.input_layout)
    future_fn: FutureFn | None = None
    if feature_cfg.guide == "field":
        future_fn = (guide if guide is not None else GuideField(model)).future
    ctrl = ArmPFNNController(
        runtime,
        pfnn.input_layout,
        pfnn.output_layout,
        n_joints=len(joints),
        n_links=spec.n_links,
        control_period_s=pfnn.control_period_s,
        feature_cfg=feature_cfg,
        cfg=config,
        future_fn=future_fn,
    )
    if feature_cfg.goal_posture:
        ctrl.builder.set_goal_posture(
            goal_witness(model) if goal_posture is None or len(goal_posture) == 0 else goal_posture
        )
    return ctrl


def goal_witness(model: mujoco.MjModel) -> np.ndarray:
    """Joint angles ``(n,)`` reaching the scene's goal site, from the home pose (kinematic IK).

    Raises:
        ConfigError: the IK finds none (the goal is out of reach or blocked).
    """
    from sim.arm.expert import solve_position_ik

    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    q = solve_position_ik(model, goal_world(data, arm_feature_spec(model)))  # from home
    if q is None:
        raise ConfigError("no joint posture reaches the goal (the PFNN needs one)")
    return np.asarray(q, dtype=float)
