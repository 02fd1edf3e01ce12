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

:func:`track` runs the physics once and hands back the measured configurations (what the
video shows); a step hook (:class:`sim.replay.trace.PhysicsTrace`) sees every step, and a
balance layer (:class:`sim.replay.balance.BalanceFeedback`) may correct the targets.
``time_to_fall_s`` is the time of the first step whose base is tilted from the kinematic
replay's by more than the ``upright`` limit.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

import mujoco
import numpy as np

from robopfnn.errors import ConfigError, SimulationError
from sim.env import Env, EnvConfig
from sim.replay.balance import BalanceFeedback, base_rates
from sim.replay.maps import SUPPORT_BODY, replay_model
from sim.replay.metrics import frame_positions, self_collision_frames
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


@dataclass(frozen=True)
class Tracked:
    """A clip tracked in physics.

    Attributes:
        model: The scene it ran in (with a harness for a held base).
        t_s: ``(T,)`` control step times [s] from the clip's start.
        reference: ``(T, nq)`` the kinematic configuration of each step.
        measured: ``(T', nq)`` the physics one after each step (``T' < T`` when unstable).
        base: The base it had.
        unstable: The simulation error that ended it early, or None.
    """

    model: mujoco.MjModel
    t_s: np.ndarray
    reference: np.ndarray
    measured: np.ndarray
    base: Base
    unstable: str | None = None


StepHook = Callable[[Env, np.ndarray], Callable[[int, np.ndarray], None]]
"""Builds, from the environment and the reference ``(T, nq)``, a hook called after each
control step ``i`` with its joint targets ``(nu,)`` (:class:`sim.replay.trace.PhysicsTrace`)."""


def track(rc: RetargetedClip, control_period_s: float = 0.02, base: Base = "free",
          hook: StepHook | None = None, balance: BalanceFeedback | None = None
          ) -> Tracked:  # fmt: skip
    """Track the clip's joint trajectory in physics from its first pose at rest (see the
    module docstring for ``base``); ``hook`` sees every step and the targets it was given;
    ``balance`` corrects the targets from the base's attitude and gyro
    (:mod:`sim.replay.balance`)."""
    if base not in BASES:
        raise ConfigError(f"base {base!r}, expected one of {', '.join(BASES)}")
    floating = robot_info(rc.robot).floating
    if not floating:
        base = "free"  # a fixed-base robot has nothing to hold
    model = _held_model(rc, base) if base != "free" else rc.model
    env = Env(model, EnvConfig(control_period_s=control_period_s))
    t, qpos = sampled_qpos(rc, 1.0 / control_period_s)
    q = qpos[:, env.qpos_adr]
    env.reset(q[0])
    if floating:
        env.data.qpos[:7] = qpos[0, :7]
        mujoco.mj_forward(model, env.data)
    mocap = int(model.body_mocapid[model.body(SUPPORT_BODY).id]) if base != "free" else -1
    on_step = hook(env, qpos) if hook is not None else None
    measured = np.empty_like(qpos)
    rates = base_rates(qpos, control_period_s) if balance is not None else qpos[:, :0]
    i = 0
    try:
        for i in range(len(q)):
            if mocap >= 0:  # fixed: where it started; supported: along the kinematic path
                ref = qpos[0 if base == "fixed" else i]
                env.data.mocap_pos[mocap] = ref[:3]
                env.data.mocap_quat[mocap] = ref[3:7]
            target = q[i]
            if balance is not None:
                target = target + balance.correction(qpos[i], *balance.imu(env.data), rates[i])
            env.step(target)
            measured[i] = env.data.qpos
            if on_step is not None:
                on_step(i, target)
    except SimulationError as exc:
        return Tracked(model, t, qpos, measured[:i], base, str(exc))
    return Tracked(model, t, qpos, measured, base)


def _held_model(rc: RetargetedClip, base: Base) -> mujoco.MjModel:
    if rc.rmap is None:
        raise ConfigError("a held base needs the retargeted clip's map")
    tau = FIXED_TIME_CONSTANT_S if base == "fixed" else SUPPORT_TIME_CONSTANT_S
    return replay_model(rc.robot, rc.rmap, support=(tau, 1.0))


def dynamic_metrics(rc: RetargetedClip, control_period_s: float = 0.02, base: Base = "free",
                    tracked: Tracked | None = None) -> dict[str, Any]:  # fmt: skip
    """Track the clip in physics (or take ``tracked``, a run of :func:`track`); returns
    tracking errors, ``upright``, ``time_to_fall_s``, contact counts and the ``base`` it had
    (see the module docstring)."""
    run = tracked or track(rc, control_period_s, base)
    model, qpos, measured = run.model, run.reference[: len(run.measured)], run.measured
    adr = model.jnt_qposadr[model.actuator_trnid[:, 0]]
    floating = robot_info(rc.robot).floating
    base_id = model.body(robot_info(rc.robot).base_body).id
    err = _frame_errors(model, qpos, measured, rc)
    err_base = _frame_errors(model, qpos, measured, rc, base_id)
    out: dict[str, Any] = {
        "dynamic_tracking_error_median_m": float(np.median(err)) if err.size else None,
        "dynamic_tracking_error_max_m": float(err.max()) if err.size else None,
        "dynamic_tracking_error_base_frame_median_m": (
            float(np.median(err_base)) if err.size else None),
        "dynamic_tracking_error_base_frame_max_m": float(err_base.max()) if err.size else None,
        "dynamic_joint_error_median_rad": (
            float(np.median(np.abs(measured[:, adr] - qpos[:, adr]))) if err.size else None),
        "dynamic_self_collision_steps": self_collision_frames(model, measured),
        "control_period_s": control_period_s,
        "base": run.base if floating else "fixed",
    }  # fmt: skip
    if floating:
        out.update(_tilts(model, qpos, measured, base_id, control_period_s, run.unstable))
    if run.unstable:
        out["unstable"] = run.unstable
    return out


def dynamic_replay(rc: RetargetedClip, control_period_s: float = 0.02, base: Base = "free"
                   ) -> tuple[dict[str, Any], Tracked]:  # fmt: skip
    """Track the clip in physics once: :func:`dynamic_metrics` plus, for a legged robot,
    ``balance``, the per-step diagnosis of :class:`sim.replay.trace.PhysicsTrace` (first
    steps of tipping, balance margins, contacts, servo lag); returns it and the run."""
    from sim.replay.trace import PhysicsTrace

    info = robot_info(rc.robot)
    traces: list[PhysicsTrace] = []

    def hook(env: Env, reference: np.ndarray) -> PhysicsTrace:
        traces.append(PhysicsTrace(env, reference, info.base_body, info.foot_geoms))
        return traces[-1]

    run = track(rc, control_period_s, base, hook if info.floating else None)
    out = dynamic_metrics(rc, control_period_s, base, tracked=run)
    if traces:
        out["balance"] = traces[0].summary(control_period_s)
        steps = out["balance"]["footsteps"]  # a locomotion clip: two or more footsteps
        out["footstep_error_median_m"] = (steps["footstep_error_median_m"]
                                          if steps["footsteps"] >= 2 else None)  # fmt: skip
    return out, run


def _tilts(model: mujoco.MjModel, ref: np.ndarray, got: np.ndarray, base_id: int,
           control_period_s: float, unstable: str | None) -> dict[str, Any]:  # fmt: skip
    """``upright``, the largest tilts [deg] and ``time_to_fall_s`` (None: no fall) of the
    base in ``got`` against ``ref``."""
    up_ref = _up_axes(model, ref, base_id)
    up = _up_axes(model, got, base_id)
    cos_ref = np.einsum("ij,ij->i", up, up_ref)
    fell = np.flatnonzero(cos_ref < UPRIGHT_COS)
    lowest = float(cos_ref.min()) if len(cos_ref) else 1.0
    own = float(up[:, 2].min()) if len(up) else 1.0
    return {
        "upright": bool(lowest >= UPRIGHT_COS and unstable is None),
        "time_to_fall_s": float(fell[0] * control_period_s) if fell.size else None,
        "base_tilt_max_deg": float(np.degrees(np.arccos(np.clip(own, -1, 1)))),
        "base_tilt_from_reference_max_deg": float(np.degrees(np.arccos(np.clip(lowest, -1, 1)))),
    }


def time_to_fall(rc: RetargetedClip, control_period_s: float = 0.02) -> float | None:
    """When the legged robot, standing on its own feet, falls playing ``rc`` in physics [s
    from the clip's start] (its base tilted more than 60 deg from its target's); None: it
    stands through the clip."""
    run = track(rc, control_period_s, "free")
    model = run.model
    base_id = model.body(robot_info(rc.robot).base_body).id
    tilts = _tilts(model, run.reference[: len(run.measured)], run.measured, base_id,
                   control_period_s, run.unstable)  # fmt: skip
    fall = tilts["time_to_fall_s"]
    if fall is None and run.unstable is not None:  # the simulation gave up: count it a fall
        fall = float(len(run.measured) * control_period_s)
    return None if fall is None else float(fall)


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
