"""Retargeting by inverse kinematics with mink, frame by frame, in two stages (as GMR does).

Per clip frame, warm-started from the previous solution (the first from the robot's
``home`` pose, since a bad first frame would otherwise spoil the clip):

1. **orientations**: the map's stage-1 costs (mostly orientation tasks) bring the limbs into
   the subject's directions;
2. **positions**: the stage-2 costs (positions, feet heavy) put the frames on their targets.

Each stage runs a few differential-IK steps (:func:`sim.replay.step.solve_step`, DAQP),
stopping early once a step no longer moves, with the joint ranges narrowed to the servo
ranges (the actuators' ``ctrlrange``) and the servos' no-load speeds as bounds on each
step (a frame may move each joint by at most ``speed * max_stretch / fps``;
:mod:`sim.replay.timing` then stretches time where the motion is faster than the servos, so
``max_stretch`` is the most one frame can be slowed down), and the collision limits of
:mod:`sim.replay.collision` (robot geom pairs that can meet, and the floor for a floating
base). Stance feet are pinned by :mod:`sim.replay.pins`. A clip faster than ``ik_rate_hz``
is solved on every n-th frame (and around every stance change); a frame between starts from
the interpolation of the two around it and takes ``between_iterations`` position steps, which
put its stance feet back on their pins (joint-space interpolation moves them off).
"""

from __future__ import annotations

import copy
import logging
from collections.abc import Mapping
from dataclasses import dataclass

import mink
import mujoco
import numpy as np

from robopfnn.errors import ConfigError
from robopfnn.params import check_fields, param
from sim.replay.balance_limit import BalanceLimit
from sim.replay.collision import (
    CollisionLimit,
    FloorLimit,
    flat_floor_z,
    floor_pairs,
    reachable_pairs,
    self_collision_pairs,
)
from sim.replay.maps import RetargetMap, check_robot
from sim.replay.pins import PointPin, pin_pose_here, pose_pin
from sim.replay.step import JointBox, Posture, Target, solve_step
from sim.replay.targets import TargetTrajectory
from sim.robot import actuated_joint_names, home_key_id, robot_info

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class RetargetConfig:
    """IK settings.

    Attributes:
        stage1_iterations: IK steps of the orientation stage per frame.
        stage2_iterations: IK steps of the position stage per frame.
        max_stretch: Most a frame's duration may be stretched by the velocity limit [-].
        damping: Levenberg-Marquardt damping of the QP [-].
        first_frame_damping: The same on the first frame, solved from home without speed
            bounds: far from its targets the lighter damping overshoots and the steps
            alternate between two poses instead of converging, and the second frame then
            jumps to the pose the first should have had.
        collision_margin_m: Smallest distance kept between robot collision geoms [m].
        collision_detection_m: Distance under which a geom pair enters the QP [m].
        ik_rate_hz: Clip frames solved per second [Hz] (every frame of a clip recorded at
            this rate or slower, and every frame where a stance lock begins or ends); those
            between start from the interpolation of the two solved around them.
        between_iterations: IK steps (position stage) of a frame between two solved ones,
            from their interpolation, to put its stance feet back on their pins and its
            targets in reach (0: the interpolation as it is).
        converged_rad: A stage stops early when its last step moved no joint by more [rad].
        touchdown_iterations: Extra IK steps (each one more step of time) to bring a foot
            that touches down onto its lock.
        lock_tolerance_m: Distance from its lock at which a landing foot is pinned [m].
        balance: Keep a legged robot's whole-body centre of mass over its feet while all of
            them stand (:class:`sim.replay.balance_limit.BalanceLimit`): a standing clip's
            poses are held statically; a step (a foot in the air) is held by its motion, and
            asking a walk's single support for static balance made the biped's walk worse
            (169 frames outside the support polygon instead of 13, tracking error median
            3 -> 16 mm). Where the motion's momentum would still tip it, the clip is
            slowed (:func:`sim.replay.zmp.balanced_times`).
        zmp_margin_m: How far inside the support polygon the zero-moment point is kept by
            slowing the clip (with ``balance``) [m].
        balance_margin_m: How far inside the support polygon's edges [m]: held still, poses
            with 3.6-17 mm fell and poses with 30-36 mm stood (docs/benchmarks.md).
    """

    stage1_iterations: int = param(1, "IK steps of the orientation stage per frame", ge=0, le=50)
    stage2_iterations: int = param(3, "IK steps of the position stage per frame", ge=1, le=50)
    max_stretch: float = param(4.0, "most one frame may be slowed by the velocity limit", ge=1,
                               le=100)  # fmt: skip
    damping: float = param(1e-3, "damping of the IK QP", ge=0, le=10)
    first_frame_damping: float = param(0.05, "damping of the IK QP on the first frame (from "
                                       "home)", ge=0, le=10)  # fmt: skip
    collision_margin_m: float = param(0.005, "distance kept between robot geoms [m]", ge=0, le=0.1)
    collision_detection_m: float = param(0.025, "geom pairs nearer than this enter the IK [m]",
                                         gt=0, le=0.5)  # fmt: skip
    ik_rate_hz: float = param(60.0, "IK solves per second of clip; frames between start "
                              "from the interpolation", gt=0, le=1000)  # fmt: skip
    between_iterations: int = param(1, "IK steps of a frame between two solved ones, from "
                                    "their interpolation", ge=0, le=50)  # fmt: skip
    converged_rad: float = param(1e-4, "a stage stops when a step moves no joint more [rad]",
                                 gt=0, le=0.1)  # fmt: skip
    touchdown_iterations: int = param(20, "extra IK steps to land a foot on its stance lock",
                                      ge=0, le=200)  # fmt: skip
    lock_tolerance_m: float = param(0.002, "a landing foot this near its lock is pinned [m]",
                                    gt=0, le=0.1)  # fmt: skip
    balance: bool = param(True, "keep a legged robot's centre of mass over its stance feet")
    zmp_margin_m: float = param(0.01, "how far inside the support polygon the zero-moment "
                                "point is kept by slowing the clip [m]", ge=0, le=0.2)  # fmt: skip
    balance_margin_m: float = param(0.035, "how far inside the stance feet's support polygon "
                                    "the centre of mass is kept [m]", ge=0, le=0.2)  # fmt: skip

    def __post_init__(self) -> None:
        check_fields(self, "retarget")


@dataclass(frozen=True)
class RetargetResult:
    """Joint trajectory of a retargeted clip.

    Attributes:
        qpos: ``(F, nq)`` configurations, one per clip frame.
        fps: Frames per second of the clip.
        qp_failures: IK steps whose QP had no solution (the step was skipped).
        ik_steps: IK steps taken in all.
        pin_releases: IK steps on which the stance pins had to be held softly.
    """

    qpos: np.ndarray
    fps: float
    qp_failures: int
    ik_steps: int = 0
    pin_releases: int = 0


def servo_range_model(model: mujoco.MjModel) -> mujoco.MjModel:
    """A copy of ``model`` whose actuated joints' ranges are their actuators' ``ctrlrange``
    (the servo limits), so the IK cannot leave them."""
    out = copy.deepcopy(model)
    for a in range(out.nu):
        if out.actuator_ctrllimited[a]:
            j = int(out.actuator_trnid[a, 0])
            lo, hi = out.actuator_ctrlrange[a]
            out.jnt_range[j] = (max(lo, out.jnt_range[j, 0]), min(hi, out.jnt_range[j, 1]))
            out.jnt_limited[j] = 1
    return out


class Retargeter:
    """Two-stage mink IK of a :class:`TargetTrajectory` onto one robot.

    Args:
        model: The robot (a scene is fine); it is copied, with joint ranges narrowed to the
            servo ranges.
        rmap: The map the targets were built with.
        robot: The robot's name (checked against the map).
        joint_speeds: Highest speed of each actuated joint [rad/s] (the servos' no-load
            speeds); joints not named are not limited.
        config: IK settings.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        rmap: RetargetMap,
        robot: str,
        joint_speeds: Mapping[str, float],
        config: RetargetConfig | None = None,
    ) -> None:
        check_robot(rmap, model, robot)
        self.cfg = config or RetargetConfig()
        self.model = servo_range_model(model)
        self.rmap = rmap
        names = set(actuated_joint_names(self.model))
        unknown = sorted(set(joint_speeds) - names)
        if unknown:
            raise ConfigError(f"joint speeds name unknown joint(s) {', '.join(unknown)}")
        if any(not v > 0 for v in joint_speeds.values()):
            raise ConfigError("joint speeds must be > 0 rad/s")
        self.joint_speeds = dict(joint_speeds)
        self.conf = mink.Configuration(self.model)
        self.q_home = self.model.key_qpos[home_key_id(self.model)].copy()
        self.floating = bool(np.any(self.model.jnt_type == mujoco.mjtJoint.mjJNT_FREE))
        self.tasks = [Target(self.model, t.frame, t.frame_type, position_cost=0.0,
                             orientation_cost=0.0, lm_damping=1e-2)
                      for t in rmap.targets]  # fmt: skip
        self.root_task = Target(self.model, rmap.root.frame, "body", position_cost=0.0,
                                orientation_cost=0.0, lm_damping=1e-2)  # fmt: skip
        self.posture = Posture(self.model, cost=rmap.posture_cost)
        self.posture.set_target(self.q_home)
        pairs = reachable_pairs(self.model, self_collision_pairs(self.model),
                                self.cfg.collision_margin_m + _REACH_SLACK_M)  # fmt: skip
        self.box = JointBox(self.model, self.joint_speeds)
        self.limits: list[CollisionLimit | FloorLimit | BalanceLimit] = []
        if pairs:
            self.limits.append(CollisionLimit(
                self.model, geom_pairs=[([a], [b]) for a, b in pairs],
                minimum_distance_from_collisions=self.cfg.collision_margin_m,
                collision_detection_distance=self.cfg.collision_detection_m,
            ))  # fmt: skip
        if self.floating:  # no part of a standing robot below the floor, whatever the clip
            self.limits.append(self._floor_limit())
        self.balance: BalanceLimit | None = None
        self._feet: list[int] = []
        if self.floating and self.cfg.balance:
            info = robot_info(robot)
            self.balance = BalanceLimit(self.model, self.model.body(info.base_body).id,
                                        self.cfg.balance_margin_m)  # fmt: skip
            self._feet = [self.model.geom(g).id for g in info.foot_geoms]
            self.limits.append(self.balance)
        self._lockable = [k for k, t in enumerate(rmap.targets) if t.contact is not None]
        self._pins = {k: PointPin(self.model, rmap.targets[k].frame, rmap.targets[k].frame_type)
                      for k in self._lockable}  # fmt: skip
        self._pose_pins = {k: pose_pin(rmap.targets[k].frame, rmap.targets[k].frame_type)
                           for k in self._lockable if rmap.targets[k].lock == "pose"}  # fmt: skip
        self._pin_bodies = {k: frame_body(self.model, rmap.targets[k].frame,
                                           rmap.targets[k].frame_type)
                            for k in self._lockable}  # fmt: skip
        self._costs = (self._stage_costs(0), self._stage_costs(1))
        self._stats = _Stats()
        self._damping = self.cfg.damping

    def _floor_limit(self) -> CollisionLimit | FloorLimit:
        pairs = floor_pairs(self.model)
        z = flat_floor_z(self.model, sorted({b for _, b in pairs}))
        if z is not None:
            return FloorLimit(self.model, sorted({a for a, _ in pairs}), z, -_FLOOR_GIVE_M,
                              self.cfg.collision_detection_m)  # fmt: skip
        return CollisionLimit(
            self.model,
            geom_pairs=[([a], [b]) for a, b in pairs],
            minimum_distance_from_collisions=-_FLOOR_GIVE_M,
            collision_detection_distance=self.cfg.collision_detection_m,
        )

    def _stage_costs(self, stage: int) -> list[tuple[int, Target, np.ndarray]]:
        """(target index, -1 for the root; task; its ``(6,)`` costs) of every frame task
        with a cost in ``stage``."""
        specs = list(enumerate(zip(self.rmap.targets, self.tasks, strict=True)))
        if self.floating:
            specs.append((-1, (self.rmap.root, self.root_task)))
        out = []
        for k, (spec, task) in specs:
            pc, oc = spec.position_cost[stage], spec.orientation_cost[stage]
            if pc > 0 or oc > 0:
                out.append((k, task, np.array([pc] * 3 + [oc] * 3, dtype=float)))
        return out

    def _stage_tasks(self, stage: int, pinned: set[int]) -> list[mink.Task]:
        """Soft tasks of a stage; pinned targets are constraints instead and left out."""
        tasks: list[mink.Task] = [self.posture]
        for k, task, cost in self._costs[stage]:
            if k not in pinned:
                task.set_costs(cost)  # the tasks are shared by both stages
                tasks.append(task)
        return tasks

    def _set_targets(self, poses: np.ndarray, f: int) -> None:
        """Targets of frame ``f`` from ``poses`` ``(F, K + 1, 7)`` (:func:`_target_poses`)."""
        for k, task in enumerate(self.tasks):
            task.set_target(mink.SE3(wxyz_xyz=poses[f, k]))
        self.root_task.set_target(mink.SE3(wxyz_xyz=poses[f, -1]))

    def retarget(self, traj: TargetTrajectory, progress: bool = False) -> RetargetResult:
        """Joint configurations ``(F, nq)`` following ``traj``; ``progress`` shows a bar.

        Stance feet: on the frame a locked target touches down it is driven onto its lock
        (with up to ``touchdown_iterations`` extra IK steps, so a frame the servos cannot
        follow in time is stretched rather than the foot landing short); from the next frame
        on it is pinned where it landed (:mod:`sim.replay.pins`) until it lifts off.
        """
        from tqdm import tqdm

        q0 = self.q_home.copy()
        if self.floating:  # start the base on the first root target
            q0[:3] = traj.root_position[0]
            q0[3:7] = mink.SO3.from_matrix(traj.root_rotation[0]).wxyz
        self.conf.update(q0)
        solved = ik_frames(traj.locked, traj.fps, self.cfg.ik_rate_hz)
        poses = _target_poses(traj)
        out = np.empty((len(solved), self.model.nq))
        iters = (self.cfg.stage1_iterations, self.cfg.stage2_iterations)
        # per IK step, so that a clip frame's budget is max_stretch frame periods
        dt_frame = self.cfg.max_stretch / traj.fps / sum(iters)
        self._stats = _Stats()
        pinned: set[int] = set()
        between_pins: set[int] = set()
        between: dict[int, np.ndarray] = {}
        bar = tqdm(total=traj.n_frames, desc="retarget", unit="frame", disable=not progress,
                   leave=False)  # fmt: skip
        for i, f in enumerate(solved):
            dt = dt_frame * (f - solved[i - 1] if i else 1)
            self._set_targets(poses, f)
            locked = traj.locked[f]
            pinned &= {k for k in pinned if locked[k]}  # lifted off: free again
            self._hold(pinned)
            landing = [k for k in self._lockable if locked[k] and k not in pinned]
            self._damping = self.cfg.first_frame_damping if i == 0 else self.cfg.damping
            if i == 0:  # the way from home to the first pose is no part of the clip: no speed
                self._solve(_FIRST_FRAME_ITERATIONS, dt, False, pinned)
            else:
                self._solve(iters, dt, True, pinned)
            if landing:
                self._land(traj, f, landing, dt, pinned, first=i == 0)
            self._damping = self.cfg.damping
            for k in landing:
                self._pin_here(k)
                pinned.add(k)
            self._hold(pinned)
            if i == 0 and self.balance is not None and pinned:  # balanced where it stands
                self._damping = self.cfg.first_frame_damping
                self._solve(_FIRST_FRAME_ITERATIONS, dt, False, pinned)
                self._damping = self.cfg.damping
            out[i] = self.conf.q
            if i and f - solved[i - 1] > 1 and self.cfg.between_iterations:
                self._between(poses, solved[i - 1], f, out[i - 1], out[i], dt_frame,
                              between_pins, between, pinned)  # fmt: skip
            between_pins = set(pinned)
            bar.update(f + 1 - bar.n)
        bar.close()
        out = interpolate_qpos(self.model, solved, out, traj.n_frames)
        for f, q in between.items():
            out[f] = q
        st = self._stats
        if st.failures:
            log.warning("%d IK steps had no QP solution and were skipped", st.failures)
        return RetargetResult(qpos=out, fps=traj.fps, qp_failures=st.failures,
                              ik_steps=st.steps, pin_releases=st.releases)  # fmt: skip

    def _between(self, poses: np.ndarray, a: int, b: int, q_a: np.ndarray, q_b: np.ndarray,
                 dt: float, pins: set[int], out: dict[int, np.ndarray], pinned: set[int]
                 ) -> None:  # fmt: skip
        """Frames strictly between the solved frames ``a`` and ``b`` into ``out``: each from
        the interpolation of ``q_a`` and ``q_b``, refined by ``between_iterations`` position
        steps of ``dt`` under the stance pins ``pins`` it shares with ``a`` (no lock changes
        in between, :func:`ik_frames`); then the solver is put back on frame ``b``
        (``pinned``)."""
        qs = interpolate_qpos(self.model, [0, b - a], np.stack([q_a, q_b]), b - a + 1)
        self._hold(pins)
        for f in range(a + 1, b):
            self.conf.update(qs[f - a])
            self._set_targets(poses, f)
            self._solve((0, self.cfg.between_iterations), dt, True, pins)
            out[f] = self.conf.q.copy()
        self.conf.update(q_b)
        self._set_targets(poses, b)
        self._hold(pinned)

    def _land(self, traj: TargetTrajectory, f: int, landing: list[int], dt: float,
              pinned: set[int], first: bool) -> None:  # fmt: skip
        """Extra position steps until every landing target is on its lock."""
        for _ in range(self.cfg.touchdown_iterations):
            far = [k for k in landing
                   if np.linalg.norm(self._pins[k].position(self.conf) - traj.positions[f, k])
                   > self.cfg.lock_tolerance_m]  # fmt: skip
            if not far:
                return
            moved = self._step(self._stage_tasks(1, pinned), dt, not first, pinned)
            if moved < self.cfg.converged_rad:
                return

    def _hold(self, pinned: set[int]) -> None:
        """Tell the limits which bodies the pins hold: the floor limit every pinned body
        (a pinned foot rests on the floor), the collision limit only those pinned in
        their whole pose (a point pin leaves its body free to turn about the point, so two
        point-pinned legs can still swing into each other)."""
        held = frozenset(self._pin_bodies[k] for k in pinned)
        fixed = frozenset(self._pin_bodies[k] for k in pinned if k in self._pose_pins)
        for lim in self.limits:
            if isinstance(lim, FloorLimit):
                lim.held_bodies = held
            elif isinstance(lim, CollisionLimit):
                lim.held_bodies = fixed
            else:  # the balance limit: over the feet, while the pins hold every one
                down = [g for g in self._feet if self.model.geom_bodyid[g] in held]
                lim.stance_geoms = down if len(down) == len(self._feet) else []

    def _pin_here(self, k: int) -> None:
        pin = self._pins[k]
        pin.pin_here(self.conf)
        if k in self._pose_pins:
            pin_pose_here(self._pose_pins[k], self.conf)

    def _constraints(self, pinned: set[int]) -> list[mink.Task]:
        return [self._pose_pins.get(k, self._pins[k]) for k in sorted(pinned)]

    def _step(self, tasks: list[mink.Task], dt: float, speed: bool, pinned: set[int]) -> float:
        """One IK step (``speed``: within the servo speeds); returns its largest joint change
        [rad] (0 when it failed)."""
        self._stats.steps += 1
        cons = self._constraints(pinned)
        box = self.box.bounds(self.conf.q, dt, speed)
        v: np.ndarray | None
        try:
            v = solve_step(self.conf, tasks, dt, box, self.limits, cons, self._damping)
        except mink.NoSolutionFound:
            v = self._step_fallback(tasks, dt, box, cons) if cons else None
            if v is None:
                self._stats.failures += 1
                return 0.0
        self.conf.integrate_inplace(v, dt)
        return float(np.abs(v).max()) * dt

    def _step_fallback(self, tasks: list[mink.Task], dt: float,
                       box: tuple[np.ndarray, np.ndarray], cons: list[mink.Task]
                       ) -> np.ndarray | None:  # fmt: skip
        """A step the pins made infeasible: first with the collision and balance limits
        relaxed (the pins' drift correction moving a geom inside the margin, the CoM held
        back by the speed bounds), then with the pins held as heavy soft tasks (a pinned leg
        at its range)."""
        colliders = [lim for lim in self.limits if not isinstance(lim, FloorLimit)]
        for lim in colliders:
            lim.relaxed = True
        try:
            return solve_step(self.conf, tasks, dt, box, self.limits, cons, self._damping)
        except mink.NoSolutionFound:
            pass
        finally:
            for lim in colliders:
                lim.relaxed = False
        self._stats.releases += 1
        try:
            return solve_step(self.conf, [*tasks, *_heavy(cons)], dt, box, self.limits, (),
                              self._damping)  # fmt: skip
        except mink.NoSolutionFound:
            return None

    def _solve(self, iters: tuple[int, int], dt: float, speed: bool, pinned: set[int]) -> None:
        """Run both stages on the current targets, each until its steps stop moving."""
        for stage in (0, 1):
            tasks = self._stage_tasks(stage, pinned)
            for _ in range(iters[stage]):
                if self._step(tasks, dt, speed, pinned) < self.cfg.converged_rad:
                    break


def frame_body(model: mujoco.MjModel, name: str, kind: str) -> int:
    """The body a map frame (a body, site or geom named ``name``) moves with."""
    if kind == "body":
        return int(model.body(name).id)
    return int(model.site(name).bodyid[0] if kind == "site" else model.geom(name).bodyid[0])


def ik_frames(locked: np.ndarray, fps: float, rate_hz: float) -> list[int]:
    """Clip frames the IK solves: one every ``fps / rate_hz`` (all of them when the clip is
    no faster than ``rate_hz``), the last, and both frames around every change of a stance
    lock, so a pin is set on the frame of touchdown and held up to the last stance frame
    (no stance frame is interpolated towards a lifted foot). ``locked`` is ``(F, K)``
    bool."""
    n = len(locked)
    step = max(1, int(fps / rate_hz + 0.01))  # BVH frame times are rounded (60 fps: 59.9999)
    keep = set(range(0, n, step)) | {n - 1}
    if locked.size:
        change = np.flatnonzero(np.any(locked[1:] != locked[:-1], axis=1)) + 1
        keep |= {int(c) for c in change} | {int(c) - 1 for c in change}
    return sorted(keep)


def interpolate_qpos(model: mujoco.MjModel, frames: list[int], qpos: np.ndarray, n: int
                     ) -> np.ndarray:  # fmt: skip
    """Configurations ``(n, nq)`` at every clip frame from those solved at ``frames``: linear
    in the joint angles and the base position, normalised for free-joint quaternions."""
    if len(frames) == n:
        return qpos
    t = np.arange(n)
    out = np.stack([np.interp(t, frames, qpos[:, j]) for j in range(model.nq)], axis=1)
    for j in np.flatnonzero(model.jnt_type == mujoco.mjtJoint.mjJNT_FREE):
        a = model.jnt_qposadr[j] + 3
        out[:, a : a + 4] /= np.linalg.norm(out[:, a : a + 4], axis=1, keepdims=True)
    return out


@dataclass
class _Stats:
    steps: int = 0
    failures: int = 0
    releases: int = 0


def _heavy(pins: list[mink.Task]) -> list[mink.Task]:
    """Pins as soft tasks of high cost (copies: the pins keep their own cost)."""
    out = []
    for p in pins:
        q = copy.copy(p)
        q.cost = np.asarray(p.cost, dtype=float) * _PIN_SOFT_COST
        out.append(q)
    return out


_PIN_SOFT_COST = 100.0
"""Cost [1/m, 1/rad] of a pin held softly on a step where it cannot be held exactly."""

_REACH_SLACK_M = 0.01
"""A geom pair enters the self-collision limit if it comes within the margin plus this [m] in
some configuration (:func:`sim.replay.collision.reachable_pairs`)."""

_FLOOR_GIVE_M = 0.002
"""Depth [m] a geom may reach below the floor in the IK: a pinned foot rests on the floor, and
the drift correction of its pin must not be refused by the floor limit."""

_FIRST_FRAME_ITERATIONS = (20, 40)
"""IK steps of the first frame, which starts from home and may be far from it."""


def _target_poses(traj: TargetTrajectory) -> np.ndarray:
    """Every target's and, last, the root's pose per frame as ``(F, K + 1, 7)`` ``wxyz_xyz``
    (quaternions by :func:`mujoco.mju_mat2Quat`, as :meth:`mink.SO3.from_matrix`)."""
    rot = np.concatenate([traj.rotations, traj.root_rotation[:, None]], axis=1)
    pos = np.concatenate([traj.positions, traj.root_position[:, None]], axis=1)
    out = np.empty((*pos.shape[:2], 7))
    out[..., 4:] = pos
    for f, k in np.ndindex(*pos.shape[:2]):
        mujoco.mju_mat2Quat(out[f, k, :4], rot[f, k].ravel())
    return out
