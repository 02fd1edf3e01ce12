"""Loading a PFNN model file into the arm controller, checked against the scene it will drive."""

from __future__ import annotations

from pathlib import Path

import mujoco

from robopfnn.controller import ArmControllerConfig, ArmPFNNController, FutureFn, feature_config_for
from robopfnn.modelfile import load_model
from robopfnn.models import default_model_path
from robopfnn.runtime import PFNNRuntime
from sim.arm_features import arm_feature_spec
from sim.guide import GuideField
from sim.robot import actuated_joint_names


def load_arm_controller(
    model: mujoco.MjModel,
    model_path: Path | None = None,
    *,
    robot: str = "arm",
    mode: str = "cubic",
    distmax: float = 0.25,
    config: ArmControllerConfig | None = None,
    guide: GuideField | None = None,
) -> ArmPFNNController:
    """The PFNN controller of ``model_path`` (default: the shipped model) for scene ``model``.

    A model trained with the obstacle-aware guide (input group ``guide_future``) gets the
    scene's :class:`sim.guide.GuideField` (goal from the scene's goal site): ``guide`` when
    the caller already has it, else one built here.

    Raises:
        ModelMismatchError: the file is for another robot, joint order or feature layout.
    """
    path = default_model_path(robot) if model_path is None else Path(model_path)
    joints = actuated_joint_names(model)
    pfnn = load_model(path, robot=robot, joint_names=joints)
    spec = arm_feature_spec(model, distmax)
    runtime = PFNNRuntime(pfnn, mode=mode)  # type: ignore[arg-type]
    feature_cfg = feature_config_for(pfnn.input_layout)
    future_fn: FutureFn | None = None
    if feature_cfg.guide == "field":
        future_fn = (guide if guide is not None else GuideField(model)).future
    return ArmPFNNController(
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
