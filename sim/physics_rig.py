"""A MuJoCo plant for the mock servo rig: hardware-in-the-loop runs against simulated physics.

:class:`PhysicsPlant` implements :class:`hardware.mock_rig.plant.Plant` on one compiled scene
(the robot, the floor and the scene's obstacles), so ``robopfnn mock-rig --physics`` answers a
real Dynamixel client with the present values of a simulated robot that its goal positions
drive. Each actuator is the scene's own position actuator, re-parametrised per command the way
the servo's registers say:

- stiffness ``kp = kp_mjcf * gain_scale`` (Position P Gain over its factory value: the MJCF
  gains stand for servos at factory settings, which is what ``robopfnn rollout`` simulates);
  the damping term keeps its MJCF value;
- torque off: gain and bias 0, the joint is limp (gravity, joint damping and friction only);
- actuator torque clipped to the command's torque limit (Current Limit / PWM Limit);
- the reference clipped to the actuator's ctrlrange, as :class:`sim.env.Env` clips targets.

With every servo at factory settings and the profile not limiting, the plant is the very
physics of ``robopfnn rollout``: same model, timestep, gains and force limits. Time advances in
whole physics steps; a remainder below one step carries over to the next call.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable

import mujoco
import numpy as np

from hardware.mock_rig.plant import PlantCommand, PlantState
from hardware.opencr import ImuReading
from hardware.pose_source import PoseSample, send_pose
from robopfnn.errors import ConfigError, SimulationError
from robopfnn.geometry import quat_to_rpy
from sim.legged.scenes import LeggedScene, compile_legged_scene
from sim.robot import actuated_joint_names, home_key_id, load_model
from sim.scene import Scene, compile_scene

log = logging.getLogger(__name__)


class PhysicsPlant:
    """The robot of a compiled scene, driven through its position actuators.

    Args:
        model: Compiled scene; every actuator a position actuator on one joint. The plant
            changes its actuator parameters, so give it a model of its own.
        q0: Start joint angles in actuator order [rad] (default: the model's ``qpos0``).
        max_joint_speed: Joint speed beyond which the simulation counts as exploded [rad/s].

    Raises:
        ConfigError: an actuator is not a position actuator on a joint, or ``q0`` is the wrong
            shape.
    """

    def __init__(self, model: mujoco.MjModel, q0: np.ndarray | None = None,
                 max_joint_speed: float = 100.0) -> None:
        if model.nu == 0 or np.any(model.actuator_trntype != mujoco.mjtTrn.mjTRN_JOINT):
            raise ConfigError("a physics plant needs position actuators, each on one joint")
        kp = model.actuator_gainprm[:, 0].copy()
        if not np.allclose(model.actuator_biasprm[:, 1], -kp):
            raise ConfigError("a physics plant needs position actuators (bias = -kp * q)")
        self.model = model
        self.data = mujoco.MjData(model)
        self.max_joint_speed = max_joint_speed
        jnt = model.actuator_trnid[:, 0]
        self.qpos_adr = model.jnt_qposadr[jnt].copy()
        self.dof_adr = model.jnt_dofadr[jnt].copy()
        self._names = actuated_joint_names(model)
        self.kp0 = kp  # (nu,) MJCF stiffness [N m/rad]
        self.kv0 = -model.actuator_biasprm[:, 2].copy()  # (nu,) MJCF damping [N m s/rad]
        self.force0 = model.actuator_forcerange.copy()  # (nu, 2) [N m]
        self.limited0 = model.actuator_forcelimited.astype(bool).copy()
        self.ctrl_lo = model.actuator_ctrlrange[:, 0].copy()
        self.ctrl_hi = model.actuator_ctrlrange[:, 1].copy()
        self.ctrl_limited = model.actuator_ctrllimited.astype(bool).copy()
        model.actuator_forcelimited[:] = 1
        free = np.flatnonzero(model.jnt_type == mujoco.mjtJoint.mjJNT_FREE)
        self._free = int(free[0]) if len(free) else -1
        self._carry = 0.0  # simulated time owed below one physics step [s]
        self._held = False  # some servo holds torque
        self.release_pose: tuple[np.ndarray, np.ndarray] | None = None
        """The free base's pose when the servos last all let go (:meth:`command`), or None."""
        mujoco.mj_resetData(model, self.data)
        if q0 is not None:
            q = np.asarray(q0, dtype=float)
            if q.shape != (model.nu,):
                raise ConfigError(f"start pose has shape {q.shape}, expected ({model.nu},)")
            self.data.qpos[self.qpos_adr] = q
        self.data.ctrl[:] = self._clip(self.data.qpos[self.qpos_adr])
        self.command(PlantCommand(self.data.ctrl.copy(), np.zeros(model.nu, bool),
                                  np.ones(model.nu), np.abs(self.force0).max(axis=1)))
        mujoco.mj_forward(model, self.data)

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Actuated joints, in actuator order."""
        return self._names

    def _clip(self, q: np.ndarray) -> np.ndarray:
        return np.where(self.ctrl_limited, np.clip(q, self.ctrl_lo, self.ctrl_hi), q)

    def command(self, command: PlantCommand) -> None:
        """Set references, stiffness, limpness and torque limits (see the module docstring)."""
        on = np.asarray(command.torque_on, bool)
        if self._held and not on.any() and self._free >= 0:
            # the pose the robot was held in: it slumps from here (the end of a deploy)
            self.release_pose = self.base_pose()
        self._held = bool(on.any())
        kp = np.where(on, self.kp0 * np.asarray(command.gain_scale, float), 0.0)
        m = self.model
        m.actuator_gainprm[:, 0] = kp
        m.actuator_biasprm[:, 1] = -kp
        m.actuator_biasprm[:, 2] = np.where(on, -self.kv0, 0.0)
        limit = np.asarray(command.torque_limit_nm, float)
        base = np.where(self.limited0[:, None], self.force0, np.array([-np.inf, np.inf]))
        m.actuator_forcerange[:, 0] = np.maximum(base[:, 0], -limit)
        m.actuator_forcerange[:, 1] = np.minimum(base[:, 1], limit)
        self.data.ctrl[:] = self._clip(np.asarray(command.position_rad, float))

    def advance(self, dt: float) -> None:
        """Step the physics by ``dt`` [s] (whole timesteps; the rest carries over).

        Raises:
            SimulationError: the simulation became non-finite or exploded.
        """
        ts = float(self.model.opt.timestep)
        self._carry += dt
        steps = math.floor(self._carry / ts + 1e-9)
        self._carry -= steps * ts
        for _ in range(steps):
            mujoco.mj_step(self.model, self.data)
        d = self.data
        if not (np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))):
            raise SimulationError(f"physics rig: simulation became non-finite at "
                                  f"t = {d.time:.3f} s")
        vmax = float(np.abs(d.qvel).max()) if d.qvel.size else 0.0
        if vmax > self.max_joint_speed:
            raise SimulationError(f"physics rig: simulation exploded at t = {d.time:.3f} s "
                                  f"(joint speed {vmax:.1f})")

    def state(self) -> PlantState:
        """Actuated joints now: angle [rad], velocity [rad/s], actuator torque [N m]."""
        d = self.data
        return PlantState(d.qpos[self.qpos_adr].copy(), d.qvel[self.dof_adr].copy(),
                          d.actuator_force.copy())

    @property
    def time_s(self) -> float:
        """Simulated time [s]."""
        return float(self.data.time)

    @property
    def floating(self) -> bool:
        """Whether the robot has a free base (a legged robot: it carries an IMU board)."""
        return self._free >= 0

    def imu(self) -> ImuReading:
        """What an IMU fixed to the base body, its axes the body's, reads now: gyro (the free
        joint's angular velocity, body frame) [rad/s], specific force (acceleration minus
        gravity, body frame, at the body origin) [m/s^2], and z-y-x Euler angles of the
        body in the world [rad]; a level reading at rest for a fixed-base robot.
        """
        if self._free < 0:
            return ImuReading(np.zeros(3), np.array([0.0, 0.0, 9.80665]), np.zeros(3))
        m, d = self.model, self.data
        adr, dof = int(m.jnt_qposadr[self._free]), int(m.jnt_dofadr[self._free])
        body = int(m.jnt_bodyid[self._free])
        mujoco.mj_rnePostConstraint(m, d)
        acc = np.zeros(6)  # (rot, lin): cacc holds the gravity's reaction (accelerometer)
        mujoco.mj_objectAcceleration(m, d, mujoco.mjtObj.mjOBJ_BODY, body, acc, 1)
        return ImuReading(d.qvel[dof + 3 : dof + 6].copy(), acc[3:].copy(),
                          np.array(quat_to_rpy(d.qpos[adr + 3 : adr + 7])))

    def base_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """The free base's position ``(3,)`` [m] and (w, x, y, z) orientation ``(4,)``
        (the truth that odometry estimates)."""
        if self._free < 0:
            raise ConfigError("the plant's robot has no free base")
        adr = int(self.model.jnt_qposadr[self._free])
        q = self.data.qpos
        return q[adr : adr + 3].copy(), q[adr + 3 : adr + 7].copy()


def physics_plant(scene: Scene) -> PhysicsPlant:
    """The plant of ``scene``: its robot and obstacles, at its start pose (a legged robot's
    base at the scene's start on the floor, as ``robopfnn rollout`` compiles it)."""
    if isinstance(scene, LeggedScene):
        model = compile_legged_scene(scene)
    else:
        model = compile_scene(scene)
    return PhysicsPlant(model, np.asarray(scene.q_start, dtype=float))


def bare_scene(robot: str) -> Scene:
    """``robot`` alone on the floor at its ``home`` keyframe, no obstacles (goal marker at the
    origin), for runs that need no scene (a trajectory)."""
    model = load_model(robot)
    key = home_key_id(model)
    jnt = model.actuator_trnid[:, 0]
    q = model.key_qpos[key][model.jnt_qposadr[jnt]]
    return Scene(robot, (), (0.0, 0.0, 0.0), tuple(float(v) for v in q))


class PoseBroadcaster:
    """An absolute pose source for a physics rig: the simulated base's true pose, sampled at
    ``rate_hz``, with Gaussian noise (``noise_m`` [m] on x and y, ``noise_m`` [rad] on yaw),
    stamped with its capture time (Unix time) and sent ``delay_s`` later as a pose datagram
    (:mod:`hardware.pose_source`) to ``address``, as motion capture would.

    Args:
        read_pose: The truth now: base position ``(3,)`` [m] and (w, x, y, z) quaternion.
        address: ``(host, port)`` to send to.
        rate_hz: Samples per second.
        noise_m: Standard deviation of the position noise [m] (and of the yaw's [rad]).
        delay_s: Latency from capture to sending [s].
        seed: Seed of the noise.
    """

    def __init__(self, read_pose: Callable[[], tuple[np.ndarray, np.ndarray]],
                 address: tuple[str, int], rate_hz: float = 10.0, noise_m: float = 0.01,
                 delay_s: float = 0.05, seed: int = 0) -> None:  # fmt: skip
        import socket

        self.read_pose, self.address = read_pose, address
        self.period_s, self.noise_m, self.delay_s = 1.0 / rate_hz, noise_m, delay_s
        self.rng = np.random.default_rng(seed)
        self.sent = 0
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="pose-broadcast", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def sample(self, t: float) -> PoseSample:
        """The truth now, with noise, stamped ``t`` [s]."""
        position, quat = self.read_pose()
        n = self.rng.normal(0.0, self.noise_m, 3)
        yaw = quat_to_rpy(quat)[2]
        return PoseSample(t, float(position[0] + n[0]), float(position[1] + n[1]),
                          float(yaw + n[2]), float(position[2]))  # fmt: skip

    def _run(self) -> None:
        pending: list[tuple[float, PoseSample]] = []
        next_t = time.time()
        while not self._stop.is_set():
            now = time.time()
            if now >= next_t:
                pending.append((now + self.delay_s, self.sample(now)))
                next_t += self.period_s
            while pending and pending[0][0] <= now:
                try:
                    send_pose(self._sock, self.address, pending.pop(0)[1])
                    self.sent += 1
                except OSError as exc:  # nobody listening yet: a datagram is lost, as on a LAN
                    log.debug("pose datagram not sent: %s", exc)
            wake = min([next_t, *(p[0] for p in pending)])
            self._stop.wait(max(0.0, min(wake - time.time(), self.period_s)))

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=1.0)
        self._sock.close()
