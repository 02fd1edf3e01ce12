"""One clip onto one robot: map check, targets, IK, floor, timing.

:func:`retarget_clip` runs the steps of :mod:`sim.replay` in order and returns a
:class:`RetargetedClip`: the configurations at the clip's frames and the times at which the
servos can play them. For a floating base the result is then set on the floor from the
lowest foot point (its height in stance, fitted as the motion pipeline fits the ground), and
lifted on any frame where a foot would still sink.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import mujoco
import numpy as np

from robopfnn.motion.clip import Clip
from robopfnn.motion.contacts import fit_ground
from sim.replay.maps import RetargetMap, check_skeleton
from sim.replay.retarget import RetargetConfig, Retargeter
from sim.replay.robot_frames import RobotFrames
from sim.replay.targets import TargetTrajectory, build_targets
from sim.replay.timing import stretched_times
from sim.replay.zmp import balanced_times, support_and_com
from sim.robot import actuated_joint_names, robot_info


@dataclass(frozen=True)
class RetargetedClip:
    """A clip retargeted onto a robot.

    Attributes:
        robot: Robot name.
        model: The robot scene the configurations belong to.
        qpos: ``(F, nq)`` configurations at the clip's frames.
        t_s: ``(F,)`` times [s] at which the servos can play them (stretched where needed).
        targets: What the IK followed.
        speed: Playback speed factor the times include [-].
        qp_failures: IK steps without a QP solution.
        floor_shift_m: Height added to the base to put the lowest stance foot on the floor [m].
        ik_steps: IK steps taken.
        pin_releases: IK steps on which stance pins were held softly.
        rmap: The map it was retargeted with.
    """

    robot: str
    model: mujoco.MjModel
    qpos: np.ndarray
    t_s: np.ndarray
    targets: TargetTrajectory
    speed: float
    qp_failures: int
    floor_shift_m: float
    ik_steps: int = 0
    pin_releases: int = 0
    rmap: RetargetMap | None = None

    @property
    def joint_names(self) -> tuple[str, ...]:
        return actuated_joint_names(self.model)

    @property
    def q(self) -> np.ndarray:
        """Actuated joint angles ``(F, nu)`` [rad], actuator order."""
        return self.qpos[:, self.model.jnt_qposadr[self.model.actuator_trnid[:, 0]]]

    @property
    def time_stretch(self) -> float:
        """Played duration over the clip's own duration at ``speed`` [-] (1 = not slowed)."""
        nominal = (len(self.t_s) - 1) / self.targets.fps / self.speed
        return float(self.t_s[-1] / nominal) if nominal > 0 else 1.0


def retarget_clip(
    clip: Clip,
    robot: str,
    model: mujoco.MjModel,
    rmap: RetargetMap,
    joint_speeds: Mapping[str, float],
    config: RetargetConfig | None = None,
    speed: float = 1.0,
    progress: bool = False,
) -> RetargetedClip:
    """Retarget ``clip`` onto ``robot`` (see the module docstring).

    Args:
        clip: A labelled clip (:func:`robopfnn.motion.labelling.label_bvh`).
        robot: Robot name.
        model: Its scene.
        rmap: The map (checked against the clip and the model first).
        joint_speeds: Highest joint speeds [rad/s] by joint name (the servos' no-load speeds).
        config: IK settings.
        speed: Play the clip this many times faster [-].
        progress: Show a progress bar.
    """
    check_skeleton(rmap, clip.joint_names, clip.contact_names, clip.source or "the clip")
    ik = Retargeter(model, rmap, robot, joint_speeds, config)
    traj = build_targets(clip, rmap, RobotFrames(model))
    result = ik.retarget(traj, progress=progress)
    qpos = result.qpos
    shift = 0.0
    if ik.floating:
        qpos, shift = settle_on_floor(model, qpos, robot_info(robot).foot_geoms, traj)
    names = actuated_joint_names(model)
    v = np.array([joint_speeds.get(n, np.inf) for n in names])
    q = qpos[:, model.jnt_qposadr[model.actuator_trnid[:, 0]]]
    t_s = stretched_times(q, 1.0 / (clip.fps * speed), v)
    if ik.balance is not None:  # slowed where its momentum would tip the robot
        info = robot_info(robot)
        com, hulls = support_and_com(model, qpos, model.body(info.base_body).id,
                                     [model.geom(g).id for g in info.foot_geoms])  # fmt: skip
        t_s = balanced_times(com, hulls, t_s, ik.cfg.zmp_margin_m, ik.cfg.max_stretch)
    return RetargetedClip(robot, model, qpos, t_s, traj, speed, result.qp_failures, shift,
                          result.ik_steps, result.pin_releases, rmap)  # fmt: skip


def lowest_points(model: mujoco.MjModel, qpos: np.ndarray, geoms: tuple[str, ...]) -> np.ndarray:
    """Height [m] of the lowest point of each named geom, ``(F, G)``, for every configuration."""
    data = mujoco.MjData(model)
    ids = [model.geom(g).id for g in geoms]
    out = np.empty((len(qpos), len(ids)))
    for f, qp in enumerate(qpos):
        data.qpos[:] = qp
        mujoco.mj_kinematics(model, data)
        for k, g in enumerate(ids):
            out[f, k] = geom_bottom(model, data, g)
    return out


def geom_bottom(model: mujoco.MjModel, data: mujoco.MjData, g: int) -> float:
    """World height [m] of the lowest point of geom ``g`` (sphere, capsule, box, cylinder)."""
    rot = data.geom_xmat[g].reshape(3, 3)
    size = model.geom_size[g]
    z = float(data.geom_xpos[g][2])
    kind = model.geom_type[g]
    if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
        return z - size[0]
    if kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
        return z - abs(rot[2, 2]) * size[1] - size[0]
    if kind == mujoco.mjtGeom.mjGEOM_BOX:
        return z - float(np.abs(rot[2]) @ size)
    if kind == mujoco.mjtGeom.mjGEOM_CYLINDER:
        return z - abs(rot[2, 2]) * size[1] - np.sqrt(max(0.0, 1 - rot[2, 2] ** 2)) * size[0]
    return z - float(model.geom_rbound[g])


def settle_on_floor(
    model: mujoco.MjModel, qpos: np.ndarray, feet: tuple[str, ...], traj: TargetTrajectory
) -> tuple[np.ndarray, float]:
    """Shift a floating base so the fitted floor under the feet is at 0, then lift the frames
    where a foot still sinks; returns the new ``qpos`` and the shift [m]."""
    low = lowest_points(model, qpos, feet)  # (F, G)
    pts = np.zeros((*low.shape, 3))
    pts[..., 2] = low
    shift = -fit_ground(pts, list(range(len(feet))), traj.fps, up_axis=2)
    out = qpos.copy()
    out[:, 2] += shift
    sink = np.maximum(0.0, -(low.min(axis=1) + shift))
    out[:, 2] += sink
    return out, float(shift)
