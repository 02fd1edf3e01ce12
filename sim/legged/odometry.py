"""Where a legged robot's base is on a rig: IMU attitude and leg odometry.

:class:`ImuLegOdometry` (what :func:`imu_odometry` builds for a stage and its PFNN) reads the
IMU's attitude and gyro and integrates :class:`LegOdometry` from the measured joints, the
stance feet those the PFNN predicts in contact among the lowest, its height from the scene's
floor (:func:`floor_height`); :class:`StandingBase` holds the base at the scene's start (a dry
run); :class:`PoseFused` corrects either with an absolute pose. Each is a
:class:`sim.deploy.BaseStateSource`; :mod:`sim.legged.ekf` fuses the same measurements, the
IMU's accelerometer as well, in a Kalman filter.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import mujoco
import numpy as np

from hardware.pose_source import PoseSample
from robopfnn.errors import ConfigError
from robopfnn.geometry import quat_to_rpy, rpy_to_quat
from sim.deploy import AttitudeSensor, BaseState, free_joint
from sim.robot import OBSTACLE_GROUP
from sim.task import Policy, Stage


def stance_feet(bottoms: np.ndarray, predicted: np.ndarray | None, band_m: float) -> np.ndarray:
    """``(F,)`` True for the feet taken to stand on the ground: those whose lowest points'
    heights ``bottoms`` ``(F,)`` [m] lie within ``band_m`` [m] of the lowest one's and, where
    the controller predicts contacts ``(F,)`` (0..1), predicted in contact (the lowest alone
    when the two agree on no foot)."""
    low = bottoms <= bottoms.min() + band_m
    if predicted is not None and len(predicted) == len(low):
        both = low & (np.asarray(predicted) > 0.5)
        if both.any():
            return both
    return low


class StandingBase:
    """A base state for a rig with no IMU/odometry driver yet: the base held at the scene's
    start pose, at rest. The controller and the bridge run for real; the PFNN walks without
    ever seeing itself move (a dry run of the loop, not of the walk).

    Args:
        model: The compiled scene (its free joint's initial pose is the start).
    """

    def __init__(self, model: mujoco.MjModel) -> None:
        adr = int(model.jnt_qposadr[free_joint(model)])
        self.state = BaseState(
            position=np.array(model.qpos0[adr : adr + 3]),
            quat=np.array(model.qpos0[adr + 3 : adr + 7]),
            lin_vel=np.zeros(3),
            gyro=np.zeros(3),
        )

    def __call__(self, q: np.ndarray, dq: np.ndarray) -> BaseState:
        return self.state


class LegOdometry:
    """Base position and velocity from the measured joints and the IMU's attitude, with the
    stance feet rolling on the ground without slipping.

    Each tick the robot model is posed at the previous estimate with the IMU's attitude and
    the measured joints. The stance feet are those whose lowest point lies within ``band_m``
    of the lowest foot's and, where the controller predicts contacts, predicted in contact
    (the lowest alone when the two agree on no foot). A stance foot's contact point is the
    point of the foot at its bottom (a sphere's lowest point; a foot rolls, so that point
    moves with it): the base moves by minus the mean displacement, relative to the base, of
    last tick's contact points of the feet that stood both ticks, followed on their feet;
    its velocity is minus the mean velocity of the stance feet's contact points relative to
    the base (their Jacobians with the measured joint velocities and the gyro). In the air
    (no foot in stance two ticks in a row) it coasts at the last velocity for ``dt`` [s].
    The floor is taken as flat, at height ``floor_z``: the base's height puts the stance feet
    on it (against the drift of summed displacements). Without ``floor_z``, the floor is where
    the stance feet stood on the first tick, so the first tick's base height is ``start``'s: a
    rig whose robot has slumped before the first tick (servos still limp) then reads its base
    too high by the slump for the whole run.

    Args:
        model: The robot's compiled model (a free base; feet as geoms).
        foot_geoms: The feet's geom ids ``(F,)``.
        start: Base position at the start ``(3,)`` [m].
        dt: Control period [s] (for coasting).
        contacts: Predicted foot contacts ``(F,)`` of this tick (0..1), or None.
        band_m: Height band above the lowest foot that counts as on the ground [m].
        floor_z: The floor's height in the world [m] (None: the first tick's stance feet).
    """

    def __init__(self, model: mujoco.MjModel, foot_geoms: Sequence[int], start: np.ndarray,
                 dt: float, contacts: Callable[[], np.ndarray | None] | None = None,
                 band_m: float = 0.01, floor_z: float | None = None) -> None:
        self.model = model
        self.data = mujoco.MjData(model)
        self.free = free_joint(model)
        if self.free < 0:
            raise ConfigError("leg odometry needs a floating-base model")
        self.adr = int(model.jnt_qposadr[self.free])
        self.dof = int(model.jnt_dofadr[self.free])
        jnt = model.actuator_trnid[:, 0]
        self.qpos_adr = model.jnt_qposadr[jnt]
        self.dof_adr = model.jnt_dofadr[jnt]
        self.feet = np.asarray(foot_geoms, dtype=int)
        sphere = model.geom_type[self.feet] == mujoco.mjtGeom.mjGEOM_SPHERE
        self.radius = np.where(sphere, model.geom_size[self.feet, 0], 0.0)  # (F,) [m]
        self.bodies = model.geom_bodyid[self.feet]
        self.position = np.asarray(start, dtype=float).copy()
        self.velocity = np.zeros(3)
        self.dt = float(dt)
        self.contacts = contacts
        self.band_m = band_m
        self._local: np.ndarray | None = None  # (F, 3) contact points, foot geom frame [m]
        self._rel = np.zeros((len(self.feet), 3))  # (F, 3) contact points - base, world [m]
        self._stance = np.zeros(len(self.feet), bool)
        self._jac = np.zeros((3, model.nv))
        self.floor_z = floor_z  # the floor's height [m]; None: from the first stance

    def _pose(self, quat: np.ndarray, gyro: np.ndarray, q: np.ndarray, dq: np.ndarray) -> None:
        d = self.data
        d.qpos[self.adr : self.adr + 3] = self.position
        d.qpos[self.adr + 3 : self.adr + 7] = quat
        d.qpos[self.qpos_adr] = q
        d.qvel[:] = 0.0
        d.qvel[self.dof + 3 : self.dof + 6] = gyro  # free joint: body-frame angular velocity
        d.qvel[self.dof_adr] = dq
        mujoco.mj_kinematics(self.model, d)
        mujoco.mj_comPos(self.model, d)  # for the Jacobians

    def stance(self, bottoms: np.ndarray) -> np.ndarray:
        """``(F,)`` True for the feet taken to stand on the ground, from their lowest points'
        world heights ``(F,)`` [m] relative to the base (:func:`stance_feet`)."""
        predicted = None if self.contacts is None else self.contacts()
        return stance_feet(bottoms, predicted, self.band_m)

    def update(self, quat: np.ndarray, gyro: np.ndarray, q: np.ndarray, dq: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
        """Position ``(3,)`` [m] and velocity ``(3,)`` [m/s] of the base, world frame, after
        this tick's measurement: IMU attitude (w, x, y, z), gyro (base frame) [rad/s],
        joints [rad] and joint velocities [rad/s]."""
        self._pose(quat, gyro, q, dq)
        d = self.data
        centre = d.geom_xpos[self.feet]  # (F, 3)
        rot = d.geom_xmat[self.feet].reshape(-1, 3, 3)  # (F, 3, 3) geom -> world
        bottom = centre - self.radius[:, None] * np.array([0.0, 0.0, 1.0])
        stance = self.stance(bottom[:, 2] - self.position[2])
        if self._local is not None:
            # last tick's contact points, carried on their feet to where the feet are now
            followed = centre + np.einsum("fij,fj->fi", rot, self._local) - self.position
            held = stance & self._stance
            if held.any():
                self.position = self.position + (self._rel[held] - followed[held]).mean(axis=0)
            else:
                self.position = self.position + self.velocity * self.dt
        if self.floor_z is None:
            self.floor_z = float(bottom[stance, 2].mean())
        if stance.any():  # on a flat floor the stance feet stay at the floor's height
            self.position[2] -= float(bottom[stance, 2].mean()) - self.floor_z + (
                self.position[2] - d.qpos[self.adr + 2])
        if stance.any():
            vel = np.zeros((int(stance.sum()), 3))
            for k, f in enumerate(np.flatnonzero(stance)):
                mujoco.mj_jac(self.model, d, self._jac, None, bottom[f], int(self.bodies[f]))
                vel[k] = self._jac @ d.qvel  # contact point relative to the base, world frame
            self.velocity = -vel.mean(axis=0)
        # this tick's contact points: relative to the (new) base and in their feet's frames
        shift = self.position - d.qpos[self.adr : self.adr + 3]
        self._rel = bottom + shift - self.position
        self._local = np.einsum("fji,fj->fi", rot, bottom - centre)
        self._stance = stance
        return self.position.copy(), self.velocity.copy()


class ImuLegOdometry:
    """A rig's base state: attitude and gyro from an IMU (the OpenCR on the servo bus),
    position and velocity from :class:`LegOdometry`.

    The IMU's yaw has no absolute reference: the first reading is taken as the scene's start
    heading (``start_quat``), and every later attitude is turned by the same yaw.

    Args:
        imu: The IMU (None until the bus is open; set :attr:`imu` before the first tick).
        odometry: The leg odometry (its start is the base's start position).
        start_quat: The base's orientation at the start (w, x, y, z).
    """

    def __init__(self, imu: AttitudeSensor | None, odometry: LegOdometry,
                 start_quat: np.ndarray) -> None:
        self.imu = imu
        self.odometry = odometry
        self.start_yaw = float(quat_to_rpy(start_quat)[2])
        self._yaw_offset: float | None = None
        self.trace: list[BaseState] = []

    def __call__(self, q: np.ndarray, dq: np.ndarray) -> BaseState:
        r, quat, self._yaw_offset = read_aligned(self.imu, self.start_yaw, self._yaw_offset)
        gyro = np.asarray(r.gyro, dtype=float)
        position, velocity = self.odometry.update(quat, gyro, q, dq)
        state = BaseState(position=position, quat=quat, lin_vel=velocity, gyro=gyro)
        self.trace.append(state)
        return state


def read_aligned(
    imu: AttitudeSensor | None, start_yaw: float, yaw_offset: float | None
) -> tuple[Any, np.ndarray, float]:
    """One reading of ``imu``, its attitude as a quaternion (w, x, y, z) with the yaw turned
    by ``yaw_offset`` [rad] (None: the offset that puts this reading's yaw at ``start_yaw``),
    and that offset: ``(reading, quat, offset)``.

    Raises:
        ConfigError: the IMU was never connected.
    """
    if imu is None:
        raise ConfigError("the IMU of the base state was never connected")
    r = imu.read()
    rpy = np.asarray(r.rpy, dtype=float).copy()
    offset = start_yaw - rpy[2] if yaw_offset is None else yaw_offset
    rpy[2] += offset
    return r, rpy_to_quat(rpy), offset


class ImuBaseState(Protocol):
    """A rig's base state around an IMU (:class:`ImuLegOdometry`,
    :class:`sim.legged.ekf.ImuLegEkf`): the IMU is connected once the bus is open, and every
    state it gave is kept."""

    imu: AttitudeSensor | None
    trace: list[BaseState]

    def __call__(self, q: np.ndarray, dq: np.ndarray) -> BaseState: ...


class PoseFeed(Protocol):
    """Where absolute poses come from (:class:`hardware.pose_source.UdpPoseListener`)."""

    def latest(self) -> PoseSample | None: ...


class PoseFused:
    """A base state whose position an absolute pose source corrects (motion capture, a
    camera): the odometry's own estimate plus an offset that each new pose pulls, by
    ``gain``, towards what the pose says the estimate was at its capture time (the delay is
    taken out by looking the estimate up in its recent history). Attitude, gyro and velocity
    are the odometry's.

    Args:
        inner: The base state to correct (:class:`ImuLegOdometry`,
            :class:`sim.legged.ekf.ImuLegEkf`).
        poses: The pose source.
        gain: Fraction of each pose's disagreement taken at once (1: jump to it).
        clock: The clock the poses' times are on [s] (Unix time).
        history_s: How far back the estimate is remembered [s]; older poses are ignored.
    """

    STOP_MARGIN_M = 0.02
    """How far inside the goal tolerance a deploy fused so stops [m] (:attr:`stop_margin_m`):
    the fused estimate is good to about 1 cm on the physics rig (drift median 0.7-0.8 cm, max
    1.6 cm), so where the estimate is inside by this much, so is the truth."""

    def __init__(
        self,
        inner: ImuBaseState,
        poses: PoseFeed,
        gain: float = 0.5,
        clock: Callable[[], float] = time.time,
        history_s: float = 2.0,
    ) -> None:
        if not 0 < gain <= 1:
            raise ConfigError(f"pose fusion gain {gain} must be in (0, 1]")
        self.inner, self.poses, self.gain = inner, poses, gain
        self.clock, self.history_s = clock, history_s
        self.offset = np.zeros(2)
        self.used = 0
        self._last_t = -math.inf
        self._times: list[float] = []
        self._xy: list[np.ndarray] = []
        self.trace: list[BaseState] = []

    @property
    def stop_margin_m(self) -> float:
        """How far inside the goal tolerance a deploy on this estimate stops [m]
        (:func:`sim.deploy.stop_margin`): :attr:`STOP_MARGIN_M`, whatever the inner one's."""
        return self.STOP_MARGIN_M

    @property
    def imu(self) -> AttitudeSensor | None:
        return self.inner.imu

    @imu.setter
    def imu(self, value: AttitudeSensor | None) -> None:
        self.inner.imu = value

    def __call__(self, q: np.ndarray, dq: np.ndarray) -> BaseState:
        s = self.inner(q, dq)
        now = self.clock()
        self._times.append(now)
        self._xy.append(np.asarray(s.position[:2], dtype=float).copy())
        while self._times and self._times[0] < now - self.history_s:
            self._times.pop(0)
            self._xy.pop(0)
        self._correct(self.poses.latest())
        position = np.array(s.position, dtype=float)
        position[:2] += self.offset
        state = BaseState(position=position, quat=s.quat, lin_vel=s.lin_vel, gyro=s.gyro)
        self.trace.append(state)
        return state

    def _correct(self, pose: PoseSample | None) -> None:
        if pose is None or pose.t <= self._last_t or not self._times or pose.t < self._times[0]:
            return
        self._last_t = pose.t
        t = np.asarray(self._times)
        then = np.array([np.interp(pose.t, t, [p[0] for p in self._xy]),
                         np.interp(pose.t, t, [p[1] for p in self._xy])])  # fmt: skip
        self.offset += self.gain * (np.array([pose.x, pose.y]) - (then + self.offset))
        self.used += 1


def floor_height(model: mujoco.MjModel) -> float | None:
    """Height [m] of the scene's floor: its highest horizontal plane among the colliding world
    geoms outside the obstacle group; None when the floor is not such planes only (a height
    field's terrain is not flat)."""
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    heights = []
    for g in range(model.ngeom):
        colliding = model.geom_contype[g] or model.geom_conaffinity[g]
        if model.geom_bodyid[g] != 0 or model.geom_group[g] == OBSTACLE_GROUP or not colliding:
            continue
        if model.geom_type[g] != mujoco.mjtGeom.mjGEOM_PLANE or data.geom_xmat[g][8] < 1 - 1e-12:
            return None
        heights.append(float(data.geom_xpos[g][2]))
    return max(heights) if heights else None


@dataclass(frozen=True)
class RigParts:
    """What a rig's base state is built from, for a policy on a legged stage.

    Attributes:
        model: The stage's compiled model.
        feet: The feet's geom ids ``(F,)``.
        start: The base's start position ``(3,)`` [m] (the scene's).
        start_quat: Its start orientation (w, x, y, z).
        contacts: This tick's foot contacts the policy predicts ``(F,)`` (0..1), or None.
        dt: The control period [s].
        floor_z: The floor's height [m] (:func:`floor_height`).
    """

    model: mujoco.MjModel
    feet: tuple[int, ...]
    start: np.ndarray
    start_quat: np.ndarray
    contacts: Callable[[], np.ndarray | None]
    dt: float
    floor_z: float | None


def rig_parts(stage: Stage[Any, Any, Any], policy: Policy[Any],
              control_period_s: float | None = None) -> RigParts:  # fmt: skip
    """:class:`RigParts` of ``policy`` on ``stage``: the contacts are its controller's
    (the legged PFNN predicts them).

    Raises:
        ConfigError: the robot has no free base or the stage no feet.
    """
    model = stage.model
    free = free_joint(model)
    if free < 0:
        raise ConfigError("a base state is for a floating-base robot")
    adr = int(model.jnt_qposadr[free])
    feet = getattr(getattr(stage, "spec", None), "foot_geoms", None)
    if not feet:
        raise ConfigError("a rig's base state needs the robot's feet (a legged task's stage)")
    controller = getattr(policy, "controller", None)

    def contacts() -> np.ndarray | None:
        c = getattr(controller, "contacts", None)
        return None if c is None else np.asarray(c)

    dt = control_period_s or stage.task.rollout_config().settings().control_period_s
    return RigParts(model, tuple(feet), np.array(model.qpos0[adr : adr + 3]),
                    np.array(model.qpos0[adr + 3 : adr + 7]), contacts, float(dt),
                    floor_height(model))  # fmt: skip


def imu_odometry(
    stage: Stage[Any, Any, Any],
    policy: Policy[Any],
    imu: AttitudeSensor | None = None,
    control_period_s: float | None = None,
) -> ImuLegOdometry:
    """The rig's base state for ``policy`` on ``stage``: ``imu``'s attitude and gyro, leg
    odometry from the scene's start with the stance feet the policy predicts (where it
    predicts contacts: the legged PFNN does) among the lowest ones."""
    r = rig_parts(stage, policy, control_period_s)
    odometry = LegOdometry(r.model, r.feet, r.start, r.dt, r.contacts, floor_z=r.floor_z)
    return ImuLegOdometry(imu, odometry, r.start_quat)
