"""Balance feedback for a legged robot playing joint targets: tilt and gyro feedback on the
stance legs, so that a base tipping away from its target's attitude is turned back.

The walking experts feed the IMU back the same way: the ROBOTIS OP3 walking module adds the
torso's roll and pitch rates to the hip, knee and ankle targets, Stanford Pupper rotates its
feet against the measured tilt. Here one rule serves both robots, derived from the model:

- the **error** ``e`` is the rotation [rad] taking the target's base up axis to the measured
  one (roll and pitch only: heading is the replay's business), in the base frame, and the
  **rate** the gyro's reading without its yaw part;
- the base is asked to turn by ``w = -(kp e + kd rate)``, about the centroid ``c`` of the
  stance feet (the feet on the floor in the target pose), which for a biped on flat feet is
  the ankle strategy and for a quadruped on point feet Pupper's: feet on one side pushed
  down, on the other drawn up;
- with the feet fixed in the world, turning the base by ``w`` about ``c`` moves each stance
  foot, seen from the base, by ``-w x (p - c)`` and turns it by ``-w``; each leg's joints
  get the least-squares change that does so through the leg's Jacobian in the base frame
  (position rows only where the leg has fewer than six joints), taken at the target pose;
- the change of each joint is clipped to ``max_correction_rad``, and beyond ``max_tilt_rad``
  of error (a fall) no correction is made.

:class:`BalanceFeedback` takes the target configuration, the measured attitude and the gyro,
so the same object serves the simulator and a rig whose IMU gives those two.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from robopfnn.errors import ConfigError
from robopfnn.params import check_fields, param
from sim.replay.support import foot_floor_points

_UP = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class BalanceGains:
    """Gains of :class:`BalanceFeedback`.

    Attributes:
        kp: Base rotation asked per radian of tilt error [-].
        kd: Base rotation asked per rad/s of tilt rate [s].
        max_correction_rad: Largest change of one joint target [rad].
        max_tilt_rad: Tilt error beyond which the robot counts as fallen and is left alone
            [rad].
    """

    kp: float = param(1.0, "base rotation per tilt error [-]", ge=0, le=20)
    kd: float = param(0.05, "base rotation per tilt rate [s]", ge=0, le=5)
    max_correction_rad: float = param(0.3, "largest joint target change [rad]", gt=0, le=2)
    max_tilt_rad: float = param(0.8, "tilt error past which no correction is made [rad]",
                                gt=0, le=3.2)  # fmt: skip

    def __post_init__(self) -> None:
        check_fields(self, "balance")


@dataclass(frozen=True)
class _Leg:
    foot: int  # geom
    body: int  # the foot geom's body
    dofs: np.ndarray  # (n,) dof indices of the leg's hinge joints
    actuators: np.ndarray  # (n,) the actuator driving each


class BalanceFeedback:
    """Tilt and gyro feedback on the stance legs (see the module docstring).

    Args:
        model: The robot's scene (floating base, position actuators on hinge joints).
        base_body: Name of the floating base body.
        foot_geoms: Names of the geoms that stand on the floor, one per leg.
        gains: Feedback gains.
    """

    def __init__(self, model: mujoco.MjModel, base_body: str, foot_geoms: tuple[str, ...],
                 gains: BalanceGains | None = None) -> None:  # fmt: skip
        self.model = model
        self.gains = gains or BalanceGains()
        self.base = model.body(base_body).id
        if model.jnt_type[model.body_jntadr[self.base]] != mujoco.mjtJoint.mjJNT_FREE:
            raise ConfigError(f"balance feedback needs a free base; {base_body!r} has none")
        free = model.body_jntadr[self.base]
        self._qadr = int(model.jnt_qposadr[free])
        self._vadr = int(model.jnt_dofadr[free])
        self.legs = [self._leg(model.geom(g).id) for g in foot_geoms]
        self.data = mujoco.MjData(model)
        self._jacp = np.zeros((3, model.nv))
        self._jacr = np.zeros((3, model.nv))

    def _leg(self, geom: int) -> _Leg:
        """The actuated hinge joints from the base down to ``geom``'s body."""
        model = self.model
        act_of = {int(model.jnt_dofadr[j]): a for a, j in enumerate(model.actuator_trnid[:, 0])}
        dofs: list[int] = []
        body = int(model.geom_bodyid[geom])
        hinge = mujoco.mjtJoint.mjJNT_HINGE
        while body != self.base and body > 0:
            first = int(model.body_jntadr[body])
            for j in range(first, first + int(model.body_jntnum[body])):
                if model.jnt_type[j] == hinge and int(model.jnt_dofadr[j]) in act_of:
                    dofs.append(int(model.jnt_dofadr[j]))
            body = int(model.body_parentid[body])
        dofs.sort()
        return _Leg(geom, int(model.geom_bodyid[geom]), np.array(dofs, int),
                    np.array([act_of[d] for d in dofs], int))  # fmt: skip

    def tilt_error(self, target_quat: np.ndarray, quat: np.ndarray) -> np.ndarray:
        """Rotation ``(3,)`` [rad] in the measured base frame taking the target base's up
        axis to the measured one (``wxyz`` quaternions of the base in the world)."""
        up_ref = _rotate(target_quat, _UP)
        up = _rotate(quat, _UP)
        axis = np.cross(up_ref, up)
        s = float(np.linalg.norm(axis))
        if s < 1e-12:
            return np.zeros(3)
        angle = float(np.arctan2(s, float(up_ref @ up)))
        return _rotate(_conj(quat), axis * (angle / s))

    def correction(self, target_qpos: np.ndarray, quat: np.ndarray, gyro: np.ndarray,
                   target_gyro: np.ndarray | None = None) -> np.ndarray:  # fmt: skip
        """Changes ``(nu,)`` [rad] of the actuator targets for the target configuration
        ``target_qpos`` ``(nq,)`` given the measured base attitude ``quat`` (``wxyz``) and
        the gyro ``(3,)`` [rad/s] in the base frame; ``target_gyro``: the target base's own
        angular velocity there (None: at rest), which the rate is taken from."""
        g = self.gains
        out = np.zeros(self.model.nu)
        e = self.tilt_error(target_qpos[3:7], quat)
        if np.linalg.norm(e) > g.max_tilt_rad:
            return out
        up_b = _rotate(_conj(quat), _UP)
        rate = gyro - (0.0 if target_gyro is None else target_gyro)
        rate = rate - (rate @ up_b) * up_b
        w = -(g.kp * e + g.kd * rate)
        return self.turn_base(target_qpos, w)

    def imu(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """What an IMU on the base reads in simulation: attitude ``wxyz`` and gyro ``(3,)``
        [rad/s] in the base frame (the free joint's angular velocity)."""
        return (data.qpos[self._qadr + 3 : self._qadr + 7].copy(),
                data.qvel[self._vadr + 3 : self._vadr + 6].copy())  # fmt: skip

    def turn_base(self, qpos: np.ndarray, w: np.ndarray) -> np.ndarray:
        """Actuator target changes ``(nu,)`` [rad] that turn the base of configuration
        ``qpos`` by ``w`` ``(3,)`` [rad] (base frame) about its stance feet's centroid, the
        stance feet staying where they are; clipped to ``max_correction_rad``."""
        model, data = self.model, self.data
        data.qpos[:] = qpos
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        stance = [leg for leg in self.legs if len(foot_floor_points(model, data, [leg.foot]))]
        out = np.zeros(model.nu)
        if not stance:
            return out
        rot = data.xmat[self.base].reshape(3, 3)
        origin = data.xpos[self.base]
        feet = {leg.foot: rot.T @ (data.geom_xpos[leg.foot] - origin) for leg in stance}
        centre = np.mean(list(feet.values()), axis=0)
        for leg in stance:
            mujoco.mj_jac(model, data, self._jacp, self._jacr, data.geom_xpos[leg.foot], leg.body)
            jp = rot.T @ self._jacp[:, leg.dofs]
            dp = -np.cross(w, feet[leg.foot] - centre)
            if len(leg.dofs) >= 6:
                jac = np.vstack([jp, rot.T @ self._jacr[:, leg.dofs]])
                task = np.concatenate([dp, -w])
            else:
                jac, task = jp, dp
            dq = np.linalg.lstsq(jac, task, rcond=None)[0]
            out[leg.actuators] = dq
        lim = self.gains.max_correction_rad
        return np.asarray(np.clip(out, -lim, lim))


def base_rates(qpos: np.ndarray, period_s: float, qadr: int = 0) -> np.ndarray:
    """Angular velocity ``(T, 3)`` [rad/s] in the base frame of the free base whose
    quaternion starts at ``qadr + 3`` in each configuration of ``qpos`` ``(T, nq)``, by
    finite differences over ``period_s`` [s] (the last repeats the one before)."""
    out = np.zeros((len(qpos), 3))
    for i in range(len(qpos) - 1):
        q0, q1 = qpos[i, qadr + 3 : qadr + 7], qpos[i + 1, qadr + 3 : qadr + 7]
        mujoco.mju_subQuat(out[i], np.asarray(q1, float), np.asarray(q0, float))
    out[:-1] /= period_s
    if len(out) > 1:
        out[-1] = out[-2]
    return out


def _rotate(quat: np.ndarray, v: np.ndarray) -> np.ndarray:
    out = np.empty(3)
    mujoco.mju_rotVecQuat(out, np.asarray(v, float), np.asarray(quat, float))
    return out


def _conj(quat: np.ndarray) -> np.ndarray:
    return np.array([quat[0], -quat[1], -quat[2], -quat[3]], float)
