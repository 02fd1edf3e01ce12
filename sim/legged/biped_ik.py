"""Analytic forward and inverse kinematics of the biped's 6-DOF legs.

The leg is read off the compiled model, never typed in: for each side the chain
``torso -> <side>_hip_yaw_link -> _hip_roll_link -> _hip_pitch_link -> _knee_link ->
_ankle_pitch_link -> _ankle_roll_link`` carrying the ``<side>_foot`` site, with joint axes
z, x, y, y, y, x and all bodies unrotated relative to their parents. The hip roll and pitch
axes meet in the hip centre ``H``, which lies on the hip yaw axis (so it does not move with
yaw); the ankle pitch and roll axes meet in the ankle ``A``. With ``t`` the knee relative to
the hip centre, ``s`` the ankle relative to the knee (both in the leg's sagittal plane, y = 0)
and ``f`` the foot site relative to the ankle:

    R    = Rz(q0) Rx(q1) Ry(q2 + q3 + q4) Rx(q5)                    (foot orientation)
    foot = H + Rz(q0) Rx(q1) Ry(q2) (t + Ry(q3) (s + Ry(q4) Rx(q5) f))

IK inverts this in closed form, as for the ROBOTIS OP3 and Kajita's textbook leg: the ankle is
``A = foot - R f``; the hip seen from the ankle in the foot frame, ``r = R^T (H - A)``, fixes the
ankle roll (it must bring ``r`` into the sagittal plane), the knee (law of cosines on ``|r|``)
and the ankle pitch; the hip's rotation ``Rz Rx Ry`` is then ``R Rx(-q5) Ry(-q3 - q4)``, from
which yaw, roll and pitch are read. Each closed form has two roots; the one inside the
joint's range is kept. Where both knee roots fit (the range reaches below 0 and the knee is
nearly straight) the bent one is returned, so round trips hold for knees in [0, hi].
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from robopfnn.errors import ConfigError
from robopfnn.geometry import (
    in_range,
    rot_x,
    rot_y,
    rot_z,
    sagittal_angle,
    two_link_knee,
    wrap_angle,
)
from sim.legged.leg_ik import UnreachableError

SIDES: tuple[str, ...] = ("left", "right")
"""Leg names of the biped, in actuator order."""

LEG_JOINTS: tuple[str, ...] = (
    "hip_yaw", "hip_roll", "hip_pitch", "knee", "ankle_pitch", "ankle_roll",
)
"""Joints of one leg from the torso outwards; actuator ``<side>_<joint>``."""

_X, _Y, _Z = np.eye(3)
_AXES = (_Z, _X, _Y, _Y, _Y, _X)
_LINKS = (
    "hip_yaw_link", "hip_roll_link", "hip_pitch_link", "knee_link", "ankle_pitch_link",
    "ankle_roll_link",
)


@dataclass(frozen=True)
class BipedLegGeometry:
    """One leg's geometry in the torso frame.

    Attributes:
        name: Side (``"left"``).
        yaw_point: Hip yaw joint relative to the torso body origin, ``(3,)`` [m].
        hip: Hip centre (roll and pitch axes) relative to the torso origin, ``(3,)`` [m];
            directly below ``yaw_point``.
        knee_offset: Knee joint relative to the hip centre, ``(3,)`` with y = 0 [m].
        ankle_offset: Ankle (pitch and roll axes) relative to the knee, ``(3,)`` with y = 0 [m].
        foot_offset: Foot site relative to the ankle, ankle-roll frame, ``(3,)`` [m].
        ranges: Joint ranges ``(6, 2)`` [rad] in the order of :data:`LEG_JOINTS`; they select
            the IK branch.
    """

    name: str
    yaw_point: np.ndarray
    hip: np.ndarray
    knee_offset: np.ndarray
    ankle_offset: np.ndarray
    foot_offset: np.ndarray
    ranges: np.ndarray

    @property
    def thigh_length(self) -> float:
        """Hip centre to knee [m]."""
        return float(np.linalg.norm(self.knee_offset))

    @property
    def shin_length(self) -> float:
        """Knee to ankle [m]."""
        return float(np.linalg.norm(self.ankle_offset))


def biped_leg_fk(leg: BipedLegGeometry, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Foot site position ``(3,)`` [m] and orientation ``(3, 3)`` in the torso frame for the
    leg's joint angles ``q`` ``(6,)`` [rad] (order of :data:`LEG_JOINTS`)."""
    q0, q1, q2, q3, q4, q5 = (float(x) for x in q)
    hip_rot = rot_z(q0) @ rot_x(q1) @ rot_y(q2)
    foot_rot = hip_rot @ rot_y(q3 + q4) @ rot_x(q5)
    ankle = leg.hip + hip_rot @ (leg.knee_offset + rot_y(q3) @ leg.ankle_offset)
    return ankle + foot_rot @ leg.foot_offset, foot_rot


def biped_leg_ik(leg: BipedLegGeometry, foot: np.ndarray, rot: np.ndarray) -> np.ndarray:
    """Joint angles ``(6,)`` [rad] that put the foot site at ``foot`` ``(3,)`` [m] with
    orientation ``rot`` ``(3, 3)``, both in the torso frame.

    Raises:
        UnreachableError: the ankle is closer to or farther from the hip than the leg reaches.
    """
    rot = np.asarray(rot, dtype=float)
    ankle = np.asarray(foot, dtype=float) - rot @ leg.foot_offset
    r = rot.T @ (leg.hip - ankle)  # hip seen from the ankle, foot frame
    # Rx(q5) r must lie in the x-z plane: two roots pi apart, of which at most one fits a
    # range narrower than pi (the one with the hip above the ankle when both are outside).
    q5 = math.atan2(float(r[1]), float(r[2]))
    if not in_range(leg.ranges[5], q5):
        q5 = min(q5, wrap_angle(q5 + math.pi), key=lambda x: not in_range(leg.ranges[5], x))
    u = rot_x(q5) @ r  # = -(Ry(-q3-q4) t + Ry(-q4) s)
    t, s = leg.knee_offset, leg.ankle_offset
    la, lb = leg.thigh_length, leg.shin_length
    d2 = float(u[0] ** 2 + u[2] ** 2)
    q3 = two_link_knee(t, s, (la, lb), d2, leg.ranges[3])
    if q3 is None:
        raise UnreachableError(
            f"{leg.name}: ankle is {math.sqrt(d2):.4f} m from the hip, outside "
            f"[{abs(la - lb):.4f}, {la + lb:.4f}] m"
        )
    # -u = Ry(-q4) w with w = Ry(-q3) t + s, and Ry(-q4) adds q4 to the angle.
    w = rot_y(-q3) @ t + s
    q4 = wrap_angle(sagittal_angle(-u) - sagittal_angle(w))
    hip_rot = rot @ rot_x(-q5) @ rot_y(-q3 - q4)  # = Rz(q0) Rx(q1) Ry(q2)
    q1 = math.asin(max(-1.0, min(1.0, float(hip_rot[2, 1]))))
    q2 = math.atan2(-float(hip_rot[2, 0]), float(hip_rot[2, 2]))
    q0 = math.atan2(-float(hip_rot[0, 1]), float(hip_rot[1, 1]))
    # The same rotation is also Rz(q0 + pi) Rx(pi - q1) Ry(q2 + pi): keep the one in range.
    hip = np.array([q0, q1, q2])
    other = np.array([wrap_angle(q0 + math.pi), wrap_angle(math.pi - q1), wrap_angle(q2 + math.pi)])
    if not all(in_range(leg.ranges[k], hip[k]) for k in range(3)) and all(
        in_range(leg.ranges[k], other[k]) for k in range(3)
    ):
        hip = other
    return np.array([*hip, q3, q4, q5])


def _body(model: mujoco.MjModel, name: str) -> int:
    bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
    if bid < 0:
        raise ConfigError(f"model has no body {name!r}")
    return int(bid)


def biped_leg_geometry(
    model: mujoco.MjModel, side: str, base_body: str = "torso"
) -> BipedLegGeometry:
    """Derive one leg's :class:`BipedLegGeometry` from a compiled model.

    Raises:
        ConfigError: the chain is missing, has other joints, axes or rotated bodies, or its
            axes do not meet where the closed form needs them to.
    """
    parent = _body(model, base_body)
    anchors = []  # joint anchor of each link, in the torso frame at q = 0
    origin = np.zeros(3)
    ranges = np.empty((6, 2))
    for link, axis, joint in zip(_LINKS, _AXES, LEG_JOINTS, strict=True):
        name = f"{side}_{link}"
        b = _body(model, name)
        if int(model.body_parentid[b]) != parent:
            raise ConfigError(f"leg {side!r}: body {name!r} is not a child of the previous link")
        if not np.allclose(model.body_quat[b], [1.0, 0.0, 0.0, 0.0]):
            raise ConfigError(f"body {name!r} must not be rotated relative to its parent")
        if model.body_jntnum[b] != 1:
            raise ConfigError(f"body {name!r} must carry exactly one joint for analytic leg IK")
        j = int(model.body_jntadr[b])
        jname = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j)
        if (jname != f"{side}_{joint}" or model.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE
                or not np.allclose(model.jnt_axis[j], axis)):
            raise ConfigError(f"body {name!r} must carry hinge {side}_{joint} about {axis}")
        origin = origin + model.body_pos[b]
        anchors.append(origin + model.jnt_pos[j])
        ranges[LEG_JOINTS.index(joint)] = model.jnt_range[j]
        parent = b
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, f"{side}_foot")
    if site < 0 or int(model.site_bodyid[site]) != parent:
        raise ConfigError(f"leg {side!r}: no site {side}_foot on body {side}_ankle_roll_link")
    if not np.allclose(model.site_quat[site], [1.0, 0.0, 0.0, 0.0]):
        raise ConfigError(f"site {side}_foot must not be rotated relative to its body")
    yaw, roll, pitch, knee, ankle_p, ankle_r = anchors
    if not (np.allclose(roll, pitch) and np.allclose(ankle_p, ankle_r)):
        raise ConfigError(f"leg {side!r}: hip roll/pitch and ankle pitch/roll axes must meet")
    if not np.allclose(roll[:2], yaw[:2]):
        raise ConfigError(f"leg {side!r}: the hip centre must lie on the hip yaw axis")
    t, s = knee - pitch, ankle_p - knee
    if abs(t[1]) > 1e-9 or abs(s[1]) > 1e-9:
        raise ConfigError(f"leg {side!r}: knee and ankle must lie in the hip's x-z plane")
    foot = origin + model.site_pos[site] - ankle_r
    return BipedLegGeometry(side, yaw.copy(), roll.copy(), t.copy(), s.copy(), foot.copy(),
                            ranges)


class BipedKinematics:
    """FK and IK of both legs of the biped, read from a compiled model.

    Args:
        model: Compiled biped (bare or in a scene).
        base_body: The torso body.

    Attributes:
        legs: Geometry of the left and right leg.
        qpos_adr: qpos address of each leg joint, ``(2, 6)``.
        actuators: Actuator index of each leg joint, ``(2, 6)``.
    """

    def __init__(self, model: mujoco.MjModel, base_body: str = "torso") -> None:
        self.legs: tuple[BipedLegGeometry, ...] = tuple(
            biped_leg_geometry(model, side, base_body) for side in SIDES
        )
        act = np.empty((2, 6), dtype=int)
        adr = np.empty((2, 6), dtype=int)
        for i, side in enumerate(SIDES):
            for k, joint in enumerate(LEG_JOINTS):
                name = f"{side}_{joint}"
                a = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name)
                if a < 0 or int(model.actuator_trnid[a, 0]) != model.joint(name).id:
                    raise ConfigError(f"no actuator {name!r} driving joint {name!r}")
                act[i, k] = a
                adr[i, k] = model.jnt_qposadr[model.joint(name).id]
        self.actuators: np.ndarray = act
        self.qpos_adr: np.ndarray = adr

    def leg_q(self, q: np.ndarray) -> np.ndarray:
        """The legs' joint angles ``(2, 6)`` out of all actuated angles ``(nu,)``."""
        return np.asarray(q, dtype=float)[self.actuators]

    def fk(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Foot sites ``(2, 3)`` [m] and orientations ``(2, 3, 3)`` in the torso frame for all
        actuated joint angles ``q`` ``(nu,)`` [rad]."""
        out = [biped_leg_fk(leg, qi) for leg, qi in zip(self.legs, self.leg_q(q), strict=True)]
        return np.stack([p for p, _ in out]), np.stack([r for _, r in out])

    def ik(self, feet: np.ndarray, rots: np.ndarray) -> np.ndarray:
        """Leg joint angles ``(2, 6)`` [rad] for foot sites ``(2, 3)`` [m] and orientations
        ``(2, 3, 3)`` in the torso frame."""
        return np.stack([biped_leg_ik(leg, p, r) for leg, p, r in zip(self.legs, feet, rots,
                                                                        strict=True)])
