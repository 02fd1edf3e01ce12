"""Slowing a motion where its momentum would tip the robot: the zero-moment point kept over
the support polygon.

A pose whose centre of mass (CoM) stands over the feet can still tip the robot when the
body moves fast: by the cart-table model the floor's centre of pressure must lie at the
zero-moment point (ZMP) ``p = c_xy - c_z a_xy / (g + a_z)`` of the CoM ``c`` and its
acceleration ``a``, and where that leaves the support polygon the feet roll over its edge.
Played ``s`` times slower, the same path has ``1 / s^2`` of the acceleration, so the ZMP
moves back towards the CoM: :func:`balanced_times` stretches each stretch of the clip by the
least ``s`` that keeps the ZMP ``margin_m`` inside the polygon (at most ``max_stretch``),
as :func:`sim.replay.timing.stretched_times` does for the servos' speeds. Frames with a foot
in the air (a step: held by the motion itself) and frames whose CoM is already too near the
edge (no slowing helps: the balance limit of the IK's business) are left as they are.
"""

from __future__ import annotations

import mujoco
import numpy as np

from sim.replay.support import margin, support_frames

GRAVITY = 9.81
"""[m/s^2]"""

SMOOTH_S = 0.2
"""Half-width of the window a stretch is spread over [s]: the acceleration at one frame
depends on its neighbours' times, so slowing one interval alone would only move it."""


def support_and_com(model: mujoco.MjModel, qpos: np.ndarray, base_body: int, feet: list[int]
                    ) -> tuple[np.ndarray, list[np.ndarray]]:  # fmt: skip
    """Per configuration of ``qpos`` ``(F, nq)``: the whole-body CoM ``(F, 3)`` [m] and the
    support polygon of the feet on the floor (empty while not every foot is down)."""
    com, hulls, down = support_frames(model, qpos, base_body, feet)
    return com, [h if d.all() else np.zeros((0, 2)) for h, d in zip(hulls, down, strict=True)]


def zmp_offsets(com: np.ndarray, t_s: np.ndarray) -> np.ndarray:
    """``c_z a_xy / (g + a_z)`` ``(F, 2)`` [m] of the CoM path ``com`` ``(F, 3)`` at times
    ``t_s`` ``(F,)`` (second differences; 0 at the ends)."""
    out = np.zeros((len(com), 2))
    if len(com) < 3:
        return out
    v = np.diff(com, axis=0) / np.diff(t_s)[:, None]
    a = 2 * np.diff(v, axis=0) / (t_s[2:] - t_s[:-2])[:, None]
    out[1:-1] = com[1:-1, 2:3] * a[:, :2] / (GRAVITY + a[:, 2:3])
    return out


def needed_stretch(com_xy: np.ndarray, offset: np.ndarray, hull: np.ndarray, margin_m: float,
                   max_stretch: float) -> float:  # fmt: skip
    """The least ``s`` in ``[1, max_stretch]`` with ``com_xy - offset / s^2`` ``margin_m``
    inside ``hull`` (1 where no polygon, where it already is, or where the CoM itself is not
    that far inside: slowing cannot help there)."""
    if len(hull) < 3 or margin(com_xy - offset, hull) >= margin_m:
        return 1.0
    if margin(com_xy, hull) < margin_m:
        return 1.0
    lo, hi = 1.0 / max_stretch**2, 1.0  # the share of the acceleration kept: lo passes
    if margin(com_xy - lo * offset, hull) < margin_m:
        return max_stretch
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if margin(com_xy - mid * offset, hull) >= margin_m else (lo, mid)
    return float(1.0 / np.sqrt(lo))


def balanced_times(com: np.ndarray, hulls: list[np.ndarray], t_s: np.ndarray,
                   margin_m: float = 0.01, max_stretch: float = 4.0, rounds: int = 3
                   ) -> np.ndarray:  # fmt: skip
    """Times ``(F,)`` [s], from ``t_s``, at which the ZMP of the CoM path ``com`` stays
    ``margin_m`` inside the support polygons ``hulls`` (see the module docstring); each
    interval is stretched by the largest need within :data:`SMOOTH_S` of it, ``rounds``
    times over (the slower the neighbours, the less each frame needs)."""
    t = np.asarray(t_s, float).copy()
    for _ in range(rounds):
        offset = zmp_offsets(com, t)
        s = np.array([needed_stretch(com[i, :2], offset[i], hulls[i], margin_m, max_stretch)
                      for i in range(len(com))])  # fmt: skip
        if np.all(s <= 1.0 + 1e-6):
            break
        mid = 0.5 * (t[1:] + t[:-1])
        factor = np.ones(len(mid))
        for i in np.flatnonzero(s > 1.0 + 1e-6):
            near = np.abs(mid - t[i]) <= SMOOTH_S
            factor[near] = np.maximum(factor[near], s[i])
        dt = np.minimum(np.diff(t) * factor, max_stretch * np.diff(t_s))
        t = np.concatenate([[t[0]], t[0] + np.cumsum(dt)])
    return t
