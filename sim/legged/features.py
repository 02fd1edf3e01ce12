"""PFNN features of a legged robot: pure functions of ``(model, data)``, a pose history and
the floor route, each computable on a real robot.

As in the original PFNN (Holden et al. 2017), the input holds 12 trajectory samples over
+-1 s in the current root frame (past: measured base poses from a :class:`BaseHistory`;
future: the :class:`sim.legged.route.FloorRoute`, the counterpart of the original's gamepad),
each a ground position and a facing direction; the terrain height under each sample, to its
left and to its right (rays cast down, from a height map on a rig); a yaw-aligned fan of
horizontal rays to obstacles (a planar lidar; misses read the maximum range); gravity and
angular velocity in the base frame (an IMU); the base velocity on the floor (forward, left, yaw
rate: odometry, as the expert's speed feedback uses it); the measured joint positions and
velocities and
the servo targets' lead over them (what was last sent minus what is measured).

Rays see only geoms of the floor and obstacle groups (:data:`sim.robot.FLOOR_GROUP`,
:data:`sim.robot.OBSTACLE_GROUP`), so the robot's own bodies (visual group 2, collision group 3)
never hit. Heights are relative to the base height, so they need no world altitude.

Frames: the root frame is the base's yaw on the floor: ``(forward, left)`` as in
:mod:`robopfnn.motion.trajectory`, forward = the base body's x axis projected on the floor.
Every function here reads ``data`` after kinematics (``mj_forward`` or a step).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import mujoco
import numpy as np

from robopfnn.errors import ConfigError
from robopfnn.layout import Layout
from sim import robot as robotlib
from sim.legged import kernels
from sim.legged.guide import FloorGuide

_UP = np.array([0.0, 0.0, 1.0])
_RAY_MAX = np.inf
"""``mj_ray`` has no range limit: any surface below counts."""


@dataclass(frozen=True)
class LeggedFeatureConfig:
    """What the legged features sample.

    Attributes:
        n_samples: Trajectory samples (half past, half now and future).
        window_s: Time the past (and the future) spans [s].
        side_m: Lateral offset of the left and right height rays from each sample [m].
        probe_m: Height rays start this far above the base [m].
        drop_m: A height ray that hits nothing reads ``-drop_m`` below the base [m].
        fan_rays: Horizontal rays, evenly spaced over ``fan_span_rad``, centred ahead.
        fan_span_rad: Angle the fan covers [rad]; ``2*pi`` for all round.
        fan_range_m: Maximum ray range [m]; misses read this.
        nominal_speed: Speed along the route of the future samples [m/s].
        max_yaw_rate: Turn-rate limit of the future facing [rad/s] (None: the route's own).
        target_lead: Whether the input holds the servo targets' lead.
        n_styles: Style one-hot width per trajectory sample (0: no style group).
    """

    n_samples: int = 12
    window_s: float = 1.0
    side_m: float = 0.10
    probe_m: float = 1.0
    drop_m: float = 1.0
    fan_rays: int = 16
    fan_span_rad: float = 2 * math.pi
    fan_range_m: float = 1.5
    nominal_speed: float = 0.25
    max_yaw_rate: float | None = 1.0
    target_lead: bool = True
    n_styles: int = 0

    def __post_init__(self) -> None:
        if self.n_samples < 2 or self.n_samples % 2:
            raise ConfigError(f"n_samples must be even and >= 2, got {self.n_samples}")
        if self.window_s <= 0 or self.fan_range_m <= 0 or self.fan_rays < 1:
            raise ConfigError("window_s and fan_range_m must be > 0 and fan_rays >= 1")

    @property
    def n_past(self) -> int:
        """Samples before now."""
        return self.n_samples // 2

    @property
    def n_future(self) -> int:
        """Samples after now (the current one excluded)."""
        return self.n_samples - self.n_past - 1

    @property
    def sample_dt(self) -> float:
        """Time between samples [s]."""
        return self.window_s / self.n_past

    def fan_angles(self) -> np.ndarray:
        """Ray directions of the fan relative to the facing, ``(fan_rays,)`` [rad]."""
        n = self.fan_rays
        if n == 1:
            return np.zeros(1)
        if self.fan_span_rad >= 2 * math.pi - 1e-9:  # all round: one ray ahead, none twice
            return np.asarray(2 * math.pi * (np.arange(n) - n // 2) / n)
        return np.linspace(-self.fan_span_rad / 2, self.fan_span_rad / 2, n)


def legged_input_layout(n_joints: int, cfg: LeggedFeatureConfig | None = None) -> Layout:
    """Named groups of the legged PFNN input, in the order :func:`legged_input` fills them.

    ``traj_past`` / ``traj_future`` hold ``(forward, left, dir_forward, dir_left)`` per
    sample (past: the ``n_past`` oldest first; future: now, then the ``n_future`` ahead);
    ``heights`` ``(right, centre, left)`` per sample; ``obst_fan`` one distance per ray.
    """
    cfg = cfg or LeggedFeatureConfig()
    groups: list[tuple[str, int] | tuple[str, int, float]] = [
        ("traj_past", 4 * cfg.n_past),
        ("traj_future", 4 * (cfg.n_future + 1), 2.0),
    ]
    if cfg.n_styles:
        groups.append(("traj_style", cfg.n_styles * cfg.n_samples))
    groups += [
        ("heights", 3 * cfg.n_samples),
        ("obst_fan", cfg.fan_rays, 2.0),
        ("gravity", 3),
        ("gyro", 3),
        ("base_vel", 3),
        ("q", n_joints),
        ("dq", n_joints),
    ]
    if cfg.target_lead:
        groups.append(("target_lead", n_joints))
    return Layout.of(*groups)


def legged_output_layout(n_joints: int, n_feet: int) -> Layout:
    """Named groups of the legged PFNN output: joint target increments [rad], phase
    increment [rad], foot contacts (0..1, one per foot) and root velocity (forward, left
    [m/s], yaw rate [rad/s]) in the root frame."""
    return Layout.of(
        ("dq_target", n_joints), ("phase_delta", 1), ("contacts", n_feet), ("root_vel", 3)
    )


@dataclass(frozen=True)
class LeggedFeatureSpec:
    """Ids the feature functions read, resolved once per compiled model.

    Attributes:
        base_body: The free base body.
        qpos_adr: qpos address of each actuated joint, actuator order ``(nu,)``.
        dof_adr: dof address of each actuated joint ``(nu,)``.
        foot_geoms: Foot geom ids, in :attr:`sim.robot.RobotInfo.foot_geoms` order.
        floor_geoms: Colliding world geoms outside the obstacle group (floor, terrain).
        height_groups: Geom-group mask of the height rays (floor and obstacles).
        fan_groups: Geom-group mask of the fan (obstacles).
        height_prims: The static surfaces of the height rays (:class:`HeightPrims`), or None.
        foot_slot: Per geom, its index in ``foot_geoms`` or ``-1`` ``(ngeom,)``.
        is_floor: Per geom, whether it is in ``floor_geoms`` ``(ngeom,)``.
    """

    base_body: int
    qpos_adr: np.ndarray
    dof_adr: np.ndarray
    foot_geoms: tuple[int, ...]
    floor_geoms: frozenset[int]
    height_groups: np.ndarray
    fan_groups: np.ndarray
    height_prims: HeightPrims | None = None
    foot_slot: np.ndarray | None = None
    is_floor: np.ndarray | None = None

    @property
    def n_joints(self) -> int:
        return len(self.qpos_adr)


_ROUND = (int(mujoco.mjtGeom.mjGEOM_CYLINDER), int(mujoco.mjtGeom.mjGEOM_CAPSULE))


@dataclass(frozen=True)
class HeightPrims:
    """The static geoms the height rays can hit, when every one is a plane, a box, an
    upright cylinder or an upright capsule (the legged scenes): a vertical ray's first hit is
    then the highest top under the point, computed for all rays at once instead of one
    ``mj_ray`` each (the same surfaces; any other geom, a height field say, leaves the rays to
    ``mj_ray``).

    Attributes:
        plane_z: Height of each plane (horizontal) [m].
        box_pos, box_rot, box_half: Boxes' centres ``(B, 3)``, world-from-box rotations
            ``(B, 3, 3)`` and half sizes ``(B, 3)`` [m].
        cyl_pos, cyl_radius, cyl_half: Upright cylinders' and capsules' centres, radii and
            half heights of their straight part [m].
        cyl_cap: 1 for a capsule (a hemisphere of the radius on top: a ray ``r`` from the
            axis meets it ``sqrt(radius^2 - r^2)`` above the straight part), 0 for a cylinder.
    """

    plane_z: np.ndarray
    box_pos: np.ndarray
    box_rot: np.ndarray
    box_half: np.ndarray
    cyl_pos: np.ndarray
    cyl_radius: np.ndarray
    cyl_half: np.ndarray
    cyl_cap: np.ndarray

    @staticmethod
    def of(model: mujoco.MjModel, groups: np.ndarray) -> HeightPrims | None:
        data = mujoco.MjData(model)
        mujoco.mj_kinematics(model, data)
        planes, boxes, cyls = [], [], []
        for g in range(model.ngeom):
            if not groups[min(int(model.geom_group[g]), 5)]:
                continue
            if model.geom_bodyid[g] != 0:
                return None  # a moving geom the rays see: not static
            kind = int(model.geom_type[g])
            rot = data.geom_xmat[g].reshape(3, 3)
            if kind == int(mujoco.mjtGeom.mjGEOM_PLANE) and abs(rot[2, 2] - 1.0) < 1e-12:
                planes.append(float(data.geom_xpos[g][2]))
            elif kind == int(mujoco.mjtGeom.mjGEOM_BOX) and abs(rot[2, 2] - 1.0) < 1e-12:
                boxes.append((data.geom_xpos[g].copy(), rot.copy(), model.geom_size[g].copy()))
            elif kind in _ROUND and abs(rot[2, 2] - 1.0) < 1e-12:
                cyls.append((data.geom_xpos[g].copy(), model.geom_size[g].copy(),
                             float(kind == int(mujoco.mjtGeom.mjGEOM_CAPSULE))))  # fmt: skip
            else:
                return None
        return HeightPrims(
            plane_z=np.array(planes),
            box_pos=np.array([b[0] for b in boxes]).reshape(-1, 3),
            box_rot=np.array([b[1] for b in boxes]).reshape(-1, 3, 3),
            box_half=np.array([b[2] for b in boxes]).reshape(-1, 3),
            cyl_pos=np.array([c[0] for c in cyls]).reshape(-1, 3),
            cyl_radius=np.array([c[1][0] for c in cyls]),
            cyl_half=np.array([c[1][1] for c in cyls]),
            cyl_cap=np.array([c[2] for c in cyls]),
        )

    def tops(self, xy: np.ndarray, z0: float) -> np.ndarray | None:
        """Height of the first surface a ray straight down from ``(x, y, z0)`` meets, for
        points ``xy`` ``(N, 2)`` [m]; None when a solid reaches above ``z0`` over a point
        (the ray would start inside it: left to ``mj_ray``)."""
        top = np.full(len(xy), -np.inf)
        if len(self.plane_z):
            below = self.plane_z[self.plane_z < z0]
            if len(below):
                top[:] = below.max()
        if len(self.box_pos):
            rel = xy[:, None, :] - self.box_pos[None, :, :2]  # (N, B, 2)
            local = np.einsum("nbk,bkj->nbj", rel, self.box_rot[:, :2, :2])  # R^T (x, y)
            inside = np.all(np.abs(local) <= self.box_half[None, :, :2], axis=2)
            z = np.where(inside, (self.box_pos[:, 2] + self.box_half[:, 2])[None], -np.inf)
            if np.any(z >= z0):
                return None
            top = np.maximum(top, z.max(axis=1))
        if len(self.cyl_pos):
            r = np.linalg.norm(xy[:, None, :] - self.cyl_pos[None, :, :2], axis=2)
            dome = self.cyl_cap[None] * np.sqrt(np.maximum(self.cyl_radius[None] ** 2 - r**2, 0))
            z = np.where(r <= self.cyl_radius[None],
                         (self.cyl_pos[:, 2] + self.cyl_half)[None] + dome, -np.inf)  # fmt: skip
            if np.any(z >= z0):
                return None
            top = np.maximum(top, z.max(axis=1))
        return top


def legged_feature_spec(model: mujoco.MjModel, info: robotlib.RobotInfo) -> LeggedFeatureSpec:
    """Resolve base, joints and feet of ``info``'s robot in ``model``."""
    base = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, info.base_body)
    if base < 0:
        raise ConfigError(f"model has no base body {info.base_body!r}")
    feet = []
    for name in info.foot_geoms:
        g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)
        if g < 0:
            raise ConfigError(f"model has no foot geom {name!r}")
        feet.append(int(g))
    jnt = model.actuator_trnid[:, 0]
    colliding = (model.geom_contype != 0) | (model.geom_conaffinity != 0)
    floor = np.flatnonzero(
        colliding & (model.geom_bodyid == 0) & (model.geom_group != robotlib.OBSTACLE_GROUP)
    )
    slot = np.full(model.ngeom, -1, np.int64)
    slot[feet] = np.arange(len(feet))
    is_floor = np.zeros(model.ngeom, np.bool_)
    is_floor[floor] = True
    heights = np.zeros(6, np.uint8)
    heights[[robotlib.FLOOR_GROUP, robotlib.OBSTACLE_GROUP]] = 1
    fan = np.zeros(6, np.uint8)
    fan[robotlib.OBSTACLE_GROUP] = 1
    return LeggedFeatureSpec(
        base_body=int(base),
        qpos_adr=np.asarray(model.jnt_qposadr[jnt]),
        dof_adr=np.asarray(model.jnt_dofadr[jnt]),
        foot_geoms=tuple(feet),
        floor_geoms=frozenset(int(g) for g in floor),
        height_groups=heights,
        height_prims=HeightPrims.of(model, heights),
        fan_groups=fan,
        foot_slot=slot,
        is_floor=is_floor,
    )


# --- robot state (IMU, encoders) ------------------------------------------------------


def base_pose(data: mujoco.MjData, spec: LeggedFeatureSpec) -> np.ndarray:
    """Base pose on the floor ``(x, y, yaw)`` [m, m, rad]; yaw of the base x axis."""
    p = data.xpos[spec.base_body]
    r = data.xmat[spec.base_body]  # row-major 3x3: r[0], r[3] = x axis's world x, y
    return np.array([p[0], p[1], math.atan2(r[3], r[0])])


def gravity_in_base(data: mujoco.MjData, spec: LeggedFeatureSpec) -> np.ndarray:
    """Unit gravity direction in the base frame ``(3,)`` (``(0, 0, -1)`` when level)."""
    rot = data.xmat[spec.base_body].reshape(3, 3)
    return np.asarray(-rot[2])  # rot.T @ (0, 0, -1)


def gyro(model: mujoco.MjModel, data: mujoco.MjData, spec: LeggedFeatureSpec) -> np.ndarray:
    """Angular velocity of the base in the base frame ``(3,)`` [rad/s] (a gyroscope)."""
    res = np.zeros(6)
    mujoco.mj_objectVelocity(model, data, mujoco.mjtObj.mjOBJ_BODY, spec.base_body, res, 1)
    return res[:3]


def joint_state(data: mujoco.MjData, spec: LeggedFeatureSpec) -> tuple[np.ndarray, np.ndarray]:
    """Actuated joint positions [rad] and velocities [rad/s], actuator order, ``(nu,)`` each."""
    return data.qpos[spec.qpos_adr].copy(), data.qvel[spec.dof_adr].copy()


def target_lead(data: mujoco.MjData, spec: LeggedFeatureSpec) -> np.ndarray:
    """Servo targets (``data.ctrl``) minus measured joint positions ``(nu,)`` [rad]."""
    return np.asarray(data.ctrl - data.qpos[spec.qpos_adr])


def root_velocity(
    model: mujoco.MjModel, data: mujoco.MjData, spec: LeggedFeatureSpec
) -> np.ndarray:
    """Base velocity in the root frame: forward, left [m/s] and yaw rate [rad/s], ``(3,)``."""
    res = np.zeros(6)
    mujoco.mj_objectVelocity(model, data, mujoco.mjtObj.mjOBJ_BODY, spec.base_body, res, 0)
    yaw = base_pose(data, spec)[2]
    c, s = math.cos(yaw), math.sin(yaw)
    v = res[3:]
    return np.array([c * v[0] + s * v[1], -s * v[0] + c * v[1], res[2]])


def foot_contacts(data: mujoco.MjData, spec: LeggedFeatureSpec) -> np.ndarray:
    """``(n_feet,)`` 1.0 where a foot touches the floor or terrain, else 0.0."""
    out = np.zeros(len(spec.foot_geoms))
    if kernels.AVAILABLE and spec.foot_slot is not None and spec.is_floor is not None:
        con = data.contact
        kernels.foot_touch(con.geom1, con.geom2, con.dist, spec.foot_slot, spec.is_floor, out)
        return out
    index = {g: i for i, g in enumerate(spec.foot_geoms)}
    for i in range(data.ncon):
        c = data.contact[i]
        if c.dist > 0:
            continue
        g1, g2 = int(c.geom1), int(c.geom2)
        if g1 in index and g2 in spec.floor_geoms:
            out[index[g1]] = 1.0
        elif g2 in index and g1 in spec.floor_geoms:
            out[index[g2]] = 1.0
    return out


# --- trajectory ---------------------------------------------------------------------------


class BaseHistory:
    """The base poses of the last ``window_s`` at the control rate (a ring buffer).

    Push the pose of each control step (:func:`base_pose`) before evaluating that step's
    features; before the buffer is full, the past reads the oldest pose pushed (the robot was
    standing there).

    Args:
        control_dt: Control period [s].
        window_s: How far back the past reaches [s].
    """

    def __init__(self, control_dt: float, window_s: float = 1.0) -> None:
        if control_dt <= 0:
            raise ConfigError(f"control_dt must be > 0, got {control_dt}")
        self.dt = float(control_dt)
        self.capacity = math.ceil(window_s / control_dt - 1e-9) + 1
        self._buf = np.zeros((self.capacity, 3))
        self._count = 0

    def __len__(self) -> int:
        return min(self._count, self.capacity)

    def push(self, pose: np.ndarray) -> None:
        """Append ``(x, y, yaw)``; the first push fills the whole past with it."""
        if self._count == 0:
            self._buf[:] = pose
        self._buf[self._count % self.capacity] = pose
        self._count += 1

    def ago(self, t: np.ndarray) -> np.ndarray:
        """Poses ``(k, 3)`` ``t`` ``(k,)`` seconds before the latest push (nearest step)."""
        if self._count == 0:
            raise ConfigError("base history is empty: push a pose first")
        steps = np.minimum(np.rint(np.asarray(t) / self.dt).astype(int), len(self) - 1)
        return self._buf[(self._count - 1 - steps) % self.capacity]

    def root_samples(self, t: np.ndarray, pose: np.ndarray, out: np.ndarray) -> None:
        """:meth:`ago` in the root frame of ``pose`` (:func:`to_root`), compiled, into ``out``
        ``(k, 4)``."""
        if self._count == 0:
            raise ConfigError("base history is empty: push a pose first")
        kernels.past_samples(
            self._buf, self._count, self.dt, np.asarray(t, dtype=float), pose, out
        )


def to_root(world_xy: np.ndarray, world_yaw: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """World ground points ``(k, 2)`` and headings ``(k,)`` as ``(forward, left, dir_f,
    dir_l)`` rows ``(k, 4)`` in the root frame of ``pose`` ``(x, y, yaw)``."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    rel = world_xy - pose[:2]
    rel_yaw = world_yaw - pose[2]
    return np.stack(
        [
            c * rel[:, 0] + s * rel[:, 1],
            -s * rel[:, 0] + c * rel[:, 1],
            np.cos(rel_yaw),
            np.sin(rel_yaw),
        ],
        1,
    )


def trajectory_samples(
    history: BaseHistory, route: FloorGuide, pose: np.ndarray, cfg: LeggedFeatureConfig
) -> np.ndarray:
    """The 12 (``cfg.n_samples``) trajectory samples in the root frame, ``(n_samples, 4)``
    rows of ``(forward, left, dir_forward, dir_left)`` [m, m, -, -], oldest first: the past
    from ``history``, now (``(0, 0, 1, 0)``), the future along ``route``."""
    t_past = cfg.sample_dt * np.arange(cfg.n_past, 0, -1)
    out = np.empty((cfg.n_samples, 4))
    if kernels.AVAILABLE:
        history.root_samples(t_past, pose, out[: cfg.n_past])
    else:
        past = history.ago(t_past)
        out[: cfg.n_past] = to_root(past[:, :2], past[:, 2], pose)
    out[cfg.n_past] = (0.0, 0.0, 1.0, 0.0)
    yaw_limit = route.cfg.max_yaw_rate if cfg.max_yaw_rate is None else cfg.max_yaw_rate
    pts, dirs = route.future(pose, cfg.n_future, cfg.sample_dt, cfg.nominal_speed, yaw_limit)
    out[cfg.n_past + 1 :, :2] = pts
    out[cfg.n_past + 1 :, 2:] = dirs
    return out


# --- environment (rays) ---------------------------------------------------------------


def terrain_heights(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    spec: LeggedFeatureSpec,
    samples: np.ndarray,
    pose: np.ndarray,
    cfg: LeggedFeatureConfig,
) -> np.ndarray:
    """Height of floor or obstacle tops under each sample and ``side_m`` to its right and
    left, relative to the base height, ``(n, 3)`` [m] as ``(right, centre, left)``.

    Args:
        samples: ``(n, 4)`` from :func:`trajectory_samples` (root frame).
        pose: Base pose ``(x, y, yaw)`` the samples are relative to.
    """
    z0 = float(data.xpos[spec.base_body][2]) + cfg.probe_m
    prims = spec.height_prims
    if prims is not None and kernels.AVAILABLE:
        out = np.empty((len(samples), 3))
        if kernels.sample_heights(
            np.ascontiguousarray(samples), np.asarray(pose, dtype=float), cfg.side_m, z0,
            cfg.probe_m, cfg.drop_m, prims.plane_z, prims.box_pos, prims.box_rot,
            prims.box_half, prims.cyl_pos, prims.cyl_radius, prims.cyl_half, prims.cyl_cap,
            out,
        ):  # fmt: skip
            return out
    c, s = math.cos(pose[2]), math.sin(pose[2])
    rot = np.array([[c, -s], [s, c]])
    centre = samples[:, :2] @ rot.T + pose[:2]  # (n, 2) world
    left = samples[:, 2:] @ rot.T @ np.array([[0.0, 1.0], [-1.0, 0.0]])  # facing rotated +90
    if prims is not None and not kernels.AVAILABLE:
        sides = np.array([-cfg.side_m, 0.0, cfg.side_m])
        pts = centre[:, None, :] + sides[None, :, None] * left[:, None, :]  # (n, 3, 2)
        top = prims.tops(pts.reshape(-1, 2), z0)
        if top is not None:
            hit = np.isfinite(top) & (z0 - top <= _RAY_MAX)
            # as from mj_ray: the probe height less the distance down to the hit
            return np.where(hit, cfg.probe_m - (z0 - top), -cfg.drop_m).reshape(len(samples), 3)
    down = -_UP
    geomid = np.zeros(1, np.int32)
    out = np.empty((len(samples), 3))
    for i in range(len(samples)):
        for j, side in enumerate((-cfg.side_m, 0.0, cfg.side_m)):
            xy = centre[i] + side * left[i]
            d = mujoco.mj_ray(
                model, data, np.array([xy[0], xy[1], z0]), down, spec.height_groups, 1, -1, geomid
            )
            out[i, j] = (cfg.probe_m - d) if d >= 0 else -cfg.drop_m
    return out


def obstacle_fan(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    spec: LeggedFeatureSpec,
    pose: np.ndarray,
    cfg: LeggedFeatureConfig,
) -> np.ndarray:
    """Distances [m] along horizontal rays from the base at the fan's angles about the base
    yaw (roll and pitch ignored), ``(fan_rays,)``; misses read ``fan_range_m``."""
    n = cfg.fan_rays
    dist = np.zeros(n)
    geomid = np.zeros(n, np.int32)
    pnt = np.array(data.xpos[spec.base_body], dtype=float)
    if kernels.AVAILABLE:
        vec = np.empty(3 * n)
        kernels.fan_directions(float(pose[2]), _fan_angles(cfg), vec)
    else:
        ang = pose[2] + _fan_angles(cfg)
        vec = np.stack([np.cos(ang), np.sin(ang), np.zeros(n)], 1).ravel()
    mujoco.mj_multiRay(
        model, data, pnt, vec, spec.fan_groups, 1, -1, geomid, dist, None, n, cfg.fan_range_m
    )
    if kernels.AVAILABLE:
        kernels.fan_ranges(dist, cfg.fan_range_m)
        return dist
    return np.asarray(np.where((dist < 0) | (dist > cfg.fan_range_m), cfg.fan_range_m, dist))


@functools.cache
def _fan_angles(cfg: LeggedFeatureConfig) -> np.ndarray:
    """:meth:`LeggedFeatureConfig.fan_angles`, once per configuration (read only)."""
    out = cfg.fan_angles()
    out.flags.writeable = False
    return out


# --- the whole input ------------------------------------------------------------------


def legged_feature_groups(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    spec: LeggedFeatureSpec,
    history: BaseHistory,
    route: FloorGuide,
    cfg: LeggedFeatureConfig,
    styles: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """Every input group of :func:`legged_input_layout`, by name, each flat.

    Args:
        history: Base poses up to and including this step's (see :class:`BaseHistory`).
        styles: ``(n_samples, n_styles)`` style weights per sample when ``cfg.n_styles``.
    """
    pose = base_pose(data, spec)
    traj = trajectory_samples(history, route, pose, cfg)
    q, dq = joint_state(data, spec)
    out = {
        "traj_past": traj[: cfg.n_past].ravel(),
        "traj_future": traj[cfg.n_past :].ravel(),
    }
    if cfg.n_styles:
        if styles is None or np.shape(styles) != (cfg.n_samples, cfg.n_styles):
            raise ConfigError(f"styles must have shape ({cfg.n_samples}, {cfg.n_styles})")
        out["traj_style"] = np.asarray(styles, dtype=float).ravel()
    out["heights"] = terrain_heights(model, data, spec, traj, pose, cfg).ravel()
    out["obst_fan"] = obstacle_fan(model, data, spec, pose, cfg)
    out["gravity"] = gravity_in_base(data, spec)
    out["gyro"] = gyro(model, data, spec)
    out["base_vel"] = root_velocity(model, data, spec)
    out["q"] = q
    out["dq"] = dq
    if cfg.target_lead:
        out["target_lead"] = target_lead(data, spec)
    return out


def legged_input(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    spec: LeggedFeatureSpec,
    history: BaseHistory,
    route: FloorGuide,
    cfg: LeggedFeatureConfig,
    styles: np.ndarray | None = None,
) -> np.ndarray:
    """The PFNN input vector ``(legged_input_layout(n_joints, cfg).size,)``."""
    groups = legged_feature_groups(model, data, spec, history, route, cfg, styles)
    layout = legged_input_layout(spec.n_joints, cfg)
    return np.concatenate([groups[name] for name in layout.names])
