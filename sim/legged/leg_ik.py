"""Analytic forward and inverse kinematics of a 3-DOF leg (abduction, hip, knee).

The leg is read off the compiled model, never typed in: for each leg the chain
``trunk -> <leg>_abduction_link -> <leg>_thigh -> <leg>_calf -> <leg>_foot`` (site) with an
abduction joint about x and hip and knee joints about y, all bodies unrotated relative to their
parents. With hip centre ``H`` (abduction axis point in the trunk frame), the thigh joint at
offset ``o`` from it, the knee at offset ``a`` from the thigh joint and the foot at ``b`` from the
knee (``a`` and ``b`` in the leg's sagittal plane, y = 0):

    foot = H + Rx(q0) (o + Ry(q1) (a + Ry(q2) b))

IK inverts this in closed form: the abduction angle puts the foot in the sagittal plane at the
lateral offset ``o_y``; hip and knee then solve a planar two-link chain by the law of cosines.
Of the two solutions of each, the one inside the joint's range is kept (knees point backwards).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from robopfnn.errors import ConfigError
from robopfnn.geometry import rot_x, rot_y, sagittal_angle, two_link_knee, wrap_angle

LEGS: tuple[str, ...] = ("fl", "fr", "hl", "hr")
"""Leg names of the quadruped, in actuator order."""

_AXES = (np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0]), np.array([0.0, 1.0, 0.0]))


class UnreachableError(ConfigError):
    """A foot target lies outside the leg's workspace."""


@dataclass(frozen=True)
class LegGeometry:
    """One leg's geometry in the trunk frame.

    Attributes:
        name: Leg name (``"fl"``).
        hip: Abduction axis point relative to the trunk body origin, ``(3,)`` [m].
        thigh_offset: Hip (pitch) joint relative to the abduction point, abduction frame,
            ``(3,)`` [m].
        knee_offset: Knee joint relative to the hip joint, thigh frame, ``(3,)`` with y = 0 [m].
        foot_offset: Foot site relative to the knee joint, calf frame, ``(3,)`` with y = 0 [m].
        abduction_range: Abduction joint range ``(lo, hi)`` [rad]; selects the IK branch.
        knee_range: Knee joint range ``(lo, hi)`` [rad]; selects the IK branch.
    """

    name: str
    hip: np.ndarray
    thigh_offset: np.ndarray
    knee_offset: np.ndarray
    foot_offset: np.ndarray
    abduction_range: tuple[float, float]
    knee_range: tuple[float, float]

    @property
    def thigh_length(self) -> float:
        """Hip joint to knee joint [m]."""
        return float(np.hypot(self.knee_offset[0], self.knee_offset[2]))

    @property
    def calf_length(self) -> float:
        """Knee joint to foot site [m]."""
        return float(np.hypot(self.foot_offset[0], self.foot_offset[2]))


def leg_fk(leg: LegGeometry, q: np.ndarray) -> np.ndarray:
    """Foot site position in the trunk frame, ``(3,)`` [m], for joint angles ``q`` ``(3,)``."""
    q0, q1, q2 = (float(x) for x in q)
    knee = leg.knee_offset + rot_y(q2) @ leg.foot_offset
    return leg.hip + rot_x(q0) @ (leg.thigh_offset + rot_y(q1) @ knee)


def leg_ik(leg: LegGeometry, foot: np.ndarray) -> np.ndarray:
    """Joint angles ``(3,)`` [rad] that put the foot site at ``foot`` (trunk frame, [m]).

    Unique for feet below the hip in the abduction frame (the walking workspace); above it, where
    two abduction angles may both fit the joint range, the foot-below one is returned.

    Raises:
        UnreachableError: the target is closer to or farther from the hip than the leg reaches.
    """
    p = np.asarray(foot, dtype=float) - leg.hip
    oy = float(leg.thigh_offset[1])
    r = math.hypot(p[1], p[2])
    if r < abs(oy):
        raise UnreachableError(f"{leg.name}: foot {foot} is inside the abduction offset {oy} m")
    # Rx(-q0) p must have y = oy: r cos(q0 - phi) = oy. Of the two roots keep the one inside
    # the abduction range; if both are, the one with the foot below the hip, whose local
    # z = -r sin(q0 - phi) <= 0, i.e. q0 - phi = +acos(oy / r).
    phi = math.atan2(p[2], p[1])
    delta = math.acos(max(-1.0, min(1.0, oy / r)))
    lo0, hi0 = leg.abduction_range
    q0 = min((wrap_angle(phi + delta), wrap_angle(phi - delta)),
             key=lambda x: not lo0 - 1e-9 <= x <= hi0 + 1e-9)
    local = rot_x(-q0) @ p
    t = local - leg.thigh_offset  # planar target for the thigh/calf chain, (x, ., z)
    a, b = leg.knee_offset, leg.foot_offset
    la, lb = leg.thigh_length, leg.calf_length
    d2 = float(t[0] ** 2 + t[2] ** 2)
    q2 = two_link_knee(a, b, (la, lb), d2, leg.knee_range)
    if q2 is None:
        raise UnreachableError(
            f"{leg.name}: foot {foot} is {math.sqrt(d2):.4f} m from the hip joint, outside "
            f"[{abs(la - lb):.4f}, {la + lb:.4f}] m"
        )
    v = a + rot_y(q2) @ b
    q1 = wrap_angle(sagittal_angle(v) - sagittal_angle(t))
    return np.array([q0, q1, q2])


def _body(model: mujoco.MjModel, name: str) -> int:
    bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
    if bid < 0:
        raise ConfigError(f"model has no body {name!r}")
    return int(bid)


def _one_joint(model: mujoco.MjModel, body: int, axis: np.ndarray) -> tuple[int, np.ndarray]:
    name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, body)
    if model.body_jntnum[body] != 1:
        raise ConfigError(f"body {name!r} must carry exactly one joint for analytic leg IK")
    j = int(model.body_jntadr[body])
    if model.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE or not np.allclose(
        model.jnt_axis[j], axis
    ):
        raise ConfigError(f"joint of body {name!r} must be a hinge about {axis.tolist()}")
    if not np.allclose(model.body_quat[body], [1.0, 0.0, 0.0, 0.0]):
        raise ConfigError(f"body {name!r} must not be rotated relative to its parent")
    return j, model.jnt_pos[j].copy()


def leg_geometry(model: mujoco.MjModel, leg: str, base_body: str = "trunk") -> LegGeometry:
    """Derive one leg's :class:`LegGeometry` from a compiled model.

    Raises:
        ConfigError: the chain is missing, has other joints or axes, or rotated bodies.
    """
    base = _body(model, base_body)
    bodies = [_body(model, f"{leg}_{part}") for part in ("abduction_link", "thigh", "calf")]
    parents = [base, *bodies[:2]]
    for b, parent in zip(bodies, parents, strict=True):
        if int(model.body_parentid[b]) != parent:
            raise ConfigError(f"leg {leg!r}: bodies are not a chain under {base_body!r}")
    anchors = [_one_joint(model, b, ax) for b, ax in zip(bodies, _AXES, strict=True)]
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, f"{leg}_foot")
    if site < 0 or int(model.site_bodyid[site]) != bodies[2]:
        raise ConfigError(f"leg {leg!r}: no site {leg}_foot on body {leg}_calf")
    (aj, j0), (_, j1), (kj, j2) = anchors
    hip = model.body_pos[bodies[0]] + j0
    thigh = model.body_pos[bodies[1]] + j1 - j0
    knee = model.body_pos[bodies[2]] + j2 - j1
    foot = model.site_pos[site] - j2
    if abs(knee[1]) > 1e-9 or abs(foot[1]) > 1e-9:
        raise ConfigError(f"leg {leg!r}: knee and foot must lie in the hip joint's x-z plane")
    abd = (float(model.jnt_range[aj, 0]), float(model.jnt_range[aj, 1]))
    kne = (float(model.jnt_range[kj, 0]), float(model.jnt_range[kj, 1]))
    return LegGeometry(leg, hip.copy(), thigh.copy(), knee.copy(), foot.copy(), abd, kne)


class QuadrupedKinematics:
    """FK and IK of all four legs, in actuator order (``fl fr hl hr`` x abduction, hip, knee).

    Args:
        model: Compiled quadruped (bare or in a scene).
        legs: Leg names in actuator order.
    """

    def __init__(self, model: mujoco.MjModel, legs: tuple[str, ...] = LEGS) -> None:
        self.legs: tuple[LegGeometry, ...] = tuple(leg_geometry(model, name) for name in legs)
        names = []
        for i in range(model.nu):
            jid = int(model.actuator_trnid[i, 0])
            names.append(mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, jid))
        expected = [f"{leg}_{j}" for leg in legs for j in ("abduction", "hip", "knee")]
        if names != expected:
            raise ConfigError(f"actuators {names} are not the legs' joints in order {expected}")

    @property
    def hips(self) -> np.ndarray:
        """Hip centres in the trunk frame, ``(4, 3)`` [m]."""
        return np.stack([leg.hip for leg in self.legs])

    def fk(self, q: np.ndarray) -> np.ndarray:
        """Foot positions in the trunk frame, ``(4, 3)`` [m], for joint angles ``(12,)``."""
        q = np.asarray(q, dtype=float).reshape(len(self.legs), 3)
        return np.stack([leg_fk(leg, qi) for leg, qi in zip(self.legs, q, strict=True)])

    def ik(self, feet: np.ndarray) -> np.ndarray:
        """Joint angles ``(12,)`` [rad] for foot positions ``(4, 3)`` in the trunk frame [m]."""
        feet = np.asarray(feet, dtype=float)
        return np.concatenate([leg_ik(leg, p) for leg, p in zip(self.legs, feet, strict=True)])
