"""A Pupper-style trot/walk for the quadruped that sends joint position targets only.

Structure of Stanford Pupper's controller (Stanford Robotics Club, StanfordQuadruped), on this
robot's servos and with feedback where Pupper runs open loop:

- a contact scheduler (:class:`sim.legged.gait.GaitClock`) says which feet are down;
- **stance** feet move against the commanded body velocity (and rotate against the yaw rate)
  in the trunk frame, and ease to the standing height;
- **swing** feet travel to a **Raibert point**: the neutral foot position plus ``alpha`` times
  the stance time times the velocity, rotated by ``beta`` times the stance time times the yaw
  rate, lifted on a smooth bump of ``swing_height_m``;
- the neutral feet are the ``home`` pose moved so that their centroid lies under the robot's
  centre of mass (it sits behind the trunk centre);
- in the **walk**, where three feet carry the robot, the trunk sways towards the centroid of
  the coming support triangle before each foot lifts (the job of Pupper's static-gait
  planner); the trot needs no sway, its diagonal pairs straddle the centre of mass;
- the feet are rotated against the trunk's measured roll and pitch (Pupper's IMU compensation,
  with the sign that levels the trunk in MuJoCo's frames: x forward, y left, z up);
- **feedback**: the measured base velocity (odometry) and heading (IMU) correct the velocity
  the feet are driven with, so the robot reaches the commanded speed and keeps the commanded
  heading (an open-loop trot falls 15-30 % short and drifts);
- analytic IK (:mod:`sim.legged.leg_ik`) turns foot positions into joint targets.

Velocity commands are limited to ``max_vx`` (less while turning) and ``max_yaw_rate`` and are
rate limited. The gait clock's phase is the PFNN's phase: 0 at the touchdown of ``fl``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from robopfnn.errors import ConfigError
from robopfnn.geometry import quat_to_rpy, rot_x, rot_y, rot_z, wrap_angle
from sim.legged.gait import ClockedExpert, GaitSpec, trot, walk
from sim.legged.leg_ik import QuadrupedKinematics, UnreachableError, leg_ik
from sim.robot import HOME_KEY


@dataclass(frozen=True)
class LeggedState:
    """What the expert measures each control step (a rig's servos, IMU and odometry).

    Attributes:
        q: Joint angles, ``(nu,)`` [rad], actuator order (12 on the quadruped).
        dq: Joint velocities, ``(nu,)`` [rad/s].
        quat: Base orientation in the world, ``(4,)`` (w, x, y, z) [-] (IMU attitude).
        gyro: Base angular velocity in the base frame, ``(3,)`` [rad/s] (IMU gyro).
        lin_vel: Base linear velocity in the world frame, ``(3,)`` [m/s] (odometry).
    """

    q: np.ndarray
    dq: np.ndarray
    quat: np.ndarray
    gyro: np.ndarray
    lin_vel: np.ndarray


class StateReader:
    """Reads the :class:`LeggedState` of a simulated floating-base robot (its free joint and
    actuators), with the addresses resolved once per compiled model.

    Raises:
        ConfigError: the base body has no free joint.
    """

    def __init__(self, model: mujoco.MjModel, base_body: str = "trunk") -> None:
        body = model.body(base_body)
        jnt = int(model.body_jntadr[body.id])
        if jnt < 0 or model.jnt_type[jnt] != mujoco.mjtJoint.mjJNT_FREE:
            raise ConfigError(f"body {base_body!r} has no free joint")
        qa, va = int(model.jnt_qposadr[jnt]), int(model.jnt_dofadr[jnt])
        act = model.actuator_trnid[:, 0]
        self._q = np.asarray(model.jnt_qposadr[act])
        self._dq = np.asarray(model.jnt_dofadr[act])
        self._quat = slice(qa + 3, qa + 7)
        self._gyro = slice(va + 3, va + 6)  # free joint: angular velocity in the body frame
        self._lin = slice(va, va + 3)  # free joint: linear velocity in the world frame

    def __call__(self, data: mujoco.MjData) -> LeggedState:
        qpos, qvel = data.qpos, data.qvel
        return LeggedState(
            q=qpos[self._q],
            dq=qvel[self._dq],
            quat=qpos[self._quat].copy(),
            gyro=qvel[self._gyro].copy(),
            lin_vel=qvel[self._lin].copy(),
        )


def measure(model: mujoco.MjModel, data: mujoco.MjData, base_body: str = "trunk") -> LeggedState:
    """The :class:`LeggedState` of a simulated floating-base robot now (:class:`StateReader`,
    resolved for this one call).

    Raises:
        ConfigError: the base body has no free joint.
    """
    return StateReader(model, base_body)(data)


def _bump(s: float) -> float:
    """Swing height profile in [0, 1] over swing progress ``s``: smoothstep up, then down."""
    u = 2.0 * s if s < 0.5 else 2.0 * (1.0 - s)
    u = min(max(u, 0.0), 1.0)
    return u * u * (3.0 - 2.0 * u)


@dataclass(frozen=True)
class QuadrupedExpertConfig:
    """Settings of :class:`QuadrupedExpert` (defaults measured on the shipped quadruped).

    Attributes:
        gait: ``"trot"`` or ``"walk"`` (the walk up to 0.1 m/s and 0.3 rad/s; at 0.1 m/s
            and 0.3 rad/s together it held 60 s from phase 0 but fell once at 11 s from
            phase pi: the walk-slow style slows to 0.06 m/s in its sharpest turn).
        swing_s: Swing time of one foot [s].
        overlap_s: All-feet-down time between swings [s].
        swing_height_m: Foot lift at mid swing [m].
        com_offset_m: Extra forward shift of the neutral feet beyond the centre of mass [m].
        stance_width_m: Extra lateral spread of the neutral feet, each side [m].
        raibert_alpha: Touchdown lead as a fraction of stance time x velocity [-].
        raibert_beta: Touchdown rotation as a fraction of stance time x yaw rate [-].
        height_tau_s: Time constant of the stance feet's return to the standing height [s].
        max_vx: Largest forward speed command [m/s].
        max_vx_back: Largest backward speed command [m/s].
        max_yaw_rate: Largest yaw rate command [rad/s].
        turn_slowdown: Forward limit becomes ``max_vx (1 - turn_slowdown |yaw| / max_yaw_rate)``.
        max_accel: Rate limit of the forward speed command [m/s^2].
        max_yaw_accel: Rate limit of the yaw rate command [rad/s^2].
        sway: Fraction of the way to the support triangle's centroid the trunk sways in the
            walk [-] (unused in the trot).
        tilt_gain: Gain of the roll/pitch compensation [-].
        max_tilt: Tilt beyond which compensation saturates [rad].
        vel_tau_s: Low-pass time constant of the measured velocity [s].
        vel_filter: How the measured velocity is smoothed for the speed feedback:
            ``"lowpass"`` (time constant ``vel_tau_s``) or ``"cycle"`` (mean over the last
            gait cycle, which holds no trace of the gait's own surge and sway); None: the
            cycle mean for the walk, the low-pass for the trot. The walk's trunk sways over
            each support triangle and surges once per foot; low-passed, that motion reached
            the feedback, which drove the stance feet against it, and from half the start
            phases a turning walk at 0.1 m/s fell within 10 s.
        vel_kp: Proportional feedback on the forward/lateral speed error [-].
        vel_ki: Integral feedback on the speed error [1/s].
        vel_i_max: Bound of the integral speed correction [m/s].
        heading_kp: Heading error to yaw rate correction [1/s].
        yaw_ki: Integral feedback on the yaw rate error [1/s].
        yaw_i_max: Bound of the integral yaw correction [rad/s].
    """

    gait: str = "trot"
    swing_s: float = 0.25
    overlap_s: float = 0.05
    swing_height_m: float = 0.03
    com_offset_m: float = 0.0
    stance_width_m: float = 0.0
    raibert_alpha: float = 0.5
    raibert_beta: float = 0.5
    height_tau_s: float = 0.1
    max_vx: float = 0.25
    max_vx_back: float = 0.1
    max_yaw_rate: float = 1.0
    turn_slowdown: float = 0.4
    max_accel: float = 0.5
    max_yaw_accel: float = 2.0
    sway: float = 0.8
    tilt_gain: float = 0.8
    max_tilt: float = 0.4
    vel_tau_s: float = 0.3
    vel_filter: str | None = None
    vel_kp: float = 0.3
    vel_ki: float = 1.0
    vel_i_max: float = 0.15
    heading_kp: float = 1.5
    yaw_ki: float = 1.0
    yaw_i_max: float = 0.6

    def gait_spec(self) -> GaitSpec:
        """The :class:`GaitSpec` these settings describe."""
        if self.gait == "trot":
            return trot(self.swing_s, self.overlap_s)
        if self.gait == "walk":
            return walk(self.swing_s, self.overlap_s)
        raise ConfigError(f"unknown gait {self.gait!r}; expected 'trot' or 'walk'")

    def velocity_filter(self) -> str:
        """The speed feedback's smoothing in use, ``"lowpass"`` or ``"cycle"``."""
        f = self.vel_filter or ("cycle" if self.gait == "walk" else "lowpass")
        if f not in ("lowpass", "cycle"):
            raise ConfigError(f"unknown vel_filter {f!r}; expected 'lowpass' or 'cycle'")
        return f


class QuadrupedExpert(ClockedExpert):
    """Closed-loop gait controller of the quadruped: measured state in, joint targets out.

    Args:
        model: The compiled quadruped (bare or in a scene) with a ``home`` keyframe.
        cfg: Settings.
        control_period_s: Time between :meth:`step` calls [s]; a whole multiple of the
            model's timestep.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        cfg: QuadrupedExpertConfig | None = None,
        control_period_s: float = 0.01,
    ) -> None:
        self.cfg = cfg or QuadrupedExpertConfig()
        self._start(model, self.cfg.gait_spec(), control_period_s)
        self._cycle_mean = self.cfg.velocity_filter() == "cycle"
        self._v_buf = np.zeros((max(1, round(self.clock.spec.period_s / self.dt)), 2))
        self.kin = QuadrupedKinematics(model)
        self.neutral: np.ndarray = self._neutral_feet(model)  # (4, 3) trunk frame
        # Shift of the trunk that centres the CoM over the three feet left when leg i swings.
        centre = self.neutral.mean(axis=0)
        self._sway_to: np.ndarray = -(self.neutral - centre) / 3.0  # (4, 3)
        self._sway_to[:, 2] = 0.0
        self.feet: np.ndarray = self.neutral.copy()
        self._reset_feedback()

    def _neutral_feet(self, model: mujoco.MjModel) -> np.ndarray:
        key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, HOME_KEY)
        if key < 0:
            raise ConfigError(f"model has no {HOME_KEY!r} keyframe")
        data = mujoco.MjData(model)
        mujoco.mj_resetDataKeyframe(model, data, key)
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        act = model.actuator_trnid[:, 0]
        feet = self.kin.fk(data.qpos[model.jnt_qposadr[act]])
        trunk = data.body("trunk")
        rot = trunk.xmat.reshape(3, 3)
        com = rot.T @ (data.subtree_com[trunk.id] - trunk.xpos)  # centre of mass, trunk frame
        feet[:, 0] += com[0] - feet[:, 0].mean() + self.cfg.com_offset_m
        feet[:, 1] += np.sign(feet[:, 1]) * self.cfg.stance_width_m
        return feet

    def _reset_feedback(self) -> None:
        self._heading: float | None = None  # commanded heading [rad], set at the first step
        self._v_meas = np.zeros(2)  # filtered (forward, lateral) speed in the heading frame
        self._v_count = 0  # velocities pushed into the cycle buffer
        self._v_int = np.zeros(2)
        self._yaw_int = 0.0
        self._eff = np.zeros(3)  # (vx, vy, yaw rate) the feet were driven with

    # -- commands and clock ---------------------------------------------------------------
    def command(self, vx: float, yaw_rate: float) -> None:
        """Set the velocity command: forward speed [m/s] and yaw rate [rad/s] (clipped)."""
        c = self.cfg
        yaw = float(np.clip(yaw_rate, -c.max_yaw_rate, c.max_yaw_rate))
        vmax = c.max_vx * (1.0 - c.turn_slowdown * abs(yaw) / c.max_yaw_rate)
        self._cmd = np.array([float(np.clip(vx, -c.max_vx_back, vmax)), yaw])


    @property
    def driven_velocity(self) -> np.ndarray:
        """Velocity the feet were last driven with after feedback, ``(3,)``: vx, vy [m/s],
        yaw rate [rad/s]."""
        return self._eff.copy()

    def reset(self, q_meas: np.ndarray, phase: float = 0.0) -> None:
        """Start walking from the measured joint angles ``q_meas`` ``(12,)`` [rad]."""
        self.feet = self.kin.fk(q_meas)
        self.clock.reset(phase)
        self._cmd_f = np.zeros(2)
        self._reset_feedback()

    # -- the control step ----------------------------------------------------------------
    def step(self, state: LeggedState) -> np.ndarray:
        """One control step: advance the clock, place the feet, return joint targets ``(12,)``."""
        c, dt = self.cfg, self.dt
        roll, pitch, yaw = quat_to_rpy(state.quat)
        step_lim = np.array([c.max_accel, c.max_yaw_accel]) * dt
        self._cmd_f += np.clip(self._cmd - self._cmd_f, -step_lim, step_lim)
        vx_cmd, wz_cmd = float(self._cmd_f[0]), float(self._cmd_f[1])

        # Feedback on measured velocity (heading frame) and heading.
        if self._heading is None:
            self._heading = yaw
        self._heading = wrap_angle(self._heading + wz_cmd * dt)
        v_h = rot_z(-yaw) @ np.asarray(state.lin_vel, dtype=float)
        self._filter_velocity(v_h[:2])
        err = np.array([vx_cmd, 0.0]) - self._v_meas
        self._v_int = np.clip(self._v_int + c.vel_ki * err * dt, -c.vel_i_max, c.vel_i_max)
        v_eff = np.array([vx_cmd, 0.0]) + c.vel_kp * err + self._v_int
        wz_meas = float((rot_y(pitch) @ rot_x(roll) @ np.asarray(state.gyro, dtype=float))[2])
        self._yaw_int = float(
            np.clip(self._yaw_int + c.yaw_ki * (wz_cmd - wz_meas) * dt, -c.yaw_i_max, c.yaw_i_max)
        )
        wz_eff = wz_cmd + c.heading_kp * wrap_angle(self._heading - yaw) + self._yaw_int
        self._eff = np.array([v_eff[0], v_eff[1], wz_eff])

        self.clock.advance(dt)
        self._place_feet(v_eff, wz_eff)

        feet = self.feet - self._sway()
        # Rotate the feet against the measured tilt so the trunk is pushed back to level.
        tilt = np.clip(np.array([roll, pitch]), -c.max_tilt, c.max_tilt) * c.tilt_gain
        feet = (rot_y(float(tilt[1])) @ rot_x(float(tilt[0])) @ feet.T).T
        return np.clip(self._ik(feet), self.lo, self.hi)

    def _filter_velocity(self, v: np.ndarray) -> None:
        """Update the measured (forward, lateral) speed from this step's ``v`` [m/s]."""
        if self._cycle_mean:
            n = len(self._v_buf)
            self._v_buf[self._v_count % n] = v
            self._v_count += 1
            self._v_meas = self._v_buf[: min(self._v_count, n)].mean(axis=0)
        else:
            a = self.dt / (self.cfg.vel_tau_s + self.dt)
            self._v_meas += a * (v - self._v_meas)

    def _sway(self) -> np.ndarray:
        """Trunk shift ``(3,)`` [m] now: a partition of unity of raised cosines, one per leg
        centred on the middle of its swing, blends the per-leg support centroids."""
        spec = self.clock.spec
        if spec.name != "walk" or self.cfg.sway == 0.0:
            return np.zeros(3)
        mid = spec.duty + 0.5 * (1.0 - spec.duty)  # swing middle, fraction since touchdown
        d = (self.clock.stance_progress() * spec.duty - mid + 0.5) % 1.0 - 0.5  # (4,)
        w = np.where(np.abs(d) < 0.25, np.cos(2.0 * math.pi * d) ** 2, 0.0)
        return self.cfg.sway * (w @ self._sway_to)

    def _place_feet(self, v: np.ndarray, wz: float) -> None:
        c, dt, spec = self.cfg, self.dt, self.clock.spec
        contacts = self.clock.contacts()
        swing = self.clock.swing_progress()
        vel = np.array([v[0], v[1], 0.0])
        turn = rot_z(-wz * dt)
        lead = c.raibert_alpha * spec.stance_s * vel
        twist = rot_z(c.raibert_beta * spec.stance_s * wz)
        for i in range(4):
            p = self.feet[i]
            z0 = self.neutral[i, 2]
            if contacts[i]:
                p = turn @ p - vel * dt
                p[2] += (z0 - p[2]) * dt / (c.height_tau_s + dt)
            else:
                s = float(swing[i])
                target = twist @ self.neutral[i] + lead
                time_left = max(spec.swing_s * (1.0 - s), dt)
                p = p + (target - p) * np.array([1.0, 1.0, 0.0]) * min(dt / time_left, 1.0)
                p[2] = z0 + c.swing_height_m * _bump(s)
            self.feet[i] = p

    def _ik(self, feet: np.ndarray) -> np.ndarray:
        q = np.empty(12)
        for i, leg in enumerate(self.kin.legs):
            try:
                q[3 * i : 3 * i + 3] = leg_ik(leg, feet[i])
            except UnreachableError:
                q[3 * i : 3 * i + 3] = self._reach(i, feet[i])
        return q

    def _reach(self, i: int, foot: np.ndarray) -> np.ndarray:
        """Joint angles for the reachable point nearest ``foot`` on the segment from its
        neutral position at the same height: an out-of-reach foot slides back towards neutral
        on the ground (pulling it towards the hip instead lifts a stance foot off the floor,
        and in a turning walk, where three feet carry the robot, that tips it over)."""
        leg = self.kin.legs[i]
        home = np.array([self.neutral[i, 0], self.neutral[i, 1], foot[2]])
        lo, hi = 0.0, 1.0  # fraction of the way from home to foot
        try:
            best = leg_ik(leg, home)
        except UnreachableError:
            return leg_ik(leg, self.neutral[i])
        for _ in range(12):
            mid = 0.5 * (lo + hi)
            try:
                best = leg_ik(leg, home + mid * (foot - home))
                lo = mid
            except UnreachableError:
                hi = mid
        return best
