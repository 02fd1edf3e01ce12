"""What happens, control step by control step, while a legged robot plays a clip in physics.

A :class:`PhysicsTrace` is the per-step hook of :func:`sim.replay.playback.track`. On each
step it records, for the robot in physics and for its kinematic target at the same time:

- the base's tilt from the vertical and from the target's base [deg];
- the balance margins [m] (:mod:`sim.replay.support`): the whole-body CoM's and the centre of
  pressure's against the polygon of the floor contacts, and the target pose's CoM against
  the polygon of its feet on the floor;
- the contacts: which feet touch the floor (and where: the footsteps, against the target's,
  :mod:`sim.replay.footsteps`), which other bodies do, and each pair of robot bodies in
  contact with each other;
- the servos: the lag ``target - measured`` of each joint [rad] and whether its actuator
  force is at its limit (saturated).

:meth:`PhysicsTrace.summary` turns that into numbers a script can read, with the first
step at which each thing went wrong.
"""

from __future__ import annotations

from collections import Counter
from typing import Any

import mujoco
import numpy as np
import numpy.typing as npt

from sim.env import Env
from sim.replay.footsteps import compare, footsteps
from sim.replay.support import (
    convex_hull,
    floor_contacts,
    margin,
    static_margins,
    whole_body_com,
)

FALL_TILT_DEG = 60.0
"""Tilt of the base from its target's [deg] past which the robot has fallen (the
``upright`` test of :mod:`sim.replay.playback`)."""

TILT_WARN_DEG = 10.0
"""Tilt from the target's base [deg] reported as the first sign of tipping."""

EDGE_M = 0.002
"""A centre of pressure this near the support polygon's edge [m] rolls the feet over it."""

SATURATED = 0.99
"""Fraction of an actuator's force limit counted as saturated."""


class PhysicsTrace:
    """Per-step recorder of a legged robot tracking ``reference`` ``(T, nq)`` in ``env``.

    Args:
        env: The environment being stepped.
        reference: The kinematic target configuration of each control step.
        base_body: Name of the floating base body.
        foot_geoms: Names of the geoms meant to touch the floor.
    """

    def __init__(self, env: Env, reference: np.ndarray, base_body: str,
                 foot_geoms: tuple[str, ...]) -> None:  # fmt: skip
        model = env.model
        self.env = env
        self.base = model.body(base_body).id
        self.feet = [model.geom(g).id for g in foot_geoms]
        self.foot_names = foot_geoms
        n, nu = len(reference), model.nu
        self.t_s = np.full(n, np.nan)
        self.tilt_deg = np.full(n, np.nan)
        self.tilt_from_reference_deg = np.full(n, np.nan)
        self.com_margin_m = np.full(n, np.nan)
        self.cop_margin_m = np.full(n, np.nan)
        self.feet_down = np.zeros((n, len(self.feet)), bool)
        self.foot_xy = np.full((n, len(self.feet), 2), np.nan)
        self.other_floor = np.zeros(n, int)
        self.self_contacts = np.zeros(n, int)
        self.lag_rad = np.full((n, nu), np.nan)
        self.saturated = np.zeros((n, nu), bool)
        self.self_pairs: Counter[str] = Counter()
        self.first_pair_step: dict[str, int] = {}
        self.floor_bodies: Counter[str] = Counter()
        self.steps = 0
        (self._ref_up, self.reference_com_margin_m, self.reference_feet_down,
         self.reference_foot_xy) = self._reference(reference)  # fmt: skip
        self._limit = np.where(model.actuator_forcelimited.astype(bool),
                               model.actuator_forcerange[:, 1], np.inf)  # fmt: skip

    def _reference(self, qpos: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
        """The target's base up axes ``(T, 3)``, CoM margins ``(T,)``, feet on the floor
        ``(T, feet)`` and the feet's places on it ``(T, feet, 2)``."""
        model = self.env.model
        data = mujoco.MjData(model)
        up = np.empty((len(qpos), 3))
        xy = np.empty((len(qpos), len(self.feet), 2))
        for i, qp in enumerate(qpos):
            data.qpos[:] = qp
            mujoco.mj_kinematics(model, data)
            up[i] = data.xmat[self.base].reshape(3, 3)[:, 2]
            xy[i] = data.geom_xpos[self.feet][:, :2]
        marg, down = static_margins(model, qpos, self.base, self.feet)
        return up, marg, down, xy

    def __call__(self, i: int, target: np.ndarray) -> None:
        """Record control step ``i`` just taken towards joint ``target`` ``(nu,)``."""
        model, data, env = self.env.model, self.env.data, self.env
        self.steps = i + 1
        self.t_s[i] = data.time
        up = data.xmat[self.base].reshape(3, 3)[:, 2]
        self.tilt_deg[i] = _deg(up[2])
        self.tilt_from_reference_deg[i] = _deg(float(up @ self._ref_up[i]))
        fc = floor_contacts(model, data, env.classes)
        hull = convex_hull(fc.points[:, :2])
        self.com_margin_m[i] = margin(whole_body_com(data, self.base)[:2], hull)
        cop = fc.centre_of_pressure()
        self.cop_margin_m[i] = margin(cop, hull) if cop is not None else np.nan
        on = set(fc.geoms.tolist())
        self.feet_down[i] = [g in on for g in self.feet]
        self.foot_xy[i] = data.geom_xpos[self.feet][:, :2]
        others = {self._body(g) for g in on - set(self.feet)}
        self.other_floor[i] = len(others)
        self.floor_bodies.update(others)
        self._self_contacts(i)
        self.lag_rad[i] = target - data.qpos[env.qpos_adr]
        self.saturated[i] = np.abs(data.actuator_force) >= SATURATED * self._limit

    def footsteps(self) -> dict[str, Any]:
        """The robot's footsteps in physics against its kinematic target's
        (:func:`sim.replay.footsteps.compare`; the steps recorded so far)."""
        n = self.steps
        t = self.t_s[:n]
        ref = footsteps(self.reference_feet_down[:n], self.reference_foot_xy[:n], t)
        got = footsteps(self.feet_down[:n], self.foot_xy[:n], t)
        return compare(ref, got)

    def _body(self, geom: int) -> str:
        model = self.env.model
        return str(model.body(model.geom_bodyid[geom]).name)

    def _self_contacts(self, i: int) -> None:
        data, classes = self.env.data, self.env.classes
        pairs = set()
        for k in range(data.ncon):
            c = data.contact[k]
            if c.dist <= 0 and classes.is_robot[c.geom1] and classes.is_robot[c.geom2]:
                pairs.add(" | ".join(sorted((self._body(c.geom1), self._body(c.geom2)))))
        self.self_contacts[i] = len(pairs)
        self.self_pairs.update(pairs)
        for p in pairs:
            self.first_pair_step.setdefault(p, i)

    def summary(self, control_period_s: float) -> dict[str, Any]:
        """Numbers of the steps recorded: first steps of each event (None: never), balance
        margins, contacts and servo lag (see the module docstring)."""
        n = self.steps
        names = self.env.joint_names
        tilt = self.tilt_from_reference_deg[:n]
        lag = np.abs(self.lag_rad[:n])
        sat = self.saturated[:n]
        ref_down = self.reference_feet_down[:n]
        lifted = ref_down & ~self.feet_down[:n]
        fall = _first(tilt > FALL_TILT_DEG)
        return {
            "steps": n,
            "time_to_fall_s": None if fall is None else round(fall * control_period_s, 4),
            "first_step": {
                "tilt_over_10_deg": _first(tilt > TILT_WARN_DEG),
                "fall": fall,
                "com_outside_support": _first(self.com_margin_m[:n] < 0),
                "cop_at_edge": _first(self.cop_margin_m[:n] < EDGE_M),
                "reference_com_outside_support": _first(self.reference_com_margin_m[:n] < 0),
                "foot_lifted_in_reference_stance": _first(lifted.any(axis=1)),
                "self_contact": _first(self.self_contacts[:n] > 0),
                "other_body_on_floor": _first(self.other_floor[:n] > 0),
                "servo_saturated": _first(sat.any(axis=1)),
            },
            "self_contact_steps": int((self.self_contacts[:n] > 0).sum()),
            "self_contact_pairs": {p: {"steps": c, "first_step": self.first_pair_step[p]}
                                   for p, c in self.self_pairs.most_common()},
            "other_floor_bodies": dict(self.floor_bodies.most_common()),
            "footsteps": self.footsteps(),
            "com_margin_min_m": _nanmin(self.com_margin_m[:n]),
            "reference_com_margin_min_m": _nanmin(self.reference_com_margin_m[:n]),
            "foot_lifted_steps": {f: int(lifted[:, k].sum())
                                  for k, f in enumerate(self.foot_names)},
            "lag_median_rad": {j: float(np.median(lag[:, k])) for k, j in enumerate(names)},
            "lag_max_rad": {j: float(lag[:, k].max()) for k, j in enumerate(names)},
            "saturated_steps": {j: int(sat[:, k].sum()) for k, j in enumerate(names)
                                if sat[:, k].any()},
        }  # fmt: skip


def _deg(cos: float) -> float:
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))


def _first(mask: npt.ArrayLike) -> int | None:
    hit = np.flatnonzero(mask)
    return int(hit[0]) if hit.size else None


def _nanmin(x: np.ndarray) -> float | None:
    return float(np.nanmin(x)) if np.isfinite(x).any() else None
