"""Playing a retargeted clip: sampled at a control rate, kinematically or in physics.

Kinematic playback is the configurations themselves, interpolated at the stretched times.
Dynamic playback tracks the joint trajectory with the position actuators in physics
(:class:`sim.env.Env`), from the first pose at rest, and says how far the robot's frames
were from the kinematic ones, in the world and, so that a legged base drifting off the
kinematic path does not dominate, each relative to its own base body. A legged robot's base
is one of (``base``, said in the output):

- ``free``: it stands on its own feet, and ``upright`` says whether its base's up axis stayed
  within 60 degrees of the kinematic replay's on every step (did not fall);
- ``fixed``: welded where it starts (a stand), for upper-body motions in place;
- ``supported``: held on the kinematic base path by a soft harness (a weld of time constant
  :data:`SUPPORT_TIME_CONSTANT_S` to a mocap body moved along it), for upper-body motions
  whose base moves, such as a bow; the feet still stand on the floor.
"""

from __future__ import annotations

from typing import Any, Literal

import mujoco
import numpy as np

from robopfnn.errors import ConfigError, SimulationError
from sim.env import Env, EnvConfig
from sim.replay.maps import SUPPORT_BODY, replay_model
from sim.replay.metrics import frame_positions
from sim.replay.pipeline import RetargetedClip
from sim.replay.timing import resample
from sim.robot import robot_info

UPRIGHT_COS = 0.5
"""Cosine of the largest tilt of the base away from the kinematic replay's still counted as
upright (60 degrees): a bow tilts the base on purpose, a fall tilts it away from that."""

Base = Literal["free", "fixed", "supported"]
BASES: tuple[str, ...] = ("free", "fixed", "supported")

FIXED_TIME_CONSTANT_S = 0.02
"""Weld of a ``fixed`` base: MuJoCo's default, stiff."""

SUPPORT_TIME_CONSTANT_S = 0.1
"""Weld of a ``supported`` base: a soft harness, critically damped."""


def sampled_qpos(rc: RetargetedClip, rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """Configurations at ``rate_hz`` over the stretched times: ``(t (T,), qpos (T, nq))``.

    The base quaternion is interpolated linearly and renormalised (frames are close).
    """
    t, qpos = resample(rc.t_s, rc.qpos, rate_hz)
    if robot_info(rc.robot).floating:
        qpos[:, 3:7] /= np.linalg.norm(qpos[:, 3:7], axis=1, keepdims=True)
    return t, qpos


def dynamic_metrics(rc: RetargetedClip, control_period_s: float = 0.02, base: Base = "free"
                    ) -> dict[str, Any]:  # fmt: skip
    """Track the clip in physics; returns tracking errors, ``upright``, contact counts and
    the ``base`` it had (see the module docstring)."""
    if base not in BASES:
        raise ConfigError(f"base {base!r}, expected one of {', '.join(BASES)}")
    floating = robot_info(rc.robot).floating
    if not floating:
        base = "free"  # a fixed-base robot has nothing to hold
    held = base != "free"
    model = rc.model
    if held:
        if rc.rmap is None:
            raise ConfigError("a held base needs the retargeted clip's map")
        tau = FIXED_TIME_CONSTANT_S if base == "fixed" else SUPPORT_TIME_CONSTANT_S
        model = replay_model(rc.robot, rc.rmap, support=(tau, 1.0))
    env = Env(model, EnvConfig(control_period_s=control_period_s))
    _, qpos = sampled_qpos(rc, 1.0 / control_period_s)
    q = qpos[:, env.qpos_adr]
    env.reset(q[0])
    if floating:
        env.data.qpos[:7] = qpos[0, :7]
        mujoco.mj_forward(model, env.data)
    mocap = int(model.body_mocapid[model.body(SUPPORT_BODY).id]) if held else -1
    base_id = model.body(robot_info(rc.robot).base_body).id
    measured = np.empty_like(qpos)
    lowest_cos = ref_cos = 1.0  # of the base's tilt from the reference's, and of its own
    ref_up = _up_axes(model, qpos, base_id) if floating else np.zeros((len(qpos), 3))
    self_steps = 0
    try:
        for i in range(len(q)):
            if held:  # fixed: where it started; supported: along the kinematic path
                ref = qpos[0 if base == "fixed" else i]
                env.data.mocap_pos[mocap] = ref[:3]
                env.data.mocap_quat[mocap] = ref[3:7]
            env.step(q[i])
            measured[i] = env.data.qpos
            if floating:
                up = env.data.xmat[base_id].reshape(3, 3)[:, 2]
                lowest_cos = min(lowest_cos, float(up @ ref_up[i]))
                ref_cos = min(ref_cos, float(up[2]))
            self_steps += env.contacts().self_ > 0
        unstable = None
    except SimulationError as exc:
        measured = measured[:i]
        unstable = str(exc)
    err = _frame_errors(model, qpos[: len(measured)], measured, rc)
    err_base = _frame_errors(model, qpos[: len(measured)], measured, rc, base_id)
    out: dict[str, Any] = {
        "dynamic_tracking_error_median_m": float(np.median(err)) if err.size else None,
        "dynamic_tracking_error_max_m": float(err.max()) if err.size else None,
        "dynamic_tracking_error_base_frame_median_m": (
            float(np.median(err_base)) if err.size else None),
        "dynamic_tracking_error_base_frame_max_m": float(err_base.max()) if err.size else None,
        "dynamic_joint_error_median_rad": float(np.median(np.abs(measured[:, env.qpos_adr]
                                                                 - q[: len(measured)]))),
        "dynamic_self_collision_steps": int(self_steps),
        "control_period_s": control_period_s,
        "base": base if floating else "fixed",
    }  # fmt: skip
    if floating:
        out["upright"] = bool(lowest_cos >= UPRIGHT_COS and unstable is None)
        out["base_tilt_max_deg"] = float(np.degrees(np.arccos(np.clip(ref_cos, -1, 1))))
        out["base_tilt_from_reference_max_deg"] = float(
            np.degrees(np.arccos(np.clip(lowest_cos, -1, 1)))
        )
    if unstable:
        out["unstable"] = unstable
    return out


def _frame_errors(model: mujoco.MjModel, ref: np.ndarray, got: np.ndarray, rc: RetargetedClip,
                  base_body: int | None = None) -> np.ndarray:  # fmt: skip
    """Distances ``(T, K)`` [m] of the map's frames in configurations ``got`` from the same
    frames in ``ref``: in the world, or each relative to its own configuration's base body
    (so that a base drifting from the reference path does not count)."""
    a = frame_positions(model, ref, rc, base_body)
    b = frame_positions(model, got, rc, base_body)
    return np.linalg.norm(b - a, axis=-1)


def _up_axes(model: mujoco.MjModel, qpos: np.ndarray, body: int) -> np.ndarray:
    """World up axis ``(T, 3)`` of ``body`` in each configuration."""
    data = mujoco.MjData(model)
    out = np.empty((len(qpos), 3))
    for i, qp in enumerate(qpos):
        data.qpos[:] = qp
        mujoco.mj_kinematics(model, data)
        out[i] = data.xmat[body].reshape(3, 3)[:, 2]
    return out
