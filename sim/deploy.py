"""The deploy seam: a PFNN target source that the hardware streaming loop can call.

:func:`make_target_source` builds the same scene a rollout would (goal, obstacles, seed) for
the robot's task, a *kinematic* copy of it (no physics: only forward kinematics of the measured
joint angles, for the task's observation and judge) and the same PFNN controller. Each call
takes measured joint angles and velocities and returns joint targets, or None once the task's
judge says the goal is within tolerance: a ``hardware.stream.TargetSource``, the one
declaration of that shape. ``hardware.stream`` calls it and never imports sim. A floating-base
robot's observation also needs its base state, which comes through one small interface,
:class:`BaseStateSource` (IMU attitude and gyro, odometry position and velocity).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import mujoco
import numpy as np

from hardware.opencr import ImuReading
from robopfnn.errors import ConfigError
from sim.env import GeomClasses
from sim.registry import task_for
from sim.task import Policy, Stage

if TYPE_CHECKING:
    from sim.legged.stand_up import StandUp
    from sim.scene import Scene


def free_joint(model: mujoco.MjModel) -> int:
    """Index of the model's free joint, or -1."""
    free = np.flatnonzero(model.jnt_type == mujoco.mjtJoint.mjJNT_FREE)
    return int(free[0]) if len(free) else -1


@dataclass(frozen=True)
class BaseState:
    """What a floating-base robot's IMU and odometry report each tick.

    Attributes:
        position: Base position in the world ``(3,)`` [m] (odometry).
        quat: Base orientation ``(4,)`` (w, x, y, z) (the IMU's attitude).
        lin_vel: Base velocity in the world ``(3,)`` [m/s] (odometry).
        gyro: Angular velocity in the base frame ``(3,)`` [rad/s] (the IMU's gyro).
    """

    position: np.ndarray
    quat: np.ndarray
    lin_vel: np.ndarray
    gyro: np.ndarray


class BaseStateSource(Protocol):
    """The one interface a legged robot's base state comes through (one call a tick): the
    rig's IMU and leg odometry (:class:`ImuLegOdometry`), a user's own driver, or a stand-in
    (:class:`StandingBase`). It gets the tick's measured joints ``(n,)`` [rad] and ``(n,)``
    [rad/s] in actuator order (leg odometry needs them; another estimator may ignore them)."""

    def __call__(self, q: np.ndarray, dq: np.ndarray) -> BaseState: ...


def stop_margin(base_state: object) -> float:
    """How far inside the goal tolerance a deploy on ``base_state`` stops [m]: its
    ``stop_margin_m`` where it states one (an estimator whose error tends to lie ahead along
    the walk, :class:`sim.legged.ekf.ImuLegEkf`, or one an absolute pose bounds,
    :class:`sim.legged.odometry.PoseFused`), else 0. The verdict keeps the tolerance."""
    return float(getattr(base_state, "stop_margin_m", 0.0))


class AttitudeSensor(Protocol):
    """An IMU that reports attitude and angular velocity (``hardware.opencr.OpenCRImu``)."""

    def read(self) -> ImuReading: ...


class PFNNTargetSource:
    """Measured ``(q, dq)`` in, joint targets out (None when the goal is reached).

    Args:
        stage: The task on the deploy scene.
        policy: The PFNN policy (:meth:`sim.task.Stage.pfnn`).
        tolerance_m: Goal tolerance [m] (default: the task's).
        base_state: The base state each tick, for a floating-base robot (required there).
        stand_up: First ticks that bring the robot to its start pose (a rig); the base state
            and the controller start after them.
    """

    def __init__(
        self,
        stage: Stage[Any, Any, Any],
        policy: Policy[Any],
        tolerance_m: float | None = None,
        base_state: BaseStateSource | None = None,
        stand_up: StandUp | None = None,
    ) -> None:
        self.stage = stage
        self.stand_up = stand_up
        given = {} if tolerance_m is None else {"tolerance_m": tolerance_m}
        self.settings = stage.task.rollout_config(**given).settings()
        tolerance_m = self.settings.tolerance_m
        self.free = free_joint(stage.model)
        if self.free >= 0 and base_state is None:
            raise ConfigError(
                "a floating-base robot's controller needs its base state each tick (IMU "
                "attitude and gyro, odometry position and velocity): a sim.deploy.BaseStateSource"
            )
        self.base_state = base_state
        self.model = stage.model
        self.data = mujoco.MjData(self.model)
        mujoco.mj_forward(self.model, self.data)
        self.policy = policy
        self._full = stage.needs_full(policy)
        self.tolerance_m = tolerance_m
        jnt = self.model.actuator_trnid[:, 0]
        self.qpos_adr = self.model.jnt_qposadr[jnt]
        self.dof_adr = self.model.jnt_dofadr[jnt]
        self.n = int(self.model.nu)
        self._started = False
        self._last: np.ndarray | None = None
        self.goal_stop = True
        """Whether the goal within tolerance ends the walk (off for a commanded walk)."""
        self.q_trace: list[np.ndarray] = []
        """The measured joints of every call (the state each step was judged on)."""

    def __call__(self, q_meas: np.ndarray, dq_meas: np.ndarray) -> np.ndarray | None:
        q = np.asarray(q_meas, dtype=float)
        dq = np.asarray(dq_meas, dtype=float)
        if q.shape != (self.n,) or dq.shape != (self.n,):
            raise ConfigError(
                f"measured state must be two ({self.n},) arrays, got {q.shape}, {dq.shape}"
            )
        if self.stand_up is not None and not self.stand_up.done:
            target = self.stand_up(q)
            if target is not None:
                return target
        self.data.qpos[self.qpos_adr] = q
        self.data.qvel[self.dof_adr] = dq
        self.q_trace.append(q.copy())
        if self.base_state is not None and self.free >= 0:
            self._set_base(self.base_state(q, dq))
            self.data.ctrl[:] = self._last if self._last is not None else q  # servo lead
            mujoco.mj_forward(self.model, self.data)  # velocities too (odometry features)
        else:
            mujoco.mj_kinematics(self.model, self.data)
        if not self._started:
            self.stage.begin(self.settings)
        obs = self.stage.observe(self.data, full=self._full)
        # inside the tolerance by the estimator's margin, at most half of it (a tolerance
        # given smaller than the task's must still be reachable)
        stop_m = self.tolerance_m - min(stop_margin(self.base_state), 0.5 * self.tolerance_m)
        if self.goal_stop and self.stage.judge(self.data, obs).error_m < stop_m:
            return None
        if not self._started:
            self.policy.reset(obs)
            self._started = True
        self._last = np.asarray(self.policy.act(obs), dtype=float)
        return self._last

    def _set_base(self, b: BaseState) -> None:
        adr = int(self.model.jnt_qposadr[self.free])
        dof = int(self.model.jnt_dofadr[self.free])
        self.data.qpos[adr : adr + 3] = b.position
        self.data.qpos[adr + 3 : adr + 7] = b.quat
        self.data.qvel[dof : dof + 3] = b.lin_vel
        self.data.qvel[dof + 3 : dof + 6] = b.gyro


def make_target_source(
    robot: str, goal: Sequence[float], model_path: Path | None, *, obstacles: int, seed: int
) -> PFNNTargetSource:
    """PFNN target source (a ``hardware.stream.TargetSource``) for ``robot`` reaching
    ``goal`` among ``obstacles`` seeded obstacles (the task's :meth:`~sim.task.Task.scene_for_goal`
    and :meth:`~sim.task.Task.deploy_source`)."""
    task = task_for(robot)
    goal_text = ",".join(repr(float(v)) for v in goal)  # repr: the floats back exactly
    scene = task.scene_for_goal(goal_text, obstacles, seed)
    return task.deploy_source(task.stage(scene), model_path)


def judge_trajectory(
    scene: Scene, q_rows: np.ndarray, base_rows: np.ndarray | None = None
) -> dict[str, Any]:
    """The task's judge on the measured joint angles ``q_rows`` (T, n) [rad] (every tick and,
    last, the state the controller stopped at) and, for a floating base, the base's estimated
    position and orientation ``base_rows`` (T, 7), through a kinematic copy of ``scene``:
    ``reached`` (final error within the task's tolerance), ``final_error_m``,
    ``min_clearance_m``, ``obstacle_contact_ticks``, ``success`` (the task's rule: reached,
    no obstacle contact, no fall) and, of the ticks judged a fall, ``fall_ticks``,
    ``first_fall_tick`` and ``fall_floor_geoms`` (robot geom name -> fall ticks it touched the
    floor in)."""
    task = task_for(scene.robot)
    cfg = task.rollout_config()
    stage = task.stage(scene)
    model = stage.model
    data = mujoco.MjData(model)
    adr = model.jnt_qposadr[model.actuator_trnid[:, 0]]
    free = np.flatnonzero(model.jnt_type == mujoco.mjtJoint.mjJNT_FREE)
    free_adr = int(model.jnt_qposadr[free[0]]) if len(free) else 0
    stage.begin(cfg.settings())
    contacts, falls, clearance, error = 0, 0, float("inf"), float("nan")
    classes = GeomClasses(model)
    first_fall: int | None = None
    on_floor: dict[str, int] = {}  # robot geoms on the floor in fall ticks, by name
    for k, q in enumerate(np.atleast_2d(q_rows)):
        data.qpos[adr] = q
        if base_rows is not None:
            data.qpos[free_adr : free_adr + 7] = base_rows[k]
        mujoco.mj_fwdPosition(model, data)  # kinematics and collision: no dynamics
        v = stage.judge(data, stage.observe(data))
        contacts += int(v.obstacle_contact)
        falls += int(v.fell)
        if v.fell:
            first_fall = k if first_fall is None else first_fall
            for name in set(robot_geoms_on_floor(model, data, classes)):
                on_floor[name] = on_floor.get(name, 0) + 1
        clearance = min(clearance, v.clearance_m)
        error = v.error_m
    reached = bool(error < cfg.tolerance_m)
    return {"reached": reached, "final_error_m": error, "tolerance_m": cfg.tolerance_m,
            "min_clearance_m": clearance, "obstacle_contact_ticks": contacts,
            "success": bool(stage.success(reached, contacts, falls)), "goal": list(scene.goal),
            "fall_ticks": falls, "first_fall_tick": first_fall, "fall_floor_geoms": on_floor,
            "obstacles": len(scene.obstacles), "scene_seed": scene.seed}


def robot_geoms_on_floor(model: Any, data: Any, classes: Any) -> list[str]:
    """Names of the robot geoms touching the floor now (what a fall tick shows);
    ``classes``: the model's ``sim.env.GeomClasses``."""
    names = []
    for i in range(data.ncon):
        c = data.contact[i]
        if c.dist > 0:
            continue
        for mine, other in ((c.geom1, c.geom2), (c.geom2, c.geom1)):
            if classes.is_robot[mine] and classes.is_floor[other]:
                names.append(model.geom(int(mine)).name or f"geom{int(mine)}")
    return names


class CommandedTargetSource:
    """A legged robot's PFNN target source steered by commands instead of to a goal.

    Each tick after the stand-up, the command source is polled at the tick's time (ticks times
    the control period: the stream holds that rate) through the silence watchdog, and the
    command goes to the stage's :class:`sim.legged.guide.CommandGuide`, so that the PFNN's
    future-trajectory input comes from it, as in ``play``; the goal never stops the walk. A
    silent source (a gamepad unplugged, a network feed lost) holds its last command until
    ``watchdog.timeout_s``, then stops the robot in place; the stream ends (None) when the
    timeline ends.

    Args:
        inner: The legged task's deploy source (:meth:`sim.task.Task.deploy_source`).
        commands: Where the commands come from (:class:`robopfnn.command.sources.CommandSource`).
        watchdog: Silence handling (:class:`robopfnn.command.watchdog.CommandWatchdog`).
        control_period_s: The stream's tick [s].
    """

    def __init__(self, inner: PFNNTargetSource, commands: Any, watchdog: Any,
                 control_period_s: float) -> None:  # fmt: skip
        stage: Any = inner.stage
        if not hasattr(stage, "command_guide"):
            raise ConfigError(f"the {stage.task.robot}'s task takes no velocity commands")
        self.inner = inner
        self.commands = commands
        self.watchdog = watchdog
        self.dt = float(control_period_s)
        self.guide = stage.command_guide(self.dt)
        stage.steer(self.guide)
        inner.goal_stop = False
        self.ticks = 0
        self.command_log: list[tuple[float, Any]] = []
        """``(t_s, command)`` at each change."""

    @property
    def base_state(self) -> Any:
        """The inner source's base state (where the IMU and a pose fusion are hooked in)."""
        return self.inner.base_state

    @base_state.setter
    def base_state(self, value: Any) -> None:
        self.inner.base_state = value

    def __call__(self, q_meas: np.ndarray, dq_meas: np.ndarray) -> np.ndarray | None:
        stand = self.inner.stand_up
        if stand is None or stand.done:
            t = self.ticks * self.dt
            if self.commands.finished(t):
                return None
            cmd = self.watchdog(t, self.commands.poll(t))
            if not self.command_log or self.command_log[-1][1] != cmd:
                self.command_log.append((t, cmd))
            self.guide.set_command(cmd)
            self.ticks += 1
        return self.inner(q_meas, dq_meas)
