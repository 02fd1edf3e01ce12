"""Collision limits of the IK: robot geoms kept apart, and off the floor.

:class:`CollisionLimit` is a velocity damper on the gap ``d`` of each geom pair nearer than a
detection distance, linearised along the contact normal ``n``: one IK step of displacement
``dq`` may close it by at most ``gain (d - d_min)``::

    -n^T (J_2 - J_1) dq <= gain (d - d_min)

so geoms approach ``d_min`` geometrically and never cross it to first order, and a pair
nearer than ``d_min`` (the linearisation creeps under a steady pull, or the clip starts
there) is pushed back out at the same rate: a pull that creeps by ``c`` per step settles
``c / gain`` inside the margin instead of in contact. Two things differ from
:class:`mink.CollisionAvoidanceLimit` (mink 1.3), whose pair handling and broadphase it
reuses: mink divides the bound by the step's ``dt``, a velocity bound on what the QP treats
as a displacement, which lets a step of ``dt`` < 1 s close ``1 / dt`` times the gap and pass
through; and mink only stops a pair inside ``d_min`` from approaching, so what crept in stays
and ends in contact. Only the rows of pairs within detection distance enter the QP.
"""

from __future__ import annotations

import hashlib

import mink
import mujoco
import numpy as np
from mink.limits.collision_avoidance_limit import compute_contact_normal_jacobian

from sim.env import GeomClasses
from sim.robot import home_key_id

RELAXED_SLACK_M = 1e-4
"""Approach [m] a :attr:`CollisionLimit.relaxed` limit allows each pair in one step."""


class CollisionLimit(mink.CollisionAvoidanceLimit):
    """Keep geom pairs at least ``minimum_distance_from_collisions`` [m] apart (see the
    module docstring); arguments as :class:`mink.CollisionAvoidanceLimit`.

    Attributes:
        relaxed: When True, every pair may approach by up to :data:`RELAXED_SLACK_M` in a
            step: for the step a stance pin's drift correction would otherwise
            make infeasible.
        held_bodies: Bodies held in place by stance pins: a pair between two of them is
            left out (the pins alone decide their distance, and asking them apart could
            only make the QP infeasible).
    """

    relaxed: bool = False
    held_bodies: frozenset[int] = frozenset()

    def compute_qp_inequalities(self, configuration: mink.Configuration, dt: float
                                ) -> mink.limits.Constraint:  # fmt: skip
        model, data = self.model, configuration.data
        distmax = self.collision_detection_distance
        d_min = self.minimum_distance_from_collisions
        if self.broadphase and self.max_num_contacts >= self.broadphase_min_pairs:
            indices = self._broadphase_survivors(data)
        else:
            indices = np.arange(self.max_num_contacts)
        rows: list[np.ndarray] = []
        bounds: list[float] = []
        held = self.held_bodies
        body = model.geom_bodyid
        for i in indices:
            g1, g2 = self.geom_id_pairs[i]
            if held and body[g1] in held and (body[g2] in held or body[g2] == 0):
                continue
            dist = mujoco.mj_geomDistance(model, data, g1, g2, distmax, self._fromto)
            if dist >= distmax - 1e-12:
                continue
            row = compute_contact_normal_jacobian(model, data, g1, g2, self._fromto,
                                                  self._normal, self._jac1, self._jac2)  # fmt: skip
            # fromto runs from geom 1 to geom 2; when they overlap it points the other way
            rows.append(-row if dist >= 0 else row.copy())
            bound = self.gain * (dist - d_min) + self.bound_relaxation
            bounds.append(max(bound, RELAXED_SLACK_M) if self.relaxed else bound)
        if not rows:
            return mink.limits.Constraint()
        return mink.limits.Constraint(G=np.array(rows), h=np.array(bounds))


class FloorLimit(mink.Limit):
    """Keep every robot geom at least ``minimum_distance_from_floor`` [m] above a flat floor.

    The same velocity damper as :class:`CollisionLimit` on the height ``z`` of each geom's
    lowest point (sphere, capsule, box and cylinder exactly, other shapes by their bounding
    sphere), computed for all geoms at once: one IK step may lower that point by at most
    ``gain (z - d_min)``, and only geoms lower than ``detection_m`` enter the QP.

    Args:
        model: The robot in its scene.
        geoms: Robot geoms to keep up.
        floor_z: Height of the floor plane [m].
        minimum_distance_from_floor: ``d_min`` [m] (negative: that much below is allowed).
        detection_m: Height under which a geom enters the QP [m].
        gain: Fraction of the clearance one step may close [-].
    """

    def __init__(self, model: mujoco.MjModel, geoms: list[int], floor_z: float = 0.0,
                 minimum_distance_from_floor: float = 0.0, detection_m: float = 0.05,
                 gain: float = 0.85) -> None:  # fmt: skip
        self.model = model
        self.geoms = np.array(geoms, dtype=int)
        self.floor_z = floor_z
        self.d_min = minimum_distance_from_floor
        self.detection_m = detection_m
        self.gain = gain
        self.held_bodies: frozenset[int] = frozenset()
        self._jacp = np.zeros((3, model.nv))
        t = model.geom_type[self.geoms]
        self._kind = np.select(
            [t == mujoco.mjtGeom.mjGEOM_SPHERE, t == mujoco.mjtGeom.mjGEOM_CAPSULE,
             t == mujoco.mjtGeom.mjGEOM_BOX, t == mujoco.mjtGeom.mjGEOM_CYLINDER],
            [0, 1, 2, 3], 4)  # fmt: skip
        self._size = model.geom_size[self.geoms]
        self._rbound = model.geom_rbound[self.geoms]

    def lowest_points(self, data: mujoco.MjData, which: np.ndarray | None = None
                      ) -> np.ndarray:  # fmt: skip
        """World positions ``(G, 3)`` [m] of each geom's lowest point (``which``: indices
        into the limit's geoms, default all)."""
        sel = np.arange(len(self.geoms)) if which is None else which
        geoms = self.geoms[sel]
        c = data.geom_xpos[geoms]
        rot = data.geom_xmat[geoms].reshape(-1, 3, 3)
        size, kind, rbound = self._size[sel], self._kind[sel], self._rbound[sel]
        axis = rot[:, :, 2]
        down = -np.sign(axis[:, 2:3])  # the end of the axis that points down
        p = c.copy()
        # capsule and cylinder: the lower end of the axis
        cap = (kind == 1) | (kind == 3)
        p[cap] += down[cap] * size[cap, 1:2] * axis[cap]
        p[kind == 1, 2] -= size[kind == 1, 0]
        p[kind == 0, 2] -= size[kind == 0, 0]
        cyl = kind == 3  # the rim point of the lower cap furthest down
        if cyl.any():
            radial = -(np.eye(3)[2] - axis[cyl, 2:3] * axis[cyl])
            n = np.linalg.norm(radial, axis=1, keepdims=True)
            p[cyl] += np.where(n > 1e-9, radial / np.maximum(n, 1e-12), 0.0) * size[cyl, :1]
        box = kind == 2
        if box.any():
            sign = -np.sign(rot[box, 2, :])  # (B, 3): each box axis towards the floor
            p[box] += np.einsum("bij,bj->bi", rot[box], sign * size[box])
        other = kind == 4
        p[other, 2] -= rbound[other]
        return p

    def compute_qp_inequalities(self, configuration: mink.Configuration, dt: float
                                ) -> mink.limits.Constraint:  # fmt: skip
        model, data = self.model, configuration.data
        # a geom whose bounding sphere clears the detection height needs no exact point
        low = np.flatnonzero(
            data.geom_xpos[self.geoms, 2] - self._rbound < self.floor_z + self.detection_m
        )
        if not low.size:
            return mink.limits.Constraint()
        pts = self.lowest_points(data, low)
        z = pts[:, 2] - self.floor_z
        rows, bounds = [], []
        for i in np.flatnonzero(z < self.detection_m):
            body = int(model.geom_bodyid[self.geoms[low[i]]])
            if body in self.held_bodies:
                continue
            mujoco.mj_jac(model, data, self._jacp, None, pts[i], body)
            rows.append(-self._jacp[2].copy())
            bounds.append(self.gain * (z[i] - self.d_min))
        if not rows:
            return mink.limits.Constraint()
        return mink.limits.Constraint(G=np.array(rows), h=np.array(bounds))


def self_collision_pairs(model: mujoco.MjModel) -> list[tuple[int, int]]:
    """Robot collision geom pairs MuJoCo would test for contact: contype/conaffinity match,
    different bodies, not parent and child, not excluded in the MJCF, and apart at home."""
    geoms = [int(g) for g in GeomClasses(model).robot]
    body = model.geom_bodyid
    parent = model.body_parentid
    excluded = set(int(s) for s in model.exclude_signature)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, home_key_id(model))
    mujoco.mj_forward(model, data)
    pairs = []
    for i, a in enumerate(geoms):
        for b in geoms[i + 1 :]:
            ba, bb = int(body[a]), int(body[b])
            if ba == bb or parent[ba] == bb or parent[bb] == ba:
                continue
            if not _bits_match(model, a, b):
                continue
            lo, hi = min(ba, bb), max(ba, bb)
            if (lo << 16) + hi in excluded:
                continue
            if mujoco.mj_geomDistance(model, data, a, b, 0.05, None) <= 0:
                continue  # touching at home: a limit there would make the QP infeasible
            pairs.append((a, b))
    return pairs


REACH_SAMPLES = 3000
"""Random configurations :func:`reachable_pairs` tries (MoveIt's setup assistant samples its
"never in collision" pairs the same way)."""

_REACHABLE: dict[str, list[tuple[int, int]]] = {}


def reachable_pairs(
    model: mujoco.MjModel, pairs: list[tuple[int, int]], within_m: float,
    samples: int = REACH_SAMPLES, seed: int = 0,
) -> list[tuple[int, int]]:  # fmt: skip
    """The ``pairs`` that come nearer than ``within_m`` [m] in some configuration.

    Geoms of one leg or arm that sit side by side but cannot meet within the joint ranges
    (two servos two joints apart) are always near, so a collision limit would evaluate them
    on every IK step for nothing. Each pair's smallest distance over the home pose and
    ``samples`` configurations drawn uniformly within the joint ranges of the actuated
    joints decides; the result is cached per model geometry.

    Args:
        model: The robot, joint ranges as the IK sees them.
        pairs: Candidate geom pairs.
        within_m: Keep a pair that comes this near [m] (the IK's margin plus some slack).
        samples: Random configurations.
        seed: Of the sampler, so the selection is reproducible.
    """
    if not pairs:
        return []
    key = _digest(model, pairs, within_m, samples, seed)
    if key not in _REACHABLE:
        _REACHABLE[key] = _sample_reach(model, np.array(pairs), within_m, samples,
                                        np.random.default_rng(seed))  # fmt: skip
    return list(_REACHABLE[key])


def _sample_reach(model: mujoco.MjModel, pairs: np.ndarray, within_m: float, samples: int,
                  rng: np.random.Generator) -> list[tuple[int, int]]:  # fmt: skip
    data = mujoco.MjData(model)
    jnt = model.actuator_trnid[:, 0]
    adr = model.jnt_qposadr[jnt]
    lo, hi = model.jnt_range[jnt].T
    rsum = model.geom_rbound[pairs[:, 0]] + model.geom_rbound[pairs[:, 1]]
    near = np.zeros(len(pairs), dtype=bool)
    home = model.key_qpos[home_key_id(model)]
    for s in range(samples + 1):
        data.qpos[:] = home
        if s:
            data.qpos[adr] = rng.uniform(lo, hi)
        mujoco.mj_kinematics(model, data)
        gap = data.geom_xpos[pairs[:, 0]] - data.geom_xpos[pairs[:, 1]]
        sphere = np.sqrt(np.einsum("ij,ij->i", gap, gap)) - rsum  # a lower bound
        for i in np.flatnonzero(~near & (sphere < within_m)):
            near[i] = mujoco.mj_geomDistance(model, data, *pairs[i], within_m, None) < within_m
        if near.all():
            break
    return [(int(a), int(b)) for a, b in pairs[near]]


def _digest(model: mujoco.MjModel, pairs: list[tuple[int, int]], *extra: float) -> str:
    h = hashlib.sha1(repr((pairs, extra)).encode())
    for arr in (model.geom_type, model.geom_size, model.geom_pos, model.geom_quat,
                model.geom_bodyid, model.body_pos, model.body_quat, model.body_parentid,
                model.jnt_type, model.jnt_axis, model.jnt_pos, model.jnt_range,
                model.actuator_trnid, model.key_qpos):  # fmt: skip
        h.update(np.ascontiguousarray(arr).tobytes())
    return h.hexdigest()


def floor_pairs(model: mujoco.MjModel) -> list[tuple[int, int]]:
    """(robot collision geom, floor geom) pairs whose contact bits let them touch."""
    classes = GeomClasses(model)
    return [(int(a), int(b)) for a in classes.robot for b in classes.floor
            if _bits_match(model, int(a), int(b))]  # fmt: skip


def flat_floor_z(model: mujoco.MjModel, floor_geoms: list[int]) -> float | None:
    """Height [m] of the floor when it is one horizontal plane, else None."""
    if len(floor_geoms) != 1:
        return None
    g = floor_geoms[0]
    if model.geom_type[g] != mujoco.mjtGeom.mjGEOM_PLANE or model.geom_bodyid[g] != 0:
        return None
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    if data.geom_xmat[g][8] < 1 - 1e-9:  # its normal is not +z
        return None
    return float(data.geom_xpos[g][2])


def _bits_match(model: mujoco.MjModel, a: int, b: int) -> bool:
    return bool(model.geom_contype[a] & model.geom_conaffinity[b]
                or model.geom_contype[b] & model.geom_conaffinity[a])  # fmt: skip
