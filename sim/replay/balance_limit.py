"""The balance limit of the IK: the whole-body centre of mass kept over the stance feet.

Where a legged robot's pinned stance feet span a support polygon (the convex hull of their
soles' points, :func:`sim.replay.support.sole_points`, with an inside: at least three
corners), the ground projection ``c`` of the whole-body centre of mass (CoM) is kept
``margin_m`` inside every edge of it, by a velocity damper as
:class:`sim.replay.collision.CollisionLimit` keeps a gap: with the edge's outward unit normal
``n``, a corner ``a`` on it and the slack ``s = -n . (c - a) - margin_m``, one IK step's
displacement ``dq`` may use at most ``gain s`` of it::

    n^T J_c dq <= gain s          (J_c: the CoM's horizontal Jacobian, mj_jacSubtreeCom)

so the CoM approaches the margin geometrically and a CoM already outside it (the clip asks
for more, or the feet just changed) is brought back at the same rate. Feet that span no
area (one ball paw, two of them: a line) give no rows: such a stance is held by motion (a
trot), not statically.
"""

from __future__ import annotations

import mink
import mujoco
import numpy as np

from sim.replay.support import convex_hull, sole_points

RELAXED_SLACK_M = 1e-4
"""How far a :attr:`BalanceLimit.relaxed` limit lets the CoM move out in one step [m]."""


class BalanceLimit(mink.Limit):
    """Keep the whole-body CoM ``margin_m`` inside the stance feet's support polygon (see
    the module docstring).

    Args:
        model: The robot.
        base_body: The robot's root body (the CoM is of its subtree).
        margin_m: Distance kept inside the polygon's edges [m].
        gain: Fraction of the slack one step may use [-].

    Attributes:
        stance_geoms: The foot geoms standing now (none: no rows). Their polygon is taken
            where they are on the first step after they are set and kept while they stay the
            same (the stance pins hold them there).
        relaxed: When True the CoM may move out by up to :data:`RELAXED_SLACK_M` a step (for
            a step the pins would otherwise make infeasible).
    """

    relaxed: bool = False

    def __init__(self, model: mujoco.MjModel, base_body: int, margin_m: float = 0.02,
                 gain: float = 0.5) -> None:  # fmt: skip
        if not 0 < gain <= 1:
            raise ValueError(f"balance limit gain {gain} must be in (0, 1]")
        self.model = model
        self.base_body = int(base_body)
        self.margin_m = float(margin_m)
        self.gain = float(gain)
        self._stance: list[int] = []
        self._hull: np.ndarray | None = None
        self._jac = np.zeros((3, model.nv))

    @property
    def stance_geoms(self) -> list[int]:
        return self._stance

    @stance_geoms.setter
    def stance_geoms(self, geoms: list[int]) -> None:
        if list(geoms) != self._stance:
            self._stance = list(geoms)
            self._hull = None

    def polygon(self, data: mujoco.MjData) -> np.ndarray:
        """The support polygon's corners ``(H, 2)`` [m], counter-clockwise (fewer than 3:
        no inside)."""
        if not self._stance:
            return np.zeros((0, 2))
        if self._hull is None:
            self._hull = convex_hull(sole_points(self.model, data, self._stance)[:, :2])
        return self._hull

    def slack(self, data: mujoco.MjData) -> np.ndarray:
        """``s`` of every edge ``(H,)`` [m] (see the module docstring) at ``data``'s pose."""
        return self._rows(data)[1]

    def _rows(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """The polygon's outward edge normals ``(H, 2)`` and each edge's slack ``(H,)`` [m]
        (none where it has no inside)."""
        hull = self.polygon(data)
        if len(hull) < 3:
            return np.zeros((0, 2)), np.zeros(0)
        normal, corner = _edges(hull)
        c = data.subtree_com[self.base_body][:2]
        return normal, -np.einsum("ij,ij->i", normal, c - corner) - self.margin_m

    def compute_qp_inequalities(self, configuration: mink.Configuration, dt: float
                                ) -> mink.limits.Constraint:  # fmt: skip
        data = configuration.data
        normal, s = self._rows(data)
        if not len(s):
            return mink.limits.Constraint()
        mujoco.mj_jacSubtreeCom(self.model, data, self._jac, self.base_body)
        bound = self.gain * s
        if self.relaxed:
            bound = np.maximum(bound, RELAXED_SLACK_M)
        return mink.limits.Constraint(G=normal @ self._jac[:2], h=bound)

def _edges(hull: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Outward unit normals ``(H, 2)`` of a counter-clockwise polygon's edges and their
    first corners ``(H, 2)``."""
    d = np.roll(hull, -1, axis=0) - hull
    normal = np.column_stack([d[:, 1], -d[:, 0]])
    return normal / np.linalg.norm(normal, axis=1, keepdims=True), hull
