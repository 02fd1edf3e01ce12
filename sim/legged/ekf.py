"""An extended Kalman filter for a legged robot's base on a rig: the IMU and the stance feet's
leg kinematics fused, after Bloesch et al., "State estimation for legged robots: consistent
fusion of leg kinematics and IMU" (RSS 2012 / 2013).

The state (:class:`EkfState`) is the base's position and velocity in the world, its attitude,
the accelerometer's and the gyro's biases, and each foot's position in the world (its sole's
centre: a sphere's centre, a box's): ``15 + 3F`` error coordinates, the attitude's error a
rotation vector in the base frame (``R = R_hat Exp(dphi)``, an error-state filter), the rest
additive. The IMU drives the prediction (:func:`propagate`): ``r += v dt + (R(a - b_a) + g)
dt^2 / 2``, ``v += (R(a - b_a) + g) dt``, ``R <- R Exp((w - b_g) dt)``; a stance foot stays
where it is but for a random walk (its slip), larger where the PFNN is less sure of the
contact (:func:`slip_std`), and for turning about its lowest point (:func:`pivot`: a sphere
rolls, a box tips over its edge). Each tick the filter is corrected (:func:`measure`) by

- every stance foot's position relative to the base in the base frame, ``R^T (p_i - r)``,
  against the leg kinematics of the measured joints;
- every stance foot's height, against the floor's (where the scene's floor is flat);
- the attitude the IMU's own filter reports, ``Log(R_imu^T R)`` against 0 (the IMU's yaw has
  no absolute reference: the first reading is taken as the scene's start heading, as
  :class:`sim.legged.odometry.ImuLegOdometry` takes it).

A foot counts as in stance by the rule of :class:`sim.legged.odometry.LegOdometry` (among the
lowest, and predicted in contact by the PFNN where it predicts contacts); a foot that enters
stance is re-initialised where the kinematics put it, its covariance reset to a large one and
decorrelated from the rest, as the paper does, so that a touchdown carries no information
about the base. :class:`ImuLegEkf` is the :class:`sim.deploy.BaseStateSource` around it;
:class:`EkfNoise` holds its noise settings (documented in docs/benchmarks.md).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

import mujoco
import numpy as np

from robopfnn.errors import ConfigError
from robopfnn.geometry import quat_to_rpy
from sim.deploy import AttitudeSensor, BaseState, free_joint
from sim.legged.odometry import (
    ImuBaseState,
    imu_odometry,
    read_aligned,
    rig_parts,
    stance_feet,
)
from sim.task import Policy, Stage

N_BASE = 15
"""Error coordinates of the base: position, velocity, attitude, accelerometer and gyro bias."""
R_, V_, PHI_, BA_, BG_ = (slice(3 * k, 3 * k + 3) for k in range(5))
"""Where each base block lies in the error vector."""


def skew(v: np.ndarray) -> np.ndarray:
    """``[v]x`` ``(3, 3)``: ``skew(a) @ b == cross(a, b)``."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def so3_exp(w: np.ndarray) -> np.ndarray:
    """The rotation matrix ``(3, 3)`` of rotation vector ``w`` ``(3,)`` [rad] (Rodrigues)."""
    t = float(np.linalg.norm(w))
    k = skew(w)
    if t < 1e-8:
        return np.eye(3) + k + 0.5 * k @ k
    return np.eye(3) + math.sin(t) / t * k + (1.0 - math.cos(t)) / t**2 * k @ k


def so3_log(rot: np.ndarray) -> np.ndarray:
    """The rotation vector ``(3,)`` [rad] of rotation matrix ``rot`` (angle below pi)."""
    c = max(-1.0, min(1.0, 0.5 * (float(np.trace(rot)) - 1.0)))
    t = math.acos(c)
    v = np.array([rot[2, 1] - rot[1, 2], rot[0, 2] - rot[2, 0], rot[1, 0] - rot[0, 1]])
    return 0.5 * v if t < 1e-8 else t / (2.0 * math.sin(t)) * v


def so3_right_jacobian(w: np.ndarray) -> np.ndarray:
    """``J_r(w)`` ``(3, 3)``: ``Exp(w + d) ~ Exp(w) Exp(J_r(w) d)``."""
    t = float(np.linalg.norm(w))
    k = skew(w)
    if t < 1e-6:
        return np.eye(3) - 0.5 * k + k @ k / 6.0
    return np.eye(3) - (1.0 - math.cos(t)) / t**2 * k + (t - math.sin(t)) / t**3 * k @ k


def so3_right_jacobian_inv(w: np.ndarray) -> np.ndarray:
    """``J_r(w)^-1`` ``(3, 3)``: ``Log(Exp(w) Exp(d)) ~ w + J_r(w)^-1 d``."""
    t = float(np.linalg.norm(w))
    k = skew(w)
    if t < 1e-6:
        return np.eye(3) + 0.5 * k + k @ k / 12.0
    return np.eye(3) + 0.5 * k + (1.0 / t**2 - (1.0 + math.cos(t)) / (2 * t * math.sin(t))) * k @ k


@dataclass(frozen=True)
class EkfNoise:
    """The filter's noise settings: process noises as densities of white noise (a standard
    deviation of ``x * sqrt(dt)`` over ``dt``), measurement noises as standard deviations.
    The defaults are those measured best on recorded walks of the shipped PFNNs in rollout
    physics and on the physics rig (validation scenes); docs/benchmarks.md gives the why of
    each.

    Attributes:
        acc: Accelerometer noise [m/s^2 sqrt(s)]: a 50 Hz point sample of a walking robot's
            acceleration (impacts, servo steps) stands for its mean over the tick only so well.
        gyro: Gyro noise [rad/s sqrt(s)].
        acc_bias: Random walk of the accelerometer's bias [m/s^3 sqrt(s)].
        gyro_bias: Random walk of the gyro's bias [rad/s^2 sqrt(s)].
        foot: Random walk of a stance foot on the floor [m/sqrt(s)] (its slip) where the PFNN
            is sure of the contact.
        loose_foot: The same where the PFNN predicts a contact of 0.5 [m/sqrt(s)].
        firm_contact: Predicted contact (0.5..1) from which a stance foot walks by ``foot``.
        kinematics: A stance foot's position relative to the base by the leg kinematics [m]
            (encoder resolution, link lengths, the sole's contact point).
        floor: A stance foot's height above the floor [m] (penetration of the contact).
        attitude: The IMU's own attitude, per axis [rad].
        touchdown: A foot's position where it touches down, before any measurement [m].
        velocity0: The base's velocity when the filter starts [m/s].
        height0: The base's height when the filter starts [m] (the floor gives it).
        acc_bias0: The accelerometer's bias when the filter starts [m/s^2].
        gyro_bias0: The gyro's bias when the filter starts [rad/s].
    """

    acc: float = 1.0
    gyro: float = 0.002
    acc_bias: float = 0.05
    gyro_bias: float = 0.0005
    foot: float = 0.02
    loose_foot: float = 0.3
    firm_contact: float = 0.9
    kinematics: float = 0.003
    floor: float = 0.003
    attitude: float = 0.003
    touchdown: float = 1.0
    velocity0: float = 0.1
    height0: float = 0.05
    acc_bias0: float = 0.3
    gyro_bias0: float = 0.01

    def __post_init__(self) -> None:
        for name, value in vars(self).items():
            if not (value > 0 and math.isfinite(value)):
                raise ConfigError(f"EKF noise {name} = {value} must be positive and finite")
        if not 0.5 < self.firm_contact <= 1.0:
            raise ConfigError(f"EKF firm_contact = {self.firm_contact} must be in (0.5, 1]")


@dataclass(frozen=True)
class EkfState:
    """The filter's nominal state.

    Attributes:
        position: Base position, world ``(3,)`` [m].
        velocity: Base velocity, world ``(3,)`` [m/s].
        rotation: Base orientation, base -> world ``(3, 3)``.
        acc_bias: Accelerometer bias, base frame ``(3,)`` [m/s^2].
        gyro_bias: Gyro bias, base frame ``(3,)`` [rad/s].
        feet: Foot (sole centre) positions, world ``(F, 3)`` [m].
    """

    position: np.ndarray
    velocity: np.ndarray
    rotation: np.ndarray
    acc_bias: np.ndarray
    gyro_bias: np.ndarray
    feet: np.ndarray

    @property
    def dim(self) -> int:
        """Error coordinates ``15 + 3F``."""
        return N_BASE + 3 * len(self.feet)


def boxplus(x: EkfState, dx: np.ndarray) -> EkfState:
    """``x`` moved by the error ``dx`` ``(dim,)``: additive but for the attitude,
    ``R Exp(dphi)``."""
    return EkfState(x.position + dx[R_], x.velocity + dx[V_], x.rotation @ so3_exp(dx[PHI_]),
                    x.acc_bias + dx[BA_], x.gyro_bias + dx[BG_],
                    x.feet + dx[N_BASE:].reshape(-1, 3))  # fmt: skip


def boxminus(a: EkfState, b: EkfState) -> np.ndarray:
    """The error ``(dim,)`` that takes ``b`` to ``a`` (``boxplus(b, boxminus(a, b)) == a``)."""
    return np.concatenate([a.position - b.position, a.velocity - b.velocity,
                           so3_log(b.rotation.T @ a.rotation), a.acc_bias - b.acc_bias,
                           a.gyro_bias - b.gyro_bias, (a.feet - b.feet).ravel()])  # fmt: skip


def propagate(
    x: EkfState,
    gyro: np.ndarray,
    acc: np.ndarray,
    dt: float,
    gravity: np.ndarray,
    foot_motion: np.ndarray | None = None,
) -> EkfState:
    """The state ``dt`` [s] on under the IMU's angular velocity ``gyro`` [rad/s] and specific
    force ``acc`` [m/s^2] (base frame; held over ``dt``) in ``gravity`` ``(3,)`` [m/s^2];
    ``foot_motion`` ``(F, 3)`` [m] moves the feet (:func:`pivot`)."""
    a_w = x.rotation @ (acc - x.acc_bias) + gravity
    feet = x.feet if foot_motion is None else x.feet + foot_motion
    return replace(
        x,
        position=x.position + x.velocity * dt + 0.5 * dt * dt * a_w,
        velocity=x.velocity + dt * a_w,
        rotation=x.rotation @ so3_exp((gyro - x.gyro_bias) * dt),
        feet=feet,
    )


def process_jacobian(x: EkfState, gyro: np.ndarray, acc: np.ndarray, dt: float) -> np.ndarray:
    """``d boxminus(propagate(x + dx), propagate(x)) / d dx`` ``(dim, dim)`` at ``dx = 0``."""
    f = acc - x.acc_bias
    w = (gyro - x.gyro_bias) * dt
    rf = x.rotation @ skew(f)
    F = np.eye(x.dim)
    F[R_, V_] = dt * np.eye(3)
    F[R_, PHI_] = -0.5 * dt * dt * rf
    F[R_, BA_] = -0.5 * dt * dt * x.rotation
    F[V_, PHI_] = -dt * rf
    F[V_, BA_] = -dt * x.rotation
    F[PHI_, PHI_] = so3_exp(w).T
    F[PHI_, BG_] = -dt * so3_right_jacobian(w)
    return F


def process_noise(x: EkfState, noise: EkfNoise, dt: float, foot: np.ndarray) -> np.ndarray:
    """Covariance ``(dim, dim)`` the process adds over ``dt`` [s]; each foot walks by its
    ``foot`` ``(F,)`` [m/sqrt(s)] (:func:`slip_std`)."""
    Q = np.zeros((x.dim, x.dim))
    a2 = noise.acc**2
    Q[R_, R_] = a2 * dt**3 / 3 * np.eye(3)
    Q[R_, V_] = Q[V_, R_] = a2 * dt**2 / 2 * np.eye(3)
    Q[V_, V_] = a2 * dt * np.eye(3)
    Q[PHI_, PHI_] = noise.gyro**2 * dt * np.eye(3)
    Q[BA_, BA_] = noise.acc_bias**2 * dt * np.eye(3)
    Q[BG_, BG_] = noise.gyro_bias**2 * dt * np.eye(3)
    Q[N_BASE:, N_BASE:] = np.diag(np.repeat(np.square(foot) * dt, 3))
    return Q


SWING_WALK = 10.0
"""Random walk of a foot in the air [m/sqrt(s)]: anything (it is placed anew at touchdown)."""


def slip_std(noise: EkfNoise, stance: np.ndarray, contacts: np.ndarray | None) -> np.ndarray:
    """Each foot's random walk ``(F,)`` [m/sqrt(s)]: in the air :data:`SWING_WALK`; in stance
    :attr:`EkfNoise.foot` where the PFNN's predicted contact is at least
    :attr:`EkfNoise.firm_contact`, rising linearly to :attr:`EkfNoise.loose_foot` at a
    predicted contact of 0.5 (a foot slips most while it is loading and unloading, which is
    when the PFNN is least sure of it)."""
    walk = np.full(len(stance), noise.foot)
    if contacts is not None and len(contacts) == len(stance):
        c = np.asarray(contacts, dtype=float)
        u = np.clip((noise.firm_contact - c) / (noise.firm_contact - 0.5), 0.0, 1.0)
        walk = noise.foot + u * (noise.loose_foot - noise.foot)
    return np.where(stance, walk, SWING_WALK)


@dataclass(frozen=True)
class Measurement:
    """What one tick measures.

    Attributes:
        stance: Indices of the feet in stance ``(S,)``.
        feet_body: Every foot's sole centre relative to the base, base frame ``(F, 3)`` [m]
            (leg kinematics of the measured joints).
        floor_z: Height of a stance foot's sole centre on the floor [m] per foot ``(F,)``, or
            None (no flat floor known).
        rotation: The IMU's attitude, base -> world ``(3, 3)``, or None.
    """

    stance: np.ndarray
    feet_body: np.ndarray
    floor_z: np.ndarray | None
    rotation: np.ndarray | None


def measure(x: EkfState, m: Measurement) -> tuple[np.ndarray, np.ndarray]:
    """The residual ``y = z - h(x)`` ``(k,)`` and its Jacobian ``H = dh/d dx`` ``(k, dim)``:
    the stance feet's kinematics ``R^T (p_i - r)`` (3 rows each), their heights (1 row
    each, with ``floor_z``) and the attitude ``Log(R_imu^T R)`` against 0 (3 rows, with
    ``rotation``)."""
    rows: list[np.ndarray] = []
    res: list[np.ndarray] = []
    rt = x.rotation.T
    for i in m.stance:
        s = rt @ (x.feet[i] - x.position)
        h = np.zeros((3, x.dim))
        h[:, R_] = -rt
        h[:, PHI_] = skew(s)
        h[:, N_BASE + 3 * i : N_BASE + 3 * i + 3] = rt
        rows.append(h)
        res.append(m.feet_body[i] - s)
    if m.floor_z is not None:
        for i in m.stance:
            h = np.zeros((1, x.dim))
            h[0, N_BASE + 3 * i + 2] = 1.0
            rows.append(h)
            res.append(np.array([m.floor_z[i] - x.feet[i, 2]]))
    if m.rotation is not None:
        e = so3_log(m.rotation.T @ x.rotation)
        h = np.zeros((3, x.dim))
        h[:, PHI_] = so3_right_jacobian_inv(e)
        rows.append(h)
        res.append(-e)
    if not rows:
        return np.zeros(0), np.zeros((0, x.dim))
    return np.concatenate(res), np.vstack(rows)


def measurement_noise(m: Measurement, noise: EkfNoise) -> np.ndarray:
    """Covariance ``(k, k)`` of :func:`measure`'s rows."""
    n = len(m.stance)
    std = [noise.kinematics] * (3 * n)
    if m.floor_z is not None:
        std += [noise.floor] * n
    if m.rotation is not None:
        std += [noise.attitude] * 3
    return np.diag(np.square(std))


class LegEkf:
    """The filter: its state and covariance, predicted and corrected.

    Args:
        x: The state to start from.
        cov: Its covariance ``(dim, dim)``.
        noise: The noise settings.
        gravity: Gravity in the world ``(3,)`` [m/s^2].
    """

    def __init__(self, x: EkfState, cov: np.ndarray, noise: EkfNoise,
                 gravity: np.ndarray) -> None:  # fmt: skip
        self.x = x
        self.P = np.array(cov, dtype=float)
        self.noise = noise
        self.gravity = np.asarray(gravity, dtype=float)

    def predict(
        self,
        gyro: np.ndarray,
        acc: np.ndarray,
        dt: float,
        foot: np.ndarray,
        foot_motion: np.ndarray | None = None,
    ) -> None:
        """Propagate by ``dt`` [s] (see :func:`propagate`), each foot walking by its ``foot``
        ``(F,)`` [m/sqrt(s)]."""
        F = process_jacobian(self.x, gyro, acc, dt)
        self.x = propagate(self.x, gyro, acc, dt, self.gravity, foot_motion)
        self.P = F @ self.P @ F.T + process_noise(self.x, self.noise, dt, foot)

    def touchdown(self, i: int, foot_body: np.ndarray) -> None:
        """Foot ``i`` enters stance where the kinematics put it, ``foot_body`` ``(3,)`` [m]
        (base frame): its state re-initialised, its covariance large and uncorrelated."""
        feet = self.x.feet.copy()
        feet[i] = self.x.position + self.x.rotation @ foot_body
        self.x = replace(self.x, feet=feet)
        k = slice(N_BASE + 3 * i, N_BASE + 3 * i + 3)
        self.P[k, :] = 0.0
        self.P[:, k] = 0.0
        self.P[k, k] = self.noise.touchdown**2 * np.eye(3)

    def correct(self, m: Measurement) -> None:
        """The Kalman update by ``m`` (Joseph form), the error folded into the state."""
        y, H = measure(self.x, m)
        if not len(y):
            return
        R = measurement_noise(m, self.noise)
        S = H @ self.P @ H.T + R
        K = np.linalg.solve(S, H @ self.P).T
        self.x = boxplus(self.x, K @ y)
        A = np.eye(self.x.dim) - K @ H
        self.P = A @ self.P @ A.T + K @ R @ K.T
        self.P = 0.5 * (self.P + self.P.T)


class FootKinematics:
    """Each foot's sole centre and orientation relative to the base, base frame, from the
    measured joints (forward kinematics of the robot's model, its base at the origin), and
    where its lowest point lies (a sphere's bottom; a box's lowest corner, edge or face).

    Args:
        model: The robot's compiled model (a free base; feet as geoms).
        foot_geoms: The feet's geom ids ``(F,)``.
    """

    def __init__(self, model: mujoco.MjModel, foot_geoms: Sequence[int]) -> None:
        self.model = model
        self.data = mujoco.MjData(model)
        free = free_joint(model)
        if free < 0:
            raise ConfigError("an EKF of the base needs a floating-base model")
        self.adr = int(model.jnt_qposadr[free])
        self.qpos_adr = model.jnt_qposadr[model.actuator_trnid[:, 0]]
        self.feet = np.asarray(foot_geoms, dtype=int)
        kind = model.geom_type[self.feet]
        self.radius = np.where(kind == mujoco.mjtGeom.mjGEOM_SPHERE,
                               model.geom_size[self.feet, 0], 0.0)  # fmt: skip
        """``(F,)`` a spherical foot's radius [m] (0 for other shapes)."""
        signs = np.array([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)], float)
        box = kind == mujoco.mjtGeom.mjGEOM_BOX
        self.corners = [signs * model.geom_size[g] if b else np.zeros((1, 3))
                        for g, b in zip(self.feet, box, strict=True)]  # fmt: skip
        """Per foot, its corners in its frame ``(8, 3)`` [m] (a box), else ``(1, 3)`` zeros."""

    def __call__(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Sole centres ``(F, 3)`` [m] and orientations ``(F, 3, 3)`` (foot -> base) for
        joint angles ``q`` ``(n,)`` [rad] in actuator order."""
        d = self.data
        d.qpos[self.adr : self.adr + 7] = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]
        d.qpos[self.qpos_adr] = q
        mujoco.mj_kinematics(self.model, d)
        return d.geom_xpos[self.feet].copy(), d.geom_xmat[self.feet].reshape(-1, 3, 3).copy()

    def soles(self, world_rot: np.ndarray, tol_m: float = 1e-3) -> np.ndarray:
        """From each foot's centre to its lowest point, world frame ``(F, 3)`` [m], the feet
        turned by ``world_rot`` ``(F, 3, 3)`` (foot -> world): a sphere's bottom; the mean of
        a box's corners within ``tol_m`` of its lowest (an edge's or a face's middle)."""
        out = np.zeros((len(self.feet), 3))
        for i, (rot, corners) in enumerate(zip(world_rot, self.corners, strict=True)):
            w = corners @ rot.T
            out[i] = w[w[:, 2] <= w[:, 2].min() + tol_m].mean(axis=0)
        out[:, 2] -= self.radius
        return out


def pivot(prev: np.ndarray, now: np.ndarray, soles: np.ndarray) -> np.ndarray:
    """How far each foot's centre moves ``(F, 3)`` [m] while the foot turns from world
    orientation ``prev`` to ``now`` ``(F, 3, 3)`` about its lowest point, ``soles`` ``(F, 3)``
    from its centre (world): a sphere rolls, a box tips over an edge, without slipping."""
    turn = np.einsum("fij,fkj->fik", now, prev)  # (F, 3, 3) now @ prev^T
    return -np.einsum("fij,fj->fi", turn - np.eye(3), soles)


def initial_covariance(n_feet: int, noise: EkfNoise) -> np.ndarray:
    """The covariance the filter starts with ``(15 + 3F, 15 + 3F)``: the start position known
    (1 mm) but for its height, the attitude the IMU's, the feet placed at touchdown."""
    std = np.concatenate([[1e-3, 1e-3, noise.height0], [noise.velocity0] * 3,
                          [noise.attitude] * 3, [noise.acc_bias0] * 3, [noise.gyro_bias0] * 3,
                          [noise.touchdown] * (3 * n_feet)])  # fmt: skip
    return np.diag(std**2)


class ImuLegEkf:
    """A rig's base state by :class:`LegEkf`: the IMU (gyro, specific force, attitude: the
    OpenCR on the servo bus) and the stance feet's leg kinematics of the measured joints.

    Each tick: the IMU is read (its yaw turned so that the first reading is ``start_quat``'s
    heading), the kinematics posed, the filter propagated over the tick by the IMU's previous
    reading (the feet that stood turned about their lowest points), the feet entering stance
    re-initialised and the filter corrected. The base state's position and velocity are the
    filter's; its attitude and gyro are the IMU's own, as
    :class:`sim.legged.odometry.ImuLegOdometry` gives them (the filter's attitude, which also
    takes up what the accelerometer's samples miss, stays inside it: in a walk it strays from
    the trunk's by up to a degree).

    Args:
        imu: The IMU (None until the bus is open; set :attr:`imu` before the first tick).
        kinematics: The feet's kinematics.
        start: The base position at the start ``(3,)`` [m] (its height from the floor where
            there is one).
        start_quat: The base orientation at the start (w, x, y, z).
        dt: Control period [s].
        gravity: Gravity in the world ``(3,)`` [m/s^2].
        contacts: This tick's predicted foot contacts ``(F,)`` (0..1), or None.
        noise: The filter's noise settings.
        floor_z: The floor's height [m]; None (terrain: no flat floor known): the height of
            the stance feet on the first tick, as :class:`sim.legged.odometry.LegOdometry`
            takes it (else nothing would hold the base's height).
        band_m: Height band above the lowest foot that counts as on the ground [m].
        clock: The time now [s], read each tick (a rig's ticks run late at times: the filter
            propagates over the time that passed); None: every tick ``dt``.
        max_stop_margin_m: The most :attr:`stop_margin_m` may be [m].
    """

    DRIFT_FRACTION = 0.03
    """The filter's error along the walk, as a fraction of the distance its estimate walked,
    that a deploy allows for: the drift it is held to (on the physics rig's validation walks,
    seeds 900,000..009, the error ahead of the truth reached 2.8 % on the biped and 2.6 % on
    the quadruped but once, 6.7 %)."""

    WAYPOINT_M = 0.05
    """The spacing of the waypoints :attr:`walked_m` is measured through [m]."""

    MIN_STOP_MARGIN_M = 0.02
    """The least :attr:`stop_margin_m` [m] (the fused pose's, for a walk just begun)."""

    def __init__(
        self,
        imu: AttitudeSensor | None,
        kinematics: FootKinematics,
        start: np.ndarray,
        start_quat: np.ndarray,
        dt: float,
        gravity: np.ndarray,
        contacts: Callable[[], np.ndarray | None] | None = None,
        noise: EkfNoise | None = None,
        floor_z: float | None = None,
        band_m: float = 0.01,
        clock: Callable[[], float] | None = None,
        max_stop_margin_m: float = 0.075,
    ) -> None:
        self.imu = imu
        self.kinematics = kinematics
        self.start = np.asarray(start, dtype=float).copy()
        self.start_yaw = float(quat_to_rpy(start_quat)[2])
        self.dt = float(dt)
        self.gravity = np.asarray(gravity, dtype=float)
        self.contacts = contacts
        self.noise = noise or EkfNoise()
        self.floor_z = floor_z
        self.band_m = band_m
        self.clock = clock
        self._t: float | None = None  # the clock at the last tick [s]
        self.ekf: LegEkf | None = None
        self._yaw_offset = 0.0
        self._last: tuple[np.ndarray, np.ndarray] | None = None  # previous (gyro, acc)
        self._predicted: np.ndarray | None = None  # previous predicted contacts
        self._stance = np.zeros(len(kinematics.feet), bool)
        self._foot_rot = np.tile(np.eye(3), (len(kinematics.feet), 1, 1))  # world, last tick
        self._soles = np.zeros((len(kinematics.feet), 3))  # centre -> lowest point, last tick
        self.max_stop_margin_m = float(max_stop_margin_m)
        self.walked_m = 0.0
        """How far the estimate has moved on the floor [m]: its path through waypoints at
        least :attr:`WAYPOINT_M` apart (the trunk's sway within a stride is no walk)."""
        self._waypoint = self.start[:2].copy()
        self.trace: list[BaseState] = []

    @property
    def stop_margin_m(self) -> float:
        """How far inside the goal tolerance a deploy on this estimate stops [m]
        (:func:`sim.deploy.stop_margin`): the filter's error lies ahead along the walk (a
        stance foot slips back), so a deploy stopping at the tolerance stopped short.
        :attr:`DRIFT_FRACTION` of :attr:`walked_m`, at least :attr:`MIN_STOP_MARGIN_M` and at
        most ``max_stop_margin_m``."""
        margin = max(self.DRIFT_FRACTION * self.walked_m, self.MIN_STOP_MARGIN_M)
        return min(margin, self.max_stop_margin_m)

    def _reading(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(gyro, specific force, attitude (w, x, y, z), attitude base -> world) of the IMU
        now, yaw turned."""
        first = None if self.ekf is None else self._yaw_offset
        r, quat, self._yaw_offset = read_aligned(self.imu, self.start_yaw, first)
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, quat)
        return np.asarray(r.gyro, float), np.asarray(r.acc, float), quat, rot.reshape(3, 3)

    def _elapsed(self) -> float:
        """The time since the last tick [s]: the clock's (at least a tenth of ``dt``), else
        ``dt``."""
        if self.clock is None:
            return self.dt
        now = self.clock()
        last, self._t = self._t, now
        return self.dt if last is None else max(now - last, 0.1 * self.dt)

    def _predict(self, ekf: LegEkf, elapsed: float, moved: np.ndarray) -> None:
        """Propagate over ``elapsed`` [s] by the last reading; a tick more than ``dt`` late
        holds it for ``dt`` and coasts the rest at constant velocity and angle (one sample of
        a walking robot's acceleration says little of the next 100 ms)."""
        assert self._last is not None
        walk = slip_std(self.noise, self._stance, self._predicted)
        held = elapsed if elapsed <= 2.0 * self.dt else self.dt
        ekf.predict(*self._last, held, walk, moved)
        if elapsed > held:
            x = ekf.x
            still = x.rotation.T @ -self.gravity + x.acc_bias  # what reads as no acceleration
            ekf.predict(x.gyro_bias, still, elapsed - held, walk)

    def _start(self, rot: np.ndarray) -> LegEkf:
        n = len(self.kinematics.feet)
        x = EkfState(self.start.copy(), np.zeros(3), rot, np.zeros(3), np.zeros(3),
                     np.tile(self.start, (n, 1)))  # fmt: skip
        return LegEkf(x, initial_covariance(n, self.noise), self.noise, self.gravity)

    def __call__(self, q: np.ndarray, dq: np.ndarray) -> BaseState:
        gyro, acc, quat, rot = self._reading()
        centres, foot_rot = self.kinematics(q)
        foot_world = np.einsum("ij,fjk->fik", rot, foot_rot)
        if self.ekf is None:
            self.ekf = self._start(rot)
            self._elapsed()
        elif self._last is not None:
            moved = pivot(self._foot_rot, foot_world, self._soles)
            moved[~self._stance] = 0.0
            self._predict(self.ekf, self._elapsed(), moved)
        ekf = self.ekf
        soles = self.kinematics.soles(foot_world)
        bottoms = (centres @ rot.T + soles)[:, 2]
        predicted = None if self.contacts is None else self.contacts()
        stance = stance_feet(bottoms, predicted, self.band_m)
        if self.floor_z is None:
            self.floor_z = float(ekf.x.position[2] + bottoms[stance].mean())
        for i in np.flatnonzero(stance & ~self._stance):
            ekf.touchdown(int(i), centres[i])
        floor = self.floor_z - soles[:, 2]
        ekf.correct(Measurement(np.flatnonzero(stance), centres, floor, rot))
        self._stance, self._foot_rot, self._soles = stance, foot_world, soles
        self._last, self._predicted = (gyro, acc), predicted
        state = BaseState(
            position=ekf.x.position.copy(), quat=quat, lin_vel=ekf.x.velocity.copy(), gyro=gyro
        )
        step = float(np.linalg.norm(state.position[:2] - self._waypoint))
        if step >= self.WAYPOINT_M:
            self.walked_m += step
            self._waypoint = state.position[:2].copy()
        self.trace.append(state)
        return state


def imu_ekf(
    stage: Stage[Any, Any, Any],
    policy: Policy[Any],
    imu: AttitudeSensor | None = None,
    control_period_s: float | None = None,
    noise: EkfNoise | None = None,
    clock: Callable[[], float] | None = None,
) -> ImuLegEkf:
    """The filter of ``policy`` on ``stage`` (:class:`ImuLegEkf`): ``imu``'s readings and the
    stance feet the policy predicts (where it predicts contacts: the legged PFNN does) among
    the lowest, from the scene's start, on its floor, in its gravity; ``clock`` as there.
    Its stop margin is at most half the task's goal tolerance: the legged PFNNs close in on
    a goal nearer than their demonstrations went (which end 10 cm from it; in rollout physics
    both reached 5 cm of the goal on 10 of 10 validation scenes, 900,000..009)."""
    r = rig_parts(stage, policy, control_period_s)
    tolerance = stage.task.rollout_config().settings().tolerance_m
    return ImuLegEkf(imu, FootKinematics(r.model, r.feet), r.start, r.start_quat, r.dt,
                     np.array(r.model.opt.gravity), r.contacts, noise, r.floor_z,
                     clock=clock, max_stop_margin_m=0.5 * tolerance)  # fmt: skip


def _rig_ekf(stage: Stage[Any, Any, Any], policy: Policy[Any]) -> ImuBaseState:
    return imu_ekf(stage, policy, clock=time.monotonic)


def _rig_odometry(stage: Stage[Any, Any, Any], policy: Policy[Any]) -> ImuBaseState:
    return imu_odometry(stage, policy)


ESTIMATORS: dict[str, Callable[[Stage[Any, Any, Any], Policy[Any]], ImuBaseState]] = {
    "ekf": _rig_ekf,
    "odometry": _rig_odometry,
}
"""A rig's base-state estimators by name: this filter, on the rig's clock; the IMU's attitude
with leg odometry (:func:`sim.legged.odometry.imu_odometry`)."""
DEFAULT_ESTIMATOR = "ekf"
"""The estimator a deploy uses unless told otherwise: the filter. On the physics rig it drifts
half as far as the odometry (2 % of the way against 3-6 %), and with its stop margin
(:attr:`ImuLegEkf.stop_margin_m`) the trunk ends truly within the tolerance as often or more
(validation scenes 900,000..009: biped 10 of 10 with either, quadruped 9 of 10 against the
odometry's 1 of 10; docs/benchmarks.md)."""


def rig_base_state(stage: Stage[Any, Any, Any], policy: Policy[Any],
                   estimator: str | None = None) -> ImuBaseState:  # fmt: skip
    """The base state of ``policy`` on ``stage`` on a rig by the estimator of that name
    (:data:`ESTIMATORS`; None: :data:`DEFAULT_ESTIMATOR`); its IMU is connected once the
    bus is open.

    Raises:
        ConfigError: no estimator of that name.
    """
    name = DEFAULT_ESTIMATOR if estimator is None else estimator
    if name not in ESTIMATORS:
        raise ConfigError(f"no base-state estimator {name!r}; estimators: "
                          f"{', '.join(ESTIMATORS)}")  # fmt: skip
    return ESTIMATORS[name](stage, policy)
