"""Static balance on a flat floor: the support polygon, the centre of mass and of pressure.

A robot standing on a floor can hold a pose while the ground projection of its whole-body
centre of mass (CoM) lies inside the support polygon, the convex hull of its floor contacts;
in motion the centre of pressure (CoP, where the floor's normal forces act on average) takes
that role: when it reaches the polygon's edge the feet start to roll over that edge. The
margin of a point is its signed distance to the polygon's boundary [m]: positive inside,
negative outside.

Two sources of the polygon: the contacts MuJoCo reports in physics
(:func:`floor_contacts`), and, for a kinematic pose without contacts, the points of the foot
geoms standing within a centimetre of the floor (:func:`foot_floor_points`).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from sim.env import GeomClasses

FOOT_DOWN_M = 0.01
"""A foot whose lowest point is this near the floor [m] stands on it in a kinematic pose (the
retargeting's floor is fitted to a few millimetres; physics settles the rest)."""

TOUCH_HEIGHT_M = 0.003
"""Points of a standing foot this near its lowest point [m] are the ones it stands on."""


def convex_hull(points: np.ndarray) -> np.ndarray:
    """Vertices ``(H, 2)`` of the convex hull of ``points`` ``(N, 2)``, counter-clockwise
    (Andrew's monotone chain); collinear and repeated points are dropped."""
    pts = np.unique(np.round(np.asarray(points, float).reshape(-1, 2), 9), axis=0)
    if len(pts) < 3:
        return pts

    def cross(o: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
        return float((a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]))

    lower: list[np.ndarray] = []
    upper: list[np.ndarray] = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    for p in pts[::-1]:
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1])


def margin(point: np.ndarray, hull: np.ndarray) -> float:
    """Signed distance [m] of ``point`` ``(2,)`` to the boundary of ``hull`` ``(H, 2)``
    (counter-clockwise, :func:`convex_hull`): positive inside, negative outside; a hull of
    one or two points has no inside (minus the distance to it); NaN for no hull."""
    if len(hull) == 0:
        return float("nan")
    p = np.asarray(point, float)[:2]
    if len(hull) == 1:
        return -float(np.linalg.norm(p - hull[0]))
    a = hull
    b = np.roll(hull, -1, axis=0)
    ab = b - a
    t = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.einsum("ij,ij->i", ab, ab), 0.0, 1.0)
    dist = float(np.min(np.linalg.norm(a + t[:, None] * ab - p, axis=1)))
    if len(hull) == 2:
        return -dist
    inside = np.all(ab[:, 0] * (p[1] - a[:, 1]) - ab[:, 1] * (p[0] - a[:, 0]) >= 0)
    return dist if inside else -dist


@dataclass(frozen=True)
class FloorContacts:
    """The robot's contacts with the floor at one instant.

    Attributes:
        points: ``(K, 3)`` contact points in the world [m].
        normal_force: ``(K,)`` normal force of each [N].
        geoms: ``(K,)`` the robot geom of each.
    """

    points: np.ndarray
    normal_force: np.ndarray
    geoms: np.ndarray

    def centre_of_pressure(self) -> np.ndarray | None:
        """Force-weighted mean of the points ``(2,)`` [m]; None without force."""
        total = float(self.normal_force.sum())
        if total <= 0:
            return None
        return np.asarray(self.normal_force @ self.points[:, :2] / total)


def floor_contacts(model: mujoco.MjModel, data: mujoco.MjData, classes: GeomClasses
                   ) -> FloorContacts:  # fmt: skip
    """The active robot-floor contacts in ``data`` (after a step or ``mj_forward``)."""
    pts: list[np.ndarray] = []
    force: list[float] = []
    geoms: list[int] = []
    f6 = np.zeros(6)
    for i in range(data.ncon):
        c = data.contact[i]
        if c.dist > 0:
            continue
        g1, g2 = int(c.geom1), int(c.geom2)
        if classes.is_floor[g1] and classes.is_robot[g2]:
            g = g2
        elif classes.is_floor[g2] and classes.is_robot[g1]:
            g = g1
        else:
            continue
        mujoco.mj_contactForce(model, data, i, f6)
        pts.append(c.pos.copy())
        force.append(abs(float(f6[0])))
        geoms.append(g)
    return FloorContacts(np.array(pts).reshape(-1, 3), np.array(force), np.array(geoms, int))


def whole_body_com(data: mujoco.MjData, base_body: int) -> np.ndarray:
    """Centre of mass ``(3,)`` [m] of the robot hanging from ``base_body`` (its subtree)."""
    return np.asarray(data.subtree_com[base_body].copy())


def foot_floor_points(model: mujoco.MjModel, data: mujoco.MjData, geoms: list[int],
                      down_m: float = FOOT_DOWN_M, height_m: float = TOUCH_HEIGHT_M
                      ) -> np.ndarray:  # fmt: skip
    """Points ``(K, 3)`` [m] the foot geoms stand on: of each geom whose lowest point is
    within ``down_m`` of the floor (z = 0), the points within ``height_m`` of that lowest one,
    from a box's corners, a sphere's lowest point, a capsule's two end caps' lowest points."""
    out: list[np.ndarray] = []
    for g in geoms:
        pts = _bottom_points(model, data, g)
        low = min(float(p[2]) for p in pts)
        if low <= down_m:
            out.extend(p for p in pts if p[2] <= low + height_m)
    return np.array(out).reshape(-1, 3)


def sole_points(model: mujoco.MjModel, data: mujoco.MjData, geoms: list[int],
                height_m: float = TOUCH_HEIGHT_M) -> np.ndarray:  # fmt: skip
    """Points ``(K, 3)`` [m] each of the ``geoms`` would stand on, wherever its floor is: the
    points within ``height_m`` of its own lowest one (as :func:`foot_floor_points`)."""
    return foot_floor_points(model, data, geoms, down_m=np.inf, height_m=height_m)


def _bottom_points(model: mujoco.MjModel, data: mujoco.MjData, g: int) -> list[np.ndarray]:
    pos = data.geom_xpos[g]
    rot = data.geom_xmat[g].reshape(3, 3)
    size = model.geom_size[g]
    kind = model.geom_type[g]
    if kind == mujoco.mjtGeom.mjGEOM_BOX:
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        return list(pos + (signs * size) @ rot.T)
    down = np.array([0.0, 0.0, -size[0]])
    if kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
        axis = rot[:, 2] * size[1]
        return [pos + axis + down, pos - axis + down]
    return [pos + down]


def support_frames(model: mujoco.MjModel, qpos: np.ndarray, base_body: int, feet: list[int]
                   ) -> tuple[np.ndarray, list[np.ndarray], np.ndarray]:  # fmt: skip
    """For each configuration of ``qpos`` ``(F, nq)``: the whole-body CoM ``(F, 3)`` [m], the
    polygon of the ``feet`` geoms' points on the floor (:func:`convex_hull`; empty where none
    touches) and which feet touch, ``(F, len(feet))`` bool."""
    data = mujoco.MjData(model)
    com = np.empty((len(qpos), 3))
    hulls: list[np.ndarray] = []
    down = np.zeros((len(qpos), len(feet)), bool)
    for i, qp in enumerate(qpos):
        data.qpos[:] = qp
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        com[i] = whole_body_com(data, base_body)
        pts = [foot_floor_points(model, data, [g]) for g in feet]
        down[i] = [len(p) > 0 for p in pts]
        hulls.append(convex_hull(np.concatenate(pts)[:, :2]))
    return com, hulls, down


def static_margins(model: mujoco.MjModel, qpos: np.ndarray, base_body: int, feet: list[int]
                   ) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """For each configuration of ``qpos`` ``(F, nq)``: the margin [m] of the whole-body
    CoM against the polygon of the ``feet`` geoms' points on the floor (NaN where none
    touches), ``(F,)``, and which feet touch, ``(F, len(feet))`` bool."""
    com, hulls, down = support_frames(model, qpos, base_body, feet)
    return np.array([margin(c[:2], h) for c, h in zip(com, hulls, strict=True)]), down
