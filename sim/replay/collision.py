"""Collision limits of the IK: robot geoms kept apart, and off the floor.

:class:`CollisionLimit` is a velocity damper on the gap ``d`` of each geom pair nearer than a
detection distance, linearised along the contact normal ``n``: one IK step of displacement
``dq`` may close it by at most ``gain (d - d_min)``::

    -n^T (J_2 - J_1) dq <= gain (d - d_min)

so geoms approach ``d_min`` geometrically and never cross it to first order, and a pair
nearer than ``d_min`` (the linearisation creeps under a steady pull, or the clip starts
there) is pushed back out at the same rate: a pull that creeps by ``c`` per step settles
``c / gain`` inside the margin instead of in contact. Two things differ from
:class:`mink.CollisionAvoidanceLimit` (mink 1.3), whose pair handling it reuses: mink divides
the bound by the step's ``dt``, a velocity bound on what the QP treats as a displacement,
which lets a step of ``dt`` < 1 s close ``1 / dt`` times the gap and pass through; and mink
only stops a pair inside ``d_min`` from approaching, so what crept in stays
and ends in contact. Only the rows of pairs within detection distance enter the QP; the exact
distance is computed only for pairs whose bounding spheres come that near and that the
stance pins do not both hold (a numpy cut over all pairs at once).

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

    def __init__(self, *args: object, **kwargs: object) -> None:
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]
        pairs = np.array(self.geom_id_pairs, dtype=int).reshape(-1, 2)
        self._g1, self._g2 = pairs.T
        rb = self.model.geom_rbound
        # bounding spheres (MuJoCo's mj_filterSphere); a plane or height field has none
        self._unbounded = (rb[self._g1] <= 0) | (rb[self._g2] <= 0)
        self._reach = np.where(
            self._unbounded, np.inf, rb[self._g1] + rb[self._g2] + self.collision_detection_distance
        )
        self._reach2 = self._reach**2
        self._held: frozenset[int] = frozenset()
        self._open = np.ones(len(pairs), dtype=bool)
        self._b1 = self.model.geom_bodyid[self._g1]
        self._b2 = self.model.geom_bodyid[self._g2]

    @property
    def held_bodies(self) -> frozenset[int]:
        """Bodies held in place by stance pins (see the class docstring)."""
        return self._held

    @held_bodies.setter
    def held_bodies(self, bodies: frozenset[int]) -> None:
        if bodies != self._held:
            self._held = frozenset(bodies)
            held = _body_mask(self.model, self._held)
            world_or_held = held.copy()
            world_or_held[0] = True
            self._open = ~(held[self._b1] & world_or_held[self._b2])

    def candidates(self, data: mujoco.MjData) -> np.ndarray:
        """Indices of the pairs not held whose bounding spheres come within detection
        distance (the others cannot), for the exact distance."""
        xpos = data.geom_xpos
        gap = xpos.take(self._g1, axis=0) - xpos.take(self._g2, axis=0)
        sq = gap[:, 0] ** 2 + gap[:, 1] ** 2 + gap[:, 2] ** 2
        return ((sq <= self._reach2) & self._open).nonzero()[0]

    def compute_qp_inequalities(self, configuration: mink.Configuration, dt: float
                                ) -> mink.limits.Constraint:  # fmt: skip
        model, data = self.model, configuration.data
        distmax = self.collision_detection_distance
        d_min = self.minimum_distance_from_collisions
        rows: list[np.ndarray] = []
        bounds: list[float] = []
        pairs, fromto = self.geom_id_pairs, self._fromto
        for i in self.candidates(data).tolist():
            g1, g2 = pairs[i]
            dist = mujoco.mj_geomDistance(model, data, g1, g2, distmax, fromto)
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
        self._held: frozenset[int] = frozenset()
        self._free = np.ones(len(self.geoms), dtype=bool)
        self._body = model.geom_bodyid[self.geoms].astype(int)
        self._jacp = np.zeros((3, model.nv))
        # the lowest point of geom g is c + R (-sign(R[2]) * axial) + radial * u - (0, 0, drop)
        # with u the unit horizontal direction of its axis' downward tilt: a box reaches
        # down along every axis, a capsule or cylinder along its axis (plus the cylinder's
        # rim), a sphere (and any other shape, by its bounding sphere) straight down
        t = model.geom_type[self.geoms]
        size = model.geom_size[self.geoms]
        box = t == mujoco.mjtGeom.mjGEOM_BOX
        tube = (t == mujoco.mjtGeom.mjGEOM_CAPSULE) | (t == mujoco.mjtGeom.mjGEOM_CYLINDER)
        self._axial = np.where(box[:, None], size, 0.0)
        self._axial[tube, 2] = size[tube, 1]
        self._radial = np.where(t == mujoco.mjtGeom.mjGEOM_CYLINDER, size[:, 0], 0.0)
        round_end = (t == mujoco.mjtGeom.mjGEOM_SPHERE) | (t == mujoco.mjtGeom.mjGEOM_CAPSULE)
        self._drop = np.select([round_end, box | tube], [size[:, 0], 0.0],
                               model.geom_rbound[self.geoms])  # fmt: skip
        self._any_radial = bool(self._radial.any())

    @property
    def held_bodies(self) -> frozenset[int]:
        """Bodies held by stance pins: their geoms are left to the pins."""
        return self._held

    @held_bodies.setter
    def held_bodies(self, bodies: frozenset[int]) -> None:
        if bodies != self._held:
            self._held = frozenset(bodies)
            self._free = ~_body_mask(self.model, self._held)[self._body]

    def lowest_points(self, data: mujoco.MjData, which: np.ndarray | None = None
                      ) -> np.ndarray:  # fmt: skip
        """World positions ``(G, 3)`` [m] of each geom's lowest point (``which``: indices
        into the limit's geoms, default all)."""
        sel = np.arange(len(self.geoms)) if which is None else which
        geoms = self.geoms.take(sel)
        rot = data.geom_xmat.take(geoms, axis=0).reshape(-1, 3, 3)
        down = -np.sign(rot[:, 2, :]) * self._axial.take(sel, axis=0)  # (G, 3), local
        p = data.geom_xpos.take(geoms, axis=0) + np.matmul(rot, down[:, :, None])[:, :, 0]
        p[:, 2] -= self._drop.take(sel)
        if self._any_radial:
            axis = rot[:, :, 2]
            u = axis * axis[:, 2:3]
            u[:, 2] -= 1.0  # -(e_z - a_z a): horizontal, towards where the axis dips
            n = np.linalg.norm(u, axis=1, keepdims=True)
            p += np.where(n > 1e-9, u / np.maximum(n, 1e-12), 0.0) * self._radial.take(sel)[:, None]
        return p

    def compute_qp_inequalities(self, configuration: mink.Configuration, dt: float
                                ) -> mink.limits.Constraint:  # fmt: skip
        model, data = self.model, configuration.data
        pts = self.lowest_points(data)
        z = pts[:, 2] - self.floor_z
        near = ((z < self.detection_m) & self._free).nonzero()[0]  # held: the pins' business
        if not near.size:
            return mink.limits.Constraint()
        G = np.empty((len(near), model.nv))
        jacp = self._jacp
        for r, i in enumerate(near.tolist()):
            mujoco.mj_jac(model, data, jacp, None, pts[i], self._body[i])
            G[r] = -jacp[2]
        return mink.limits.Constraint(G=G, h=self.gain * (z.take(near) - self.d_min))


def _body_mask(model: mujoco.MjModel, bodies: frozenset[int]) -> np.ndarray:
    """``(nbody,)`` True on ``bodies``."""
    mask = np.zeros(model.nbody, dtype=bool)
    mask[list(bodies)] = True
    return mask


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
    """The ``pairs`` that can come nearer than ``within_m`` [m].

    Geoms of one leg or arm that sit side by side but cannot meet within the joint ranges
    (two servos two joints apart) are always near, so a collision limit would evaluate them
    on every IK step for nothing. For a pair along one chain of the kinematic tree (one body
    an ancestor of the other) its smallest distance over the home pose and ``samples``
    configurations drawn uniformly within the joint ranges of the actuated joints decides.
    A pair on two branches (an arm and a leg, two legs) that no sample brings near is searched
    for further: the few joints between geoms along one chain are well covered by the
    samples, but two limbs meet only where both turn towards each other, which uniform
    samples over all joints rarely draw, so Gauss-Newton steps on the pair's distance start
    from the sample whose bounding spheres come nearest. The result is cached per model
    geometry.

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


def _on_one_chain(model: mujoco.MjModel, g1: int, g2: int) -> bool:
    """Whether one geom's body is an ancestor of the other's."""
    a, b = int(model.geom_bodyid[g1]), int(model.geom_bodyid[g2])

    def ancestors(body: int) -> set[int]:
        out = {body}
        while body:
            body = int(model.body_parentid[body])
            out.add(body)
        return out

    return a in ancestors(b) or b in ancestors(a)


def _sample_reach(model: mujoco.MjModel, pairs: np.ndarray, within_m: float, samples: int,
                  rng: np.random.Generator) -> list[tuple[int, int]]:  # fmt: skip
    """Pairs nearer than ``within_m`` at home or in one of ``samples`` random configurations.

    The poses of the pairs' geoms in every configuration are computed first, so the bounding
    spheres cut all (configuration, pair) combinations at once; the exact distance is then
    measured only where the spheres come that near, nearest first, with the two geoms put in
    their poses of that configuration (the distance depends on nothing else), until each
    pair is found near or has no such configuration left.
    """
    data = mujoco.MjData(model)
    jnt = model.actuator_trnid[:, 0]
    adr = model.jnt_qposadr[jnt]
    lo, hi = model.jnt_range[jnt].T
    qs = np.tile(model.key_qpos[home_key_id(model)], (samples + 1, 1))
    qs[1:, adr] = rng.uniform(lo, hi, size=(samples, len(adr)))
    xpos = np.empty((samples + 1, model.ngeom, 3))
    xmat = np.empty((samples + 1, model.ngeom, 9))
    for s in range(samples + 1):
        data.qpos[:] = qs[s]
        mujoco.mj_kinematics(model, data)
        xpos[s] = data.geom_xpos
        xmat[s] = data.geom_xmat
    geoms, inv = np.unique(pairs, return_inverse=True)
    i1, i2 = inv.reshape(-1, 2).T
    xpos = np.ascontiguousarray(xpos[:, geoms].transpose(1, 0, 2))  # (G, S+1, 3): per geom
    xmat = np.ascontiguousarray(xmat[:, geoms].transpose(1, 0, 2))
    rb = model.geom_rbound[geoms]
    near = np.zeros(len(pairs), dtype=bool)
    nearest = np.zeros(len(pairs), dtype=int)  # the sample whose spheres come nearest
    for p in range(len(pairs)):
        a, b, ga, gb = int(pairs[p, 0]), int(pairs[p, 1]), i1[p], i2[p]
        d = xpos[ga] - xpos[gb]
        gap = np.sqrt(np.einsum("ij,ij->i", d, d)) - (rb[ga] + rb[gb])  # (S+1,) lower bounds
        nearest[p] = int(np.argmin(gap))
        maybe = np.flatnonzero(gap < within_m)
        for s in maybe[np.argsort(gap[maybe])]:
            data.geom_xpos[a], data.geom_xmat[a] = xpos[ga, s], xmat[ga, s]
            data.geom_xpos[b], data.geom_xmat[b] = xpos[gb, s], xmat[gb, s]
            if mujoco.mj_geomDistance(model, data, a, b, within_m, None) < within_m:
                near[p] = True
                break
    for k in np.flatnonzero(~near).tolist():  # two limbs meet where both turn to each other
        if not _on_one_chain(model, int(pairs[k, 0]), int(pairs[k, 1])):
            near[k] = _descend(model, data, qs[nearest[k]], pairs[k], within_m)
    return [(int(a), int(b)) for a, b in pairs[near]]


def _descend(model: mujoco.MjModel, data: mujoco.MjData, q0: np.ndarray, pair: np.ndarray,
             within_m: float, steps: int = 15, max_turn: float = 0.3) -> bool:  # fmt: skip
    """Whether Gauss-Newton steps on the distance of ``pair`` over the actuated joints,
    within their ranges and from ``q0``, bring it nearer than ``within_m`` [m] before they
    stop gaining a millimetre a step."""
    jnt = model.actuator_trnid[:, 0]
    adr, dof = model.jnt_qposadr[jnt], model.jnt_dofadr[jnt]
    lo, hi = model.jnt_range[jnt].T
    a, b = int(pair[0]), int(pair[1])
    fromto = np.zeros(6)
    ja, jb = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    data.qpos[:] = q0
    last = np.inf
    for _ in range(steps):
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        dist = mujoco.mj_geomDistance(model, data, a, b, 10.0, fromto)
        if dist < within_m:
            return True
        if dist > last - 1e-3:  # stalled: a local minimum, or the joint ranges in the way
            return False
        last = dist
        n = fromto[3:] - fromto[:3]
        if mujoco.mju_normalize3(n) < 1e-12:
            return False
        mujoco.mj_jac(model, data, ja, None, fromto[:3], model.geom_bodyid[a])
        mujoco.mj_jac(model, data, jb, None, fromto[3:], model.geom_bodyid[b])
        grad = (n @ (jb - ja))[dof]  # d dist / d q
        g2 = float(grad @ grad)
        if g2 < 1e-12:
            return False
        dq = -(dist - 0.5 * within_m) / g2 * grad
        dq *= min(1.0, max_turn / float(np.abs(dq).max()))
        data.qpos[adr] = np.clip(data.qpos[adr] + dq, lo, hi)
    return False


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
