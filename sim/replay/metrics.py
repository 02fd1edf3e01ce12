"""What a replay is judged by, as numbers a script can read.

- tracking error: distance [m] from each *primary* target (stage-2 position cost >= 1: hands,
  feet) to its robot frame, over all frames; every target's median is reported by frame name;
- joint-limit violations: (frame, joint) samples outside the servo range (actuator
  ``ctrlrange``), 1e-6 rad tolerance;
- self-collisions: frames with a contact between two robot geoms (:func:`sim.env.count_contacts`);
- legged: foot sliding, the largest horizontal move [m] of a locked foot frame between two
  consecutive stance frames; foot penetration, the deepest point [m] of a foot geom below 0;
  static balance, the frames whose whole-body CoM lies outside the support polygon of the
  feet on the floor, or with no foot on it (``balance_violations``), and the smallest margin
  [m] of the CoM inside that polygon (:mod:`sim.replay.support`; negative: outside).
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np

from sim.env import GeomClasses, count_contacts
from sim.replay.pipeline import RetargetedClip, lowest_points
from sim.replay.support import static_margins
from sim.robot import robot_info

LIMIT_TOLERANCE_RAD = 1e-6


def frame_positions(model: mujoco.MjModel, qpos: np.ndarray, rc: RetargetedClip,
                    base_body: int | None = None) -> np.ndarray:  # fmt: skip
    """Positions ``(F, K, 3)`` [m] of the map's target frames for configurations ``qpos``:
    world axes, or in the frame of body ``base_body`` (its origin and axes in that same
    configuration) when given."""
    data = mujoco.MjData(model)
    ts = rc.targets.targets
    out = np.empty((len(qpos), len(ts), 3))
    for f, qp in enumerate(qpos):
        data.qpos[:] = qp
        mujoco.mj_kinematics(model, data)
        for k, t in enumerate(ts):
            out[f, k] = getattr(data, t.frame_type)(t.frame).xpos
        if base_body is not None:
            out[f] = (out[f] - data.xpos[base_body]) @ data.xmat[base_body].reshape(3, 3)
    return out


def joint_limit_violations(model: mujoco.MjModel, q: np.ndarray) -> int:
    """Samples of ``q`` ``(F, nu)`` outside the actuators' ``ctrlrange``."""
    lo, hi = model.actuator_ctrlrange[:, 0], model.actuator_ctrlrange[:, 1]
    on = model.actuator_ctrllimited.astype(bool)
    bad = ((q < lo - LIMIT_TOLERANCE_RAD) | (q > hi + LIMIT_TOLERANCE_RAD)) & on
    return int(bad.sum())


def self_collision_frames(model: mujoco.MjModel, qpos: np.ndarray) -> int:
    """Frames of ``qpos`` in which two robot geoms touch."""
    data = mujoco.MjData(model)
    classes = GeomClasses(model)
    n = 0
    for qp in qpos:
        data.qpos[:] = qp
        mujoco.mj_forward(model, data)
        n += count_contacts(data, classes).self_ > 0
    return n


def kinematic_metrics(rc: RetargetedClip) -> dict[str, Any]:
    """The metrics of a retargeted clip played kinematically (see the module docstring)."""
    model = rc.model
    pos = frame_positions(model, rc.qpos, rc)
    err = np.linalg.norm(pos - rc.targets.positions, axis=-1)  # (F, K)
    primary = [k for k, t in enumerate(rc.targets.targets) if t.position_cost[1] >= 1.0]
    prim = err[:, primary] if primary else err
    out: dict[str, Any] = {
        "tracking_error_median_m": float(np.median(prim)),
        "tracking_error_max_m": float(prim.max()),
        "tracking_error_by_frame_m": {
            t.frame: float(np.median(err[:, k])) for k, t in enumerate(rc.targets.targets)
        },
        "joint_limit_violations": joint_limit_violations(model, rc.q),
        "self_collisions": self_collision_frames(model, rc.qpos),
        "time_stretch": rc.time_stretch,
        "frames": len(rc.qpos),
        "duration_s": float(rc.t_s[-1]),
        "qp_failures": rc.qp_failures,
        "ik_steps": rc.ik_steps,
        "pin_releases": rc.pin_releases,
    }
    info = robot_info(rc.robot)
    if info.floating:
        locked = rc.targets.locked
        both = locked[1:] & locked[:-1]  # (F-1, K)
        step = np.linalg.norm(np.diff(pos[..., :2], axis=0), axis=-1)
        out["foot_sliding_max_m_per_frame"] = float(step[both].max()) if both.any() else 0.0
        out["foot_sliding_median_m_per_frame"] = float(np.median(step[both])) if both.any() else 0.0
        low = lowest_points(model, rc.qpos, info.foot_geoms)
        out["foot_penetration_max_m"] = float(max(0.0, -low.min()))
        feet = [k for k, t in enumerate(rc.targets.targets) if t.contact is not None]
        out["stance_fraction"] = float(locked[:, feet].mean()) if feet else 0.0
        out["floor_shift_m"] = rc.floor_shift_m
        out.update(balance_metrics(rc))
    return out


def balance_metrics(rc: RetargetedClip) -> dict[str, Any]:
    """``balance_violations`` and ``balance_margin_min_m`` of a legged robot's retargeted
    frames (see the module docstring)."""
    info = robot_info(rc.robot)
    model = rc.model
    feet = [model.geom(g).id for g in info.foot_geoms]
    marg, _ = static_margins(model, rc.qpos, model.body(info.base_body).id, feet)
    held = marg[np.isfinite(marg)]
    return {
        "balance_violations": int(np.sum(~(marg >= 0))),  # NaN (no foot down) counts
        "balance_margin_min_m": float(held.min()) if held.size else None,
    }
