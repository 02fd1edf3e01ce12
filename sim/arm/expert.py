"""The expert: differential inverse kinematics with collision avoidance (mink) toward the goal.

Each control step the expert solves one mink QP on a kinematic copy of the scene: a
position-only :class:`mink.FrameTask` on the ``ee`` site, a light :class:`mink.PostureTask`
toward the home pose (resolves the arm's redundancy smoothly), a soft
:class:`sim.arm.clearance.ClearanceTask` that pushes links away from obstacles nearer than 6 cm
(so the expert does not ride the hard limit, which a learned copy would then touch), and the
limits :class:`mink.ConfigurationLimit` (joint ranges), :class:`mink.VelocityLimit` (joint
speeds) and :class:`mink.CollisionAvoidanceLimit` (robot links vs obstacles and floor). The
end-effector target is a carrot that moves toward the goal at a speed ramped up with bounded
acceleration and slowed near the goal, so the commanded motion is smooth. The solution is
integrated into a reference configuration, kept on a leash to the measured one, and sent as
joint targets.

Fallback when stuck (no progress for ``stuck_window_s``): first a collision-free joint-space
path to the scene's goal witness configuration from the RRT-Connect planner
(:mod:`sim.arm.planner`), followed at a ramped joint speed; if there is none, via points above the
obstacles (up, over, down to the goal); if that stalls too, a joint-space posture task toward
the witness (still under collision limits). Direct reaching resumes after each.
With ``ExpertConfig.witness_first`` the posture task toward the witness comes first (a motion
that a PFNN given the witness as its ``goal_posture`` input can imitate), then the planner,
then via points.
An exact-distance filter rejects any IK step that would go deeper inside the safety margin.
"""

from __future__ import annotations

import logging
from typing import Protocol

import mink
import mujoco
import numpy as np

from robopfnn.controller import arc_direction
from robopfnn.errors import ConfigError
from sim import robot as robotlib
from sim.arm.clearance import ClearanceTask
from sim.arm.expert_config import ExpertConfig, stuck_window
from sim.arm.features import arm_feature_spec, link_obstacle_features
from sim.arm.planner import JointPlanner
from sim.env import GeomClasses

log = logging.getLogger(__name__)

__all__ = ["Expert", "ExpertConfig", "check_model", "solve_position_ik", "stuck_window"]

SOLVER = "daqp"


class GuideLike(Protocol):
    """What the expert needs of a guide: the route polyline from a base-frame point."""

    def path(self, p: np.ndarray, length: float) -> np.ndarray: ...


class Expert:
    """Collision-avoiding differential-IK reacher for one scene.

    Args:
        model: The compiled scene (robot, obstacles, goal site at the goal).
        goal: Goal position in the world frame (3,) [m].
        control_period_s: Control period [s] (the IK integration step).
        q_goal_witness: A collision-free configuration at the goal, for the last fallback.
        config: Tuning.
        rng: Randomness of the fallback planner (default: seed 0, so runs are reproducible).
        guide: Desired end-effector route to the goal (:class:`sim.arm.guide.GuideField`); the
            carrot follows it in direct mode instead of the straight path.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        goal: np.ndarray,
        control_period_s: float,
        q_goal_witness: np.ndarray | None = None,
        config: ExpertConfig | None = None,
        rng: np.random.Generator | None = None,
        guide: GuideLike | None = None,
    ) -> None:
        self.model = model
        self.guide = guide
        self.cfg = config or ExpertConfig()
        self.dt = control_period_s
        self.goal = np.asarray(goal, dtype=float)
        self.qpos_adr = model.jnt_qposadr[model.actuator_trnid[:, 0]]
        self.conf = mink.Configuration(model)
        self._init_tasks(model)
        classes = GeomClasses(model)
        self.limits = self._make_limits(model, classes)
        tops = [model.geom_pos[g][2] + model.geom_rbound[g] for g in classes.obstacle]
        self.obstacle_top = float(max(tops)) if tops else 0.0
        self.q_goal_witness = (
            None
            if q_goal_witness is None or len(q_goal_witness) == 0
            else np.asarray(q_goal_witness, dtype=float)
        )
        home_key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, robotlib.HOME_KEY)
        self.q_home = (model.key_qpos[home_key] if home_key >= 0 else model.qpos0).copy()
        self.q_ref = self.q_home.copy()
        self._meas = mujoco.MjData(model)
        self.dof_adr = model.jnt_dofadr[model.actuator_trnid[:, 0]]
        self.kp = np.maximum(model.actuator_gainprm[:, 0], 1e-6)
        self._ee_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, robotlib.EE_SITE)
        self._base = int(model.body_rootid[model.site_bodyid[self._ee_id]])
        self._init_progress()
        self._fspec = arm_feature_spec(model, self.cfg.detection_distance)
        self.planner = JointPlanner(model)
        self.rng = rng if rng is not None else np.random.default_rng(0)

    def _init_tasks(self, model: mujoco.MjModel) -> None:
        """The IK tasks: the ``ee`` site position, the posture toward home, the posture toward
        the witness and, where ``clearance_cost > 0``, the soft clearance from obstacles."""
        self.ee_task = mink.FrameTask(
            robotlib.EE_SITE, "site", position_cost=1.0, orientation_cost=0.0, lm_damping=1e-3
        )
        self.posture = mink.PostureTask(model, cost=self.cfg.posture_cost)
        self.witness_task = mink.PostureTask(model, cost=1.0)
        self.clearance: ClearanceTask | None = None
        if self.cfg.clearance_cost > 0:
            self.clearance = ClearanceTask(
                model,
                self.cfg.clearance_distance,
                self.cfg.clearance_cost,
                self.cfg.clearance_gain,
            )

    def _make_limits(self, model: mujoco.MjModel, classes: GeomClasses) -> list[mink.Limit]:
        """The IK limits: joint ranges, joint speeds [rad/s] and, where the scene has any,
        collision avoidance of the robot's geoms against obstacles and floor [m]."""
        robot_geoms = [int(g) for g in classes.robot]
        pairs: list[tuple[list[int], list[int]]] = []
        others = [int(g) for g in np.concatenate([classes.obstacle, classes.floor])]
        if others and robot_geoms:
            pairs.append((robot_geoms, others))
        limits: list[mink.Limit] = [mink.ConfigurationLimit(model)]
        names = [
            mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, int(j))
            for j in model.actuator_trnid[:, 0]
        ]
        limits.append(mink.VelocityLimit(model, {n: self.cfg.joint_speed for n in names if n}))
        if pairs:
            limits.append(
                mink.CollisionAvoidanceLimit(
                    model,
                    geom_pairs=pairs,
                    minimum_distance_from_collisions=self.cfg.min_distance,
                    collision_detection_distance=self.cfg.detection_distance,
                )
            )
        return limits

    def _init_progress(self) -> None:
        """The state of a fresh motion: carrot at rest [m/s], direct mode, no waypoints, no
        fallbacks, and zeroed counters and traces."""
        self.speed = 0.0
        self.mode = "direct"
        self.waypoints: list[np.ndarray] = []
        self._progress: list[float] = []
        self.fallbacks = 0
        self.qp_failures = 0
        self.rejected = 0
        self.plans = 0
        self.steps = 0
        self.stuck_steps: list[int] = []
        self.path: list[np.ndarray] = []
        self._witness_tried = False

    def reset(
        self, q_meas: np.ndarray, q_target: np.ndarray | None = None, speed: float = 0.0
    ) -> None:
        """Start from the measured joint angles ``(n,)``.

        Args:
            q_meas: Measured joint angles [rad].
            q_target: Joint targets the arm is currently commanded with (taking over from
                another controller mid-motion); default: at rest, targets = ``q_meas``.
            speed: Current end-effector speed [m/s] (the carrot continues from it).
        """
        self.q_ref = self.q_home.copy()
        self.q_ref[self.qpos_adr] = q_meas
        if q_target is not None:
            # the commanded targets hold the gravity feed-forward: take it off for the reference
            self.q_ref[self.qpos_adr] = q_target
            self.q_ref[self.qpos_adr] -= self._gravity_offset()
        self.posture.set_target(self.q_home)
        self.speed = float(speed)
        self.mode = "direct"
        self.waypoints = []
        self._progress = []
        self.fallbacks = 0
        self.qp_failures = 0
        self.rejected = 0
        self.plans = 0
        self.steps = 0
        self.stuck_steps = []
        self.path = []
        self._witness_tried = False

    def set_goal(
        self,
        goal: np.ndarray,
        q_goal_witness: np.ndarray | None = None,
        guide: GuideLike | None = None,
    ) -> None:
        """Head for a goal that moved, ``(3,)`` [m, world frame], from where the reference is.

        The fallbacks start afresh (direct mode, no via points, no planned path, the witness
        untried) and the carrot from rest; the counters of the episode (steps, fallbacks,
        stuck steps) run on. ``q_goal_witness``: a collision-free posture at the new goal
        ``(n,)`` [rad]; ``guide``: its route (None: the straight path).
        """
        self.goal = np.asarray(goal, dtype=float)
        self.q_goal_witness = (
            None
            if q_goal_witness is None or len(q_goal_witness) == 0
            else np.asarray(q_goal_witness, dtype=float)
        )
        self.guide = guide
        self.speed = 0.0
        self.mode = "direct"
        self.waypoints = []
        self._progress = []
        self.path = []
        self.plans = 0
        self._witness_tried = False

    def _ee(self) -> np.ndarray:
        return self.conf.get_transform_frame_to_world(robotlib.EE_SITE, "site").translation()

    def _target_point(self) -> np.ndarray:
        if self.mode == "via" and self.waypoints:
            return self.waypoints[0]
        return self.goal

    def _start_via(self, ee: np.ndarray) -> None:
        z = min(
            max(self.obstacle_top + self.cfg.via_clearance_m, ee[2], self.goal[2]),
            self.cfg.max_via_height,
        )
        self.waypoints = [
            np.array([ee[0], ee[1], z]),
            np.array([self.goal[0], self.goal[1], z]),
        ]
        self.mode = "via"

    def _start_plan(self) -> bool:
        """Plan a joint path to the witness configuration; False if there is none."""
        if self.q_goal_witness is None or self.plans >= 2:
            return False
        self.plans += 1
        path = self.planner.plan(self.q_ref[self.qpos_adr], self.q_goal_witness, self.rng)
        if path is None:
            return False
        self.path = [np.asarray(p) for p in path[1:]]
        self.mode = "path"
        return True

    def _start_witness(self) -> None:
        """Switch to the joint-space posture task toward the goal witness."""
        assert self.q_goal_witness is not None
        self._witness_tried = True
        self.mode = "witness"
        target = self.q_home.copy()
        target[self.qpos_adr] = self.q_goal_witness
        self.witness_task.set_target(target)

    def _follow_path(self) -> None:
        """Move the reference along the planned path at a ramped joint speed."""
        self.speed = min(1.0, self.speed + 2.0 * self.dt)  # fraction of the speed limit
        budget = self.speed * self.cfg.joint_speed * self.dt
        q = self.q_ref[self.qpos_adr].copy()
        while self.path and budget > 0:
            d = self.path[0] - q
            n = float(np.max(np.abs(d)))
            if n <= budget:
                q = self.path.pop(0)
                budget -= n
            else:
                q = q + d * (budget / n)
                budget = 0.0
        self.q_ref[self.qpos_adr] = q
        if not self.path:
            self.mode = "direct"
            self.speed = 0.0
            self._progress = []

    def _update_mode(self, ee: np.ndarray, err: float) -> None:
        """Advance via points; on lack of progress switch to the next fallback.

        Progress is measured toward the current target: the goal (direct), the next via
        point (via) or the witness configuration (witness, in [rad] scaled by 0.1 m/rad).
        """
        window = stuck_window(self.cfg, self.dt)
        if self.mode == "path":
            return
        if self.mode == "via" and self.waypoints:
            if np.linalg.norm(self.waypoints[0] - ee) < 0.02:
                self.waypoints.pop(0)
                self._progress = []
                if not self.waypoints:
                    self.mode = "direct"
                return
            measure = float(np.linalg.norm(self.waypoints[0] - ee))
        elif self.mode == "witness" and self.q_goal_witness is not None:
            gap = float(np.max(np.abs(self.q_ref[self.qpos_adr] - self.q_goal_witness)))
            if gap < 0.05:
                self.mode = "direct"
                self._progress = []
                return
            measure = 0.1 * gap
        else:
            measure = err
        self._progress.append(measure)
        if len(self._progress) <= window:
            return
        gained = self._progress[-window - 1] - measure
        if gained >= self.cfg.stuck_progress_m or (self.mode == "direct" and err <= 0.01):
            return
        self.fallbacks += 1
        # the window that showed no progress: demonstrations drop it (see sim.datagen)
        self.stuck_steps.extend(range(max(0, self.steps - window), self.steps + 1))
        self._progress = []
        self.speed = 0.0
        first_witness = self.cfg.witness_first and not self._witness_tried
        if self.mode == "direct" and first_witness and self.q_goal_witness is not None:
            log.debug("expert stuck at %.3f m: witness posture first", err)
            self._start_witness()
        elif self.mode == "witness" and self.cfg.witness_first and self._start_plan():
            log.debug("expert stuck in the witness posture: planned a joint path")
        elif self.mode == "witness" and self.cfg.witness_first:
            log.debug("expert stuck in the witness posture: via points")
            self._start_via(ee)
        elif self.mode == "direct" and self._start_plan():
            log.debug("expert stuck at %.3f m: planned a joint path", err)
        elif self.mode == "direct":
            log.debug("expert stuck at %.3f m: via points", err)
            self._start_via(ee)
        elif self.mode == "via" and self.q_goal_witness is not None and not self._witness_tried:
            log.debug("expert stuck at %.3f m: witness posture", err)
            self._start_witness()
        else:
            self.mode = "direct"

    def step(self, q_meas: np.ndarray) -> np.ndarray:
        """Joint position targets ``(n,)`` [rad] for the next control step."""
        self.steps += 1
        gap = self.q_ref[self.qpos_adr] - q_meas
        lim = self.cfg.leash_rad
        if np.max(np.abs(gap)) > lim:
            self.q_ref[self.qpos_adr] = q_meas + np.clip(gap, -lim, lim)
        self.conf.update(self.q_ref)
        ee_ref = self._ee()
        # closed loop on the *measured* end effector: under gravity a position servo sags, so
        # the reference keeps moving until the measured point arrives (integral action)
        self._meas.qpos[:] = self.q_ref
        self._meas.qpos[self.qpos_adr] = q_meas
        mujoco.mj_kinematics(self.model, self._meas)
        ee = self._meas.site_xpos[self._ee_id].copy()
        err = float(np.linalg.norm(self.goal - ee))
        self._update_mode(ee, err)
        if self.mode == "path":
            self._follow_path()
            return np.array(self.q_ref[self.qpos_adr], dtype=float) + self._gravity_offset()
        target = self._target_point()
        base = self._meas.xpos[self._base]
        direction, dist = arc_direction(ee - base, target - base)
        if self.guide is not None and self.mode == "direct":
            rot = self._meas.xmat[self._base].reshape(3, 3)
            route = self.guide.path(rot.T @ (ee - base), 0.0)  # its first leg
            step = route[1] - route[0]
            n = float(np.linalg.norm(step))
            if n > 1e-9:
                direction = rot @ (step / n)
        speed_cap = (
            self.cfg.max_speed
            if self.mode == "via"
            else min(self.cfg.max_speed, self.cfg.approach_gain * dist)
        )
        self.speed = min(speed_cap, self.speed + self.cfg.max_accel * self.dt)
        step_len = min(dist, self.speed * self.dt)
        carrot = ee_ref + direction * step_len
        self.ee_task.set_target(mink.SE3.from_translation(carrot))
        tasks: list[mink.Task] = [self.ee_task, self.posture]
        if self.clearance is not None:
            tasks.append(self.clearance)
        if self.mode == "witness":
            tasks = [self.witness_task]
        try:
            v = mink.solve_ik(
                self.conf, tasks, self.dt, SOLVER, damping=self.cfg.damping, limits=self.limits
            )
            q_new = self.conf.integrate(v, self.dt)
            self._accept(q_new)
        except mink.NoSolutionFound:
            self.qp_failures += 1
        return np.array(self.q_ref[self.qpos_adr], dtype=float) + self._gravity_offset()

    def _clearance(self) -> float:
        """Smallest link-obstacle distance of the configuration in ``self.conf`` [m]."""
        dist, _ = link_obstacle_features(self.model, self.conf.data, self._fspec)
        return float(dist.min()) if dist.size else np.inf

    def _accept(self, q_new: np.ndarray) -> None:
        """Take ``q_new`` as the reference unless it moves deeper inside the safety margin.

        The collision constraint is a linearisation; for box-box pairs its normal can flip, and
        a step may still come closer than allowed. This filter checks the exact distances.
        """
        before = self._clearance()
        self.conf.update(q_new)
        after = self._clearance()
        if after < 0.5 * self.cfg.min_distance and after < before:
            self.rejected += 1
            self.speed = 0.0
            self.conf.update(self.q_ref)
            return
        self.q_ref = q_new

    def _gravity_offset(self) -> np.ndarray:
        """Target offset [rad] whose servo torque ``kp * offset`` holds the reference pose
        against gravity (feed-forward; a position servo alone sags by exactly this much)."""
        d = self._meas
        d.qpos[:] = self.q_ref
        d.qvel[:] = 0.0
        mujoco.mj_forward(self.model, d)
        tau = d.qfrc_bias[self.dof_adr]
        return np.asarray(tau / self.kp, dtype=float)


def solve_position_ik(
    model: mujoco.MjModel,
    goal: np.ndarray,
    q0: np.ndarray | None = None,
    *,
    iters: int = 300,
    tol: float = 0.005,
) -> np.ndarray | None:
    """Joint angles (actuator order) putting ``ee`` at ``goal`` within ``tol`` [m], or None.

    Kinematic only (limits, no obstacles): used to tell a reachable goal from an unreachable one.
    """
    conf = mink.Configuration(model)
    qpos_adr = model.jnt_qposadr[model.actuator_trnid[:, 0]]
    home_key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, robotlib.HOME_KEY)
    q = (model.key_qpos[home_key] if home_key >= 0 else model.qpos0).copy()
    if q0 is not None:
        q[qpos_adr] = q0
    task = mink.FrameTask(
        robotlib.EE_SITE, "site", position_cost=1.0, orientation_cost=0.0, lm_damping=1e-2
    )
    task.set_target(mink.SE3.from_translation(np.asarray(goal, dtype=float)))
    posture = mink.PostureTask(model, cost=1e-3)
    posture.set_target(q.copy())
    limits = [mink.ConfigurationLimit(model)]
    conf.update(q)
    dt = 0.05
    for _ in range(iters):
        v = mink.solve_ik(conf, [task, posture], dt, SOLVER, damping=1e-3, limits=limits)
        conf.integrate_inplace(v, dt)
        ee = conf.get_transform_frame_to_world(robotlib.EE_SITE, "site").translation()
        if np.linalg.norm(ee - goal) < tol:
            return np.array(conf.q[qpos_adr], dtype=float)
    return None


def check_model(model: mujoco.MjModel) -> None:
    """Raise ConfigError unless ``model`` has what the expert needs."""
    if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, robotlib.EE_SITE) < 0:
        raise ConfigError(f"model has no end-effector site {robotlib.EE_SITE!r}")
