"""An OP3-style walk for the biped that sends joint position targets only.

The structure of the ROBOTIS OP3 walking module (ROBOTIS-GIT/ROBOTIS-OP3,
``op3_walking_module``), whose leg is within 3 % of ours, with feedback added where OP3 runs
open loop:

- a **gait clock** (:class:`sim.legged.gait.GaitClock`) with period ``period_s`` and a
  double-support fraction ``dsp_ratio`` of the cycle; its phase is the PFNN's phase: 0 at the
  left foot's touchdown, pi at the right's;
- **stance** feet move against the commanded velocity and yaw rate in the torso frame;
  **swing** feet travel on raised-cosine profiles to a touchdown point ahead of the hip by half
  the stance travel (a symmetric stance, as OP3's sinusoids give), lifted by ``foot_lift_m``
  on a profile with zero vertical speed at lift-off and touchdown;
- the **torso sways** sideways over the support foot (``sway_y_m``, the amplitude a linear
  inverted pendulum of this height needs for this step width and period) and rises by
  ``sway_z_m`` in single support, both by moving the feet the other way (OP3's
  ``swing_right_left`` and ``swing_top_down``);
- **hip-roll compensation**: the support leg's hip roll gets ``hip_roll_comp`` extra during
  single support against the sag of its servo under the body's weight (OP3's
  ``pelvis_offset``);
- **gyro feedback** (OP3's balance gains): the torso's roll rate moves the hip and ankle roll
  targets, its pitch rate the knee and ankle pitch targets, of both legs;
- **foot placement** from the capture point (Pratt et al. 2006): the swing foot's touchdown
  point moves by the gap between the measured and the planned torso velocity divided by the
  pendulum's natural frequency, so a push is caught by the next step;
- **speed and heading feedback**: the measured speed (odometry) and heading (IMU) correct the
  velocity the feet are driven with, as in :mod:`sim.legged.quadruped_expert`;
- analytic IK (:mod:`sim.legged.biped_ik`) turns the feet into joint targets; arms and head
  hold their ``home`` angles.

Commands are clipped to ``max_vx`` / ``max_vx_back`` and ``max_yaw_rate`` and rate limited;
the driven speed and yaw rate (command plus feedback) keep the planned step under
``max_step_m`` and the turn per step under ``max_turn_step``. Measured on flat ground
(bench/bench_biped_expert.py, docs/benchmarks.md): 60 s without a fall at 0.04-0.12 m/s and
at +-0.3 rad/s, speed within 0.5 % of the command.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from robopfnn.errors import ConfigError
from robopfnn.geometry import quat_to_rpy, rot_z, wrap_angle
from sim.legged.biped_ik import BipedKinematics, biped_leg_ik
from sim.legged.gait import ClockedExpert, GaitSpec
from sim.legged.leg_ik import UnreachableError
from sim.legged.quadruped_expert import LeggedState
from sim.robot import HOME_KEY

GRAVITY = 9.81
"""[m/s^2]"""

_HIP_ROLL, _KNEE, _ANKLE_PITCH, _ANKLE_ROLL = 1, 3, 4, 5  # indices in LEG_JOINTS


def biped_walk(period_s: float = 0.6, dsp_ratio: float = 0.2) -> GaitSpec:
    """The biped's walk: left touchdown at 0, right at half the cycle; both feet are down for
    ``dsp_ratio`` of the cycle in all (half after each touchdown)."""
    if not 0.0 < dsp_ratio < 1.0:
        raise ConfigError(f"biped walk: dsp_ratio must be in (0, 1), got {dsp_ratio}")
    return GaitSpec("biped_walk", period_s, 0.5 + 0.5 * dsp_ratio, (0.0, 0.5))


def _ease(s: float) -> float:
    """Raised cosine from 0 to 1 over ``s`` in [0, 1] (zero slope at both ends)."""
    s = min(max(s, 0.0), 1.0)
    return 0.5 - 0.5 * math.cos(math.pi * s)


@dataclass(frozen=True)
class BipedExpertConfig:
    """Settings of :class:`BipedExpert` (defaults measured on the shipped biped).

    Attributes:
        period_s: Gait cycle (two steps) [s].
        dsp_ratio: Fraction of the cycle with both feet down [-].
        foot_lift_m: Swing foot lift at mid swing [m].
        sway_y_m: Lateral torso sway amplitude [m].
        sway_z_m: Torso rise in the middle of single support [m].
        sway_lag: Lag of the lateral sway behind the support phase, fraction of a cycle [-].
        hip_roll_comp: Extra support-leg hip roll in single support [rad].
        stance_width_m: Extra lateral spread of the neutral feet, each side [m].
        com_offset_m: Forward shift of the neutral feet beyond the centre of mass [m].
        max_vx: Largest forward speed command [m/s].
        max_step_m: Longest planned step (distance between the feet along the heading) [m];
            bounds the driven speed, command plus speed feedback, to ``2 max_step_m /
            period_s``. The feet land about 15 % short of the plan, which the speed feedback
            makes up, so 0.05 gives real steps up to about 4.2 cm.
        max_vx_back: Largest backward speed command [m/s].
        max_yaw_rate: Largest yaw rate command [rad/s].
        max_turn_step: Largest planned heading change per step [rad]; bounds the driven yaw
            rate, command plus heading feedback, to ``2 max_turn_step / period_s``. The feet
            turn the torso less than planned (75-80 % open loop at 0.3 rad/s); the heading
            feedback makes that up to the 0.3 rad/s command limit, not at 0.4 rad/s.
        max_accel: Rate limit of the forward speed command [m/s^2].
        max_yaw_accel: Rate limit of the yaw rate command [rad/s^2].
        gyro_hip_roll: Hip roll target shift per torso roll rate [s].
        gyro_ankle_roll: Ankle roll target shift per torso roll rate [s].
        gyro_knee: Knee target shift per torso pitch rate [s].
        gyro_ankle_pitch: Ankle pitch target shift per torso pitch rate [s].
        cp_gain_x: Fraction of the forward capture-point error the swing foot corrects [-].
        cp_gain_y: Fraction of the lateral capture-point error the swing foot corrects [-].
        cp_max_m: Bound of the capture-point correction of a touchdown point [m].
        cp_tau_s: Low-pass time constant of the velocity the capture point uses [s].
        vel_tau_s: Low-pass time constant of the measured speed for speed feedback [s].
        vel_ki: Integral feedback on the forward speed error [1/s].
        vel_i_max: Bound of the integral speed correction [m/s].
        heading_kp: Heading error to yaw rate correction [1/s].
        heading_ki: Integral of the heading error to yaw rate correction [1/s^2].
        yaw_i_max: Bound of the integral yaw rate correction [rad/s].
        walk_in_s: Time over which sway and lift ramp up after :meth:`BipedExpert.reset` [s].
    """

    period_s: float = 0.6
    dsp_ratio: float = 0.2
    foot_lift_m: float = 0.03
    sway_y_m: float = 0.015
    sway_z_m: float = 0.005
    sway_lag: float = 0.0
    hip_roll_comp: float = 0.05
    stance_width_m: float = 0.0
    com_offset_m: float = 0.0
    max_vx: float = 0.12
    max_step_m: float = 0.05
    max_vx_back: float = 0.05
    max_yaw_rate: float = 0.3
    max_turn_step: float = 0.2
    max_accel: float = 0.2
    max_yaw_accel: float = 1.0
    gyro_hip_roll: float = 0.05
    gyro_ankle_roll: float = 0.05
    gyro_knee: float = 0.02
    gyro_ankle_pitch: float = 0.02
    cp_gain_x: float = 1.0
    cp_gain_y: float = 1.5
    cp_max_m: float = 0.04
    cp_tau_s: float = 0.05
    vel_tau_s: float = 0.6
    vel_ki: float = 1.0
    vel_i_max: float = 0.04
    heading_kp: float = 1.5
    heading_ki: float = 1.0
    yaw_i_max: float = 0.4
    walk_in_s: float = 0.6

    def gait_spec(self) -> GaitSpec:
        """The :class:`GaitSpec` these settings describe."""
        return biped_walk(self.period_s, self.dsp_ratio)

    @property
    def max_driven_vx(self) -> float:
        """Forward speed of the longest planned step [m/s] (a step lasts half a cycle)."""
        return self.max_step_m / (0.5 * self.period_s)

    @property
    def max_driven_yaw_rate(self) -> float:
        """Yaw rate of the largest planned turn per step [rad/s]."""
        return self.max_turn_step / (0.5 * self.period_s)


class BipedExpert(ClockedExpert):
    """Closed-loop walking controller of the biped: measured state in, joint targets out.

    Args:
        model: The compiled biped (bare or in a scene) with a ``home`` keyframe.
        cfg: Settings.
        control_period_s: Time between :meth:`step` calls [s]; a whole multiple of the
            model's timestep (OP3 runs at 8 ms).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        cfg: BipedExpertConfig | None = None,
        control_period_s: float = 0.008,
    ) -> None:
        self.cfg = cfg or BipedExpertConfig()
        self._start(model, self.cfg.gait_spec(), control_period_s)
        self.kin = BipedKinematics(model)
        self.home_q, self.neutral, com_height = self._home(model)
        self.omega = math.sqrt(GRAVITY / com_height)  # LIPM natural frequency [1/s]
        self.feet: np.ndarray = self.neutral.copy()  # (2, 3) torso frame, before sway
        self.yaw: np.ndarray = np.zeros(2)  # foot yaw in the torso frame [rad]
        self._lift = np.zeros((2, 3))  # foot position at lift-off
        self._lift_yaw = np.zeros(2)
        self._swinging = np.zeros(2, dtype=bool)
        self._t = 0.0
        self._reset_feedback()

    def _home(self, model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray, float]:
        key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, HOME_KEY)
        if key < 0:
            raise ConfigError(f"model has no {HOME_KEY!r} keyframe")
        data = mujoco.MjData(model)
        mujoco.mj_resetDataKeyframe(model, data, key)
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        act = model.actuator_trnid[:, 0]
        q = data.qpos[model.jnt_qposadr[act]].copy()
        feet, _ = self.kin.fk(q)
        torso = data.body("torso")
        rot = torso.xmat.reshape(3, 3)
        com = rot.T @ (data.subtree_com[torso.id] - torso.xpos)  # centre of mass, torso frame
        feet[:, 0] += com[0] - feet[:, 0].mean() + self.cfg.com_offset_m
        feet[:, 1] += np.sign(feet[:, 1]) * self.cfg.stance_width_m
        return q, feet, float(com[2] - feet[:, 2].mean())

    def _reset_feedback(self) -> None:
        self._heading: float | None = None  # commanded heading [rad], set at the first step
        self._v_slow = np.zeros(2)  # filtered (forward, lateral) speed, heading frame
        self._v_fast = np.zeros(2)
        self._v_int = 0.0
        self._yaw_int = 0.0
        self._eff = np.zeros(2)  # (vx, yaw rate) the feet were driven with
        self._cp = np.zeros(2)  # capture-point correction of touchdown points [m]

    # -- commands and clock ---------------------------------------------------------------
    def command(self, vx: float, yaw_rate: float) -> None:
        """Set the walking command: forward speed [m/s] and yaw rate [rad/s] (clipped)."""
        c = self.cfg
        self._cmd = np.array([float(np.clip(vx, -c.max_vx_back, c.max_vx)),
                              float(np.clip(yaw_rate, -c.max_yaw_rate, c.max_yaw_rate))])


    @property
    def driven_velocity(self) -> np.ndarray:
        """Forward speed [m/s] and yaw rate [rad/s] the feet were last driven with, ``(2,)``."""
        return self._eff.copy()

    def reset(self, q_meas: np.ndarray, phase: float | None = None) -> None:
        """Start walking from the measured joint angles ``q_meas`` ``(nu,)`` [rad].

        Args:
            q_meas: Measured joint angles, actuator order.
            phase: Start phase [rad]; default the middle of the double support after the left
                touchdown, where the sway crosses zero.
        """
        feet, rots = self.kin.fk(q_meas)
        self.feet = feet
        self.yaw = np.arctan2(rots[:, 1, 0], rots[:, 0, 0])
        start = math.pi * 0.5 * self.cfg.dsp_ratio if phase is None else phase
        self.clock.reset(start)
        self._swinging = ~self.clock.contacts()
        self._lift = self.feet.copy()
        self._lift_yaw = self.yaw.copy()
        self._cmd_f = np.zeros(2)
        self._t = 0.0
        self._reset_feedback()

    # -- the control step ----------------------------------------------------------------
    def step(self, state: LeggedState) -> np.ndarray:
        """One control step: advance the clock, place the feet, return joint targets ``(nu,)``."""
        c, dt = self.cfg, self.dt
        yaw = quat_to_rpy(state.quat)[2]
        lim = np.array([c.max_accel, c.max_yaw_accel]) * dt
        self._cmd_f += np.clip(self._cmd - self._cmd_f, -lim, lim)
        vx_cmd, wz_cmd = float(self._cmd_f[0]), float(self._cmd_f[1])
        self._t += dt
        ramp = min(1.0, self._t / c.walk_in_s) if c.walk_in_s > 0 else 1.0

        # Measured velocity in the heading frame, slow (speed feedback) and fast (capture point).
        if self._heading is None:
            self._heading = yaw
        self._heading = wrap_angle(self._heading + wz_cmd * dt)
        v = rot_z(-yaw) @ np.asarray(state.lin_vel, dtype=float)
        self._v_slow += dt / (c.vel_tau_s + dt) * (v[:2] - self._v_slow)
        self._v_fast += dt / (c.cp_tau_s + dt) * (v[:2] - self._v_fast)
        self._v_int = float(np.clip(self._v_int + c.vel_ki * (vx_cmd - self._v_slow[0]) * dt,
                                    -c.vel_i_max, c.vel_i_max))
        vx_eff = float(np.clip(vx_cmd + self._v_int, -c.max_driven_vx, c.max_driven_vx))
        herr = wrap_angle(self._heading - yaw)
        self._yaw_int = float(np.clip(self._yaw_int + c.heading_ki * herr * dt,
                                      -c.yaw_i_max, c.yaw_i_max))
        wmax = c.max_driven_yaw_rate
        wz_eff = float(np.clip(wz_cmd + c.heading_kp * herr + self._yaw_int, -wmax, wmax))
        self._eff = np.array([vx_eff, wz_eff])

        self.clock.advance(dt)
        u = (self.clock.phase / (2.0 * math.pi)) % 1.0
        sway_y, sway_vy, sway_z = self._sway(u, ramp)
        # Capture point: the torso should move as planned (forward at the driven speed,
        # sideways as the sway says); what it does beyond that, over omega, is where it falls.
        err = self._v_fast - np.array([vx_eff, sway_vy])
        self._cp = np.clip(np.array([c.cp_gain_x, c.cp_gain_y]) * err / self.omega,
                           -c.cp_max_m, c.cp_max_m)
        self._place_feet(vx_eff, wz_eff, ramp)

        feet = self.feet - np.array([0.0, sway_y, sway_z])
        rots = np.stack([rot_z(float(a)) for a in self.yaw])
        legs = self._ik(feet, rots)  # (2, 6)

        # Hip-roll compensation of the support leg in single support (left: +, right: -).
        w_left, w_right = self._single_support()
        legs[0, _HIP_ROLL] += c.hip_roll_comp * w_left * ramp
        legs[1, _HIP_ROLL] -= c.hip_roll_comp * w_right * ramp
        # Gyro feedback: a rate about x (y) shifts the roll (pitch) joints against it.
        gx, gy = float(state.gyro[0]), float(state.gyro[1])
        legs[:, _HIP_ROLL] += c.gyro_hip_roll * gx
        legs[:, _ANKLE_ROLL] += c.gyro_ankle_roll * gx
        legs[:, _KNEE] += c.gyro_knee * gy
        legs[:, _ANKLE_PITCH] += c.gyro_ankle_pitch * gy

        q = self.home_q.copy()
        q[self.kin.actuators] = legs
        return np.clip(q, self.lo, self.hi)

    def _sway(self, u: float, ramp: float) -> tuple[float, float, float]:
        """Torso offset now: lateral [m], its rate [m/s] and vertical [m] at cycle fraction u."""
        c = self.cfg
        a = 2.0 * math.pi * (u - 0.25 * c.dsp_ratio - c.sway_lag)
        y = c.sway_y_m * ramp * math.sin(a)
        vy = c.sway_y_m * ramp * math.cos(a) * 2.0 * math.pi / c.period_s
        z = c.sway_z_m * ramp * 0.5 * (1.0 - math.cos(2.0 * a))
        return y, vy, z

    def _single_support(self) -> tuple[float, float]:
        """Weights in [0, 1] of left and right single support now (sin^2 bumps over the other
        foot's swing)."""
        swing = self.clock.swing_progress()  # (2,) left, right
        w_left = math.sin(math.pi * float(swing[1])) ** 2 if swing[1] > 0 else 0.0
        w_right = math.sin(math.pi * float(swing[0])) ** 2 if swing[0] > 0 else 0.0
        return w_left, w_right

    def _place_feet(self, vx: float, wz: float, ramp: float) -> None:
        c, dt, spec = self.cfg, self.dt, self.clock.spec
        contacts = self.clock.contacts()
        swing = self.clock.swing_progress()
        turn = rot_z(-wz * dt)
        lead = 0.5 * spec.stance_s * vx
        twist = 0.5 * spec.stance_s * wz
        vel = np.array([vx, 0.0, 0.0])
        for i in range(2):
            p = self.feet[i]
            z0 = self.neutral[i, 2]
            if contacts[i]:
                self._swinging[i] = False
                p = turn @ p - vel * dt
                self.yaw[i] -= wz * dt
                p[2] += (z0 - p[2]) * min(1.0, dt / 0.05)
            else:
                if not self._swinging[i]:
                    self._swinging[i] = True
                    self._lift[i] = p.copy()
                    self._lift_yaw[i] = self.yaw[i]
                s = float(swing[i])
                target = rot_z(twist) @ self.neutral[i] + np.array([lead, 0.0, 0.0])
                target[:2] += self._cp
                # keep the feet apart: a swing foot never goes inside its neutral line by more
                # than a few millimetres
                inward = 0.005
                if self.neutral[i, 1] > 0:
                    target[1] = max(target[1], self.neutral[i, 1] - inward)
                else:
                    target[1] = min(target[1], self.neutral[i, 1] + inward)
                h = _ease(s)
                p = self._lift[i] + (target - self._lift[i]) * h
                p[2] = z0 + c.foot_lift_m * ramp * 0.5 * (1.0 - math.cos(2.0 * math.pi * s))
                self.yaw[i] = self._lift_yaw[i] + (twist - self._lift_yaw[i]) * h
            self.feet[i] = p

    def _ik(self, feet: np.ndarray, rots: np.ndarray) -> np.ndarray:
        legs = np.empty((2, 6))
        for i, leg in enumerate(self.kin.legs):
            p = feet[i].copy()
            for _ in range(20):
                try:
                    legs[i] = biped_leg_ik(leg, p, rots[i])
                    break
                except UnreachableError:
                    # Pull an out-of-reach foot towards the hip until the leg reaches it.
                    p = leg.hip + 0.97 * (p - leg.hip)
            else:
                legs[i] = biped_leg_ik(leg, self.neutral[i], rots[i])
        return legs
