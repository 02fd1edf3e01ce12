"""The simulation environment: physics at the model timestep, control at a whole multiple of it.

An :class:`Env` wraps one compiled scene (robot + floor + obstacles + goal site). Each
:meth:`Env.step` writes joint position targets to the position actuators and advances
``n_substeps`` physics steps, so one control step spans exactly ``control_period_s``. It returns
the *measured* state (joint angles and velocities as the simulator reports them), checks the
simulation for instability (NaN/inf, exploding joint speeds) and raises
:class:`robopfnn.errors.SimulationError` instead of handing back garbage.

Contacts are classified by what touches the robot: an obstacle geom (geom group
``OBSTACLE_GROUP``), the floor (any other geom of the world body) or the robot itself.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from robopfnn.errors import ConfigError, SimulationError
from sim.robot import OBSTACLE_GROUP


@dataclass(frozen=True)
class EnvConfig:
    """Environment settings.

    Attributes:
        control_period_s: Control period [s]; must be a whole multiple of the model timestep.
        max_joint_speed: Joint speed [rad/s or m/s] above which the simulation counts as
            exploded (a real servo arm never gets near it).
    """

    control_period_s: float = 0.04
    max_joint_speed: float = 100.0


@dataclass(frozen=True)
class ContactCounts:
    """Number of active contacts of the robot, by what it touches."""

    obstacle: int
    floor: int
    self_: int


@dataclass(frozen=True)
class State:
    """Measured state after a control step.

    Attributes:
        t: Simulation time [s].
        q: Joint positions of the actuated joints, ``(n,)`` [rad or m], actuator order.
        dq: Joint velocities, ``(n,)`` [rad/s or m/s].
    """

    t: float
    q: np.ndarray
    dq: np.ndarray


_BAD_STATE_WARNINGS = (
    (mujoco.mjtWarning.mjWARN_BADQPOS, "a non-finite position"),
    (mujoco.mjtWarning.mjWARN_BADQVEL, "a non-finite or huge velocity"),
    (mujoco.mjtWarning.mjWARN_BADQACC, "a non-finite or huge acceleration"),
)


def substeps_for(model: mujoco.MjModel, control_period_s: float) -> int:
    """Physics steps per control step; raises ``ConfigError`` unless it is a whole number."""
    dt = float(model.opt.timestep)
    if not control_period_s > 0:
        raise ConfigError(f"control period must be > 0 s, got {control_period_s}")
    ratio = control_period_s / dt
    n = round(ratio)
    if n < 1 or not math.isclose(ratio, n, rel_tol=0.0, abs_tol=1e-6):
        raise ConfigError(
            f"control period {control_period_s} s is not a whole multiple of the physics "
            f"timestep {dt} s (ratio {ratio:.6g})"
        )
    return n


class GeomClasses:
    """Which geoms are robot, obstacle and floor, derived from a compiled model.

    Robot geoms are the colliding geoms of every moving body (not the world, not welded to it
    like a fixed arm base, not mocap); obstacles are the world geoms in ``OBSTACLE_GROUP``; the
    floor is every other colliding world geom. A fixed base resting on the floor is thus no
    floor contact.
    """

    def __init__(self, model: mujoco.MjModel) -> None:
        colliding = (model.geom_contype != 0) | (model.geom_conaffinity != 0)
        world = model.geom_bodyid == 0
        mocap = model.body_mocapid[model.geom_bodyid] >= 0
        welded = model.body_weldid[model.geom_bodyid] == 0
        obstacle = world & (model.geom_group == OBSTACLE_GROUP)
        self.is_robot: np.ndarray = colliding & ~welded & ~mocap  # (ngeom,) bool
        self.is_obstacle: np.ndarray = obstacle
        self.is_floor: np.ndarray = colliding & world & ~obstacle
        self.robot: np.ndarray = np.flatnonzero(self.is_robot)
        self.obstacle: np.ndarray = np.flatnonzero(self.is_obstacle)
        self.floor: np.ndarray = np.flatnonzero(self.is_floor)


def count_contacts(data: mujoco.MjData, classes: GeomClasses) -> ContactCounts:
    """Classify the active contacts in ``data`` (after ``mj_forward`` or a step)."""
    n_obs = n_floor = n_self = 0
    for i in range(data.ncon):
        c = data.contact[i]
        if c.dist > 0:  # inside the margin but not touching
            continue
        g1, g2 = int(c.geom1), int(c.geom2)
        r1, r2 = classes.is_robot[g1], classes.is_robot[g2]
        if r1 and r2:
            n_self += 1
        elif r1 or r2:
            other = g2 if r1 else g1
            if classes.is_obstacle[other]:
                n_obs += 1
            elif classes.is_floor[other]:
                n_floor += 1
    return ContactCounts(n_obs, n_floor, n_self)


class Env:
    """A robot scene stepped at a fixed control period.

    Args:
        model: Compiled scene; every actuator must be a position actuator on one joint.
        config: Control period and stability limit.
    """

    def __init__(self, model: mujoco.MjModel, config: EnvConfig | None = None) -> None:
        self.model = model
        self.config = config or EnvConfig()
        self.data = mujoco.MjData(model)
        self.n_substeps = substeps_for(model, self.config.control_period_s)
        self.classes = GeomClasses(model)
        if model.nu == 0:
            raise ConfigError("the model has no actuators")
        if np.any(model.actuator_trntype != mujoco.mjtTrn.mjTRN_JOINT):
            raise ConfigError("every actuator must drive a joint")
        jnt = model.actuator_trnid[:, 0]
        self.joint_ids: np.ndarray = jnt.copy()
        self.qpos_adr: np.ndarray = model.jnt_qposadr[jnt].copy()
        self.dof_adr: np.ndarray = model.jnt_dofadr[jnt].copy()
        self.joint_names: tuple[str, ...] = tuple(
            mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, int(j)) or f"joint{j}" for j in jnt
        )
        self.ctrl_lo: np.ndarray = model.actuator_ctrlrange[:, 0].copy()
        self.ctrl_hi: np.ndarray = model.actuator_ctrlrange[:, 1].copy()
        self.ctrl_limited: np.ndarray = model.actuator_ctrllimited.astype(bool).copy()
        # one clip does both: unlimited actuators get an infinite range
        self._clip_lo = np.where(self.ctrl_limited, self.ctrl_lo, -np.inf)
        self._clip_hi = np.where(self.ctrl_limited, self.ctrl_hi, np.inf)
        self._bad_warnings = np.array([w for w, _ in _BAD_STATE_WARNINGS], dtype=int)

    @property
    def control_period_s(self) -> float:
        return self.config.control_period_s

    @property
    def n(self) -> int:
        """Number of actuated joints."""
        return int(self.model.nu)

    def home_q(self) -> np.ndarray:
        """Actuated joint angles of the ``home`` keyframe (or the model's ``qpos0``), ``(n,)``."""
        key = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_KEY, "home")
        qpos = self.model.key_qpos[key] if key >= 0 else self.model.qpos0
        return np.array(qpos[self.qpos_adr], dtype=float)

    def reset(self, q: np.ndarray | None = None) -> State:
        """Put the robot at rest at ``q`` (default: home) with targets equal to ``q``."""
        mujoco.mj_resetData(self.model, self.data)
        q0 = self.home_q() if q is None else np.asarray(q, dtype=float)
        if q0.shape != (self.n,):
            raise ConfigError(f"start pose has shape {q0.shape}, expected ({self.n},)")
        self.data.qpos[self.qpos_adr] = q0
        self.data.ctrl[:] = self._clip(q0)
        mujoco.mj_forward(self.model, self.data)
        return self.state()

    def _clip(self, q_target: np.ndarray) -> np.ndarray:
        return np.asarray(np.clip(q_target, self._clip_lo, self._clip_hi))

    def state(self) -> State:
        """Measured joint state now."""
        return State(
            t=float(self.data.time),
            q=self.data.qpos[self.qpos_adr],
            dq=self.data.qvel[self.dof_adr],
        )

    def step(self, q_target: np.ndarray) -> State:
        """Apply joint position targets for one control period and return the measured state.

        Args:
            q_target: ``(n,)`` targets in actuator order; clipped to the actuators' ctrlrange.

        Raises:
            SimulationError: the targets are not finite, or the simulation went unstable.
        """
        q_target = np.asarray(q_target, dtype=float)
        if q_target.shape != (self.n,):
            raise SimulationError(
                f"joint targets have shape {q_target.shape}, expected ({self.n},)"
            )
        if not np.isfinite(q_target).all():
            raise SimulationError(f"joint targets hold NaN or inf: {q_target}")
        self.data.ctrl[:] = self._clip(q_target)
        mujoco.mj_step(self.model, self.data, self.n_substeps)
        self._check_stable()
        return self.state()

    def _check_stable(self) -> None:
        d = self.data
        vmax = float(np.abs(d.qvel).max()) if d.qvel.size else 0.0
        # a non-finite entry makes the sum non-finite: one reduction per step on the way
        if not (math.isfinite(float(d.qpos.sum())) and math.isfinite(vmax)):
            if not (np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))):
                raise SimulationError(f"simulation became non-finite at t = {d.time:.3f} s")
        if vmax > self.config.max_joint_speed:
            raise SimulationError(
                f"simulation exploded at t = {d.time:.3f} s: joint speed {vmax:.1f} exceeds "
                f"{self.config.max_joint_speed}"
            )
        if d.warning.number[self._bad_warnings].any():
            for w, what in _BAD_STATE_WARNINGS:
                if d.warning[w].number > 0:
                    # MuJoCo resets the state itself on these, so a finite state is no proof
                    raise SimulationError(f"simulation became unstable (MuJoCo reported {what})")

    def contacts(self) -> ContactCounts:
        """Classified contacts of the robot in the current state."""
        return count_contacts(self.data, self.classes)
