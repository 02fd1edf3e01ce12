"""Environment features of the arm: pure functions of ``(model, data)`` at the control rate.

For every moving link of the robot (a body with colliding geoms) the signed distance to the
nearest obstacle geom, the unit direction from the link's nearest point towards it and that
point itself (where on the link the obstacle is closest), all in the robot base frame, from
:func:`mujoco.mj_geomDistance`; and the goal offset (goal minus end effector) in the base frame.
Distances are capped at ``distmax``; beyond it the direction and the point are 0, so "nothing
near" is one well-defined input value.

A bounding-sphere test (``geom_rbound``) skips geom pairs that cannot be within ``distmax``,
which keeps the cost per step proportional to the obstacles actually near the arm.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from robopfnn.errors import ConfigError
from sim import robot as robotlib
from sim.env import GeomClasses


@dataclass(frozen=True)
class ArmFeatureSpec:
    """Which ids the feature functions read, resolved once per compiled model.

    Attributes:
        link_bodies: Body id of each link, ``(L,)``.
        link_names: Body name of each link.
        link_geoms: Colliding geom ids of each link.
        obstacle_geoms: Obstacle geom ids, ``(K,)``.
        base_body: Body the base frame is attached to.
        ee_site: End-effector site id.
        goal_site: Goal site id.
        distmax: Distance cap [m].
    """

    link_bodies: tuple[int, ...]
    link_names: tuple[str, ...]
    link_geoms: tuple[tuple[int, ...], ...]
    obstacle_geoms: tuple[int, ...]
    base_body: int
    ee_site: int
    goal_site: int
    distmax: float

    @property
    def n_links(self) -> int:
        return len(self.link_bodies)


def arm_feature_spec(model: mujoco.MjModel, distmax: float = 0.25) -> ArmFeatureSpec:
    """Resolve links, obstacles, base, end effector and goal of an arm scene."""
    classes = GeomClasses(model)
    bodies: dict[int, list[int]] = {}
    for g in classes.robot:
        bodies.setdefault(int(model.geom_bodyid[g]), []).append(int(g))
    ee = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, robotlib.EE_SITE)
    goal = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, robotlib.GOAL_SITE)
    if ee < 0 or goal < 0:
        raise ConfigError(f"arm scene needs sites {robotlib.EE_SITE!r} and {robotlib.GOAL_SITE!r}")
    if not bodies:
        raise ConfigError("arm scene has no moving colliding geoms")
    order = sorted(bodies)
    return ArmFeatureSpec(
        link_bodies=tuple(order),
        link_names=tuple(
            mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) or str(b) for b in order
        ),
        link_geoms=tuple(tuple(bodies[b]) for b in order),
        obstacle_geoms=tuple(int(g) for g in classes.obstacle),
        base_body=int(model.body_rootid[model.site_bodyid[ee]]),
        ee_site=int(ee),
        goal_site=int(goal),
        distmax=float(distmax),
    )


def base_frame(data: mujoco.MjData, spec: ArmFeatureSpec) -> tuple[np.ndarray, np.ndarray]:
    """Base position ``(3,)`` [m] and rotation ``(3, 3)`` (columns = base axes in world)."""
    return data.xpos[spec.base_body], data.xmat[spec.base_body].reshape(3, 3)


def link_obstacle_features(
    model: mujoco.MjModel, data: mujoco.MjData, spec: ArmFeatureSpec
) -> tuple[np.ndarray, np.ndarray]:
    """Per link, the distance and direction to the nearest obstacle (the first two results of
    :func:`link_obstacle_geometry`)."""
    dist, direc, _ = link_obstacle_geometry(model, data, spec)
    return dist, direc


def link_obstacle_geometry(
    model: mujoco.MjModel, data: mujoco.MjData, spec: ArmFeatureSpec
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per link, the distance and direction to the nearest obstacle and the link's point
    nearest to it.

    Needs ``data`` after kinematics (``mj_kinematics`` or ``mj_forward``).

    Returns:
        dist: ``(L,)`` signed distance [m], capped at ``spec.distmax`` (negative = penetrating).
        direction: ``(L, 3)`` unit vectors in the base frame from the link towards the obstacle;
            zero where ``dist`` is at the cap.
        point: ``(L, 3)`` the link's nearest point (on its surface) in the base frame [m],
            so ``point + dist * direction`` is the obstacle's nearest point; zero where
            ``dist`` is at the cap.
    """
    L = spec.n_links
    dist = np.full(L, spec.distmax)
    direc = np.zeros((L, 3))
    point = np.zeros((L, 3))
    if not spec.obstacle_geoms:
        return dist, direc, point
    pos, rot = base_frame(data, spec)
    fromto = np.zeros(6)
    obs = np.asarray(spec.obstacle_geoms)
    obs_c = data.geom_xpos[obs]
    obs_r = model.geom_rbound[obs]
    for i, geoms in enumerate(spec.link_geoms):
        best = spec.distmax
        best_vec = None
        best_from = None
        for g in geoms:
            lower = np.linalg.norm(obs_c - data.geom_xpos[g], axis=1) - obs_r - model.geom_rbound[g]
            for k in np.flatnonzero(lower < best):
                d = mujoco.mj_geomDistance(model, data, g, int(obs[k]), spec.distmax, fromto)
                if d < best:
                    best = d
                    best_vec = fromto[3:] - fromto[:3]
                    best_from = fromto[:3].copy()
        dist[i] = best
        if best_from is not None:
            point[i] = rot.T @ (best_from - pos)
        if best_vec is not None:
            n = float(np.linalg.norm(best_vec))
            if n > 1e-9:
                # fromto runs link -> obstacle; if penetrating, it points out of the obstacle
                direc[i] = rot.T @ (best_vec / n) * (1.0 if best >= 0 else -1.0)
    return dist, direc, point


def link_distance_jacobian(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    spec: ArmFeatureSpec,
    geometry: tuple[np.ndarray, np.ndarray, np.ndarray],
    dofs: np.ndarray | None = None,
) -> np.ndarray:
    """Per link, how its obstacle distance changes with the joints: ``(L, len(dofs))``.

    Row ``i`` is ``-n_i^T J_p(p_i)`` (``p_i`` the link's nearest point, ``n_i`` the unit vector
    from it to the obstacle, ``J_p`` the positional Jacobian of the link's body at that point),
    so ``row @ dq`` is the rate at which the distance grows. Rows of links at least
    ``spec.distmax`` from every obstacle are zero. Needs ``data`` after kinematics
    (runs ``mj_comPos`` on it).

    Args:
        geometry: :func:`link_obstacle_geometry`'s result for this ``data``.
        dofs: Dof indices of the columns (default all ``model.nv``).
    """
    dist, direc, point = geometry
    cols = np.arange(model.nv) if dofs is None else np.asarray(dofs)
    jac = np.zeros((spec.n_links, len(cols)))
    pos, rot = base_frame(data, spec)
    jacp = np.zeros((3, model.nv))
    near = np.flatnonzero(dist < spec.distmax)
    if len(near):
        mujoco.mj_comPos(model, data)  # mj_jac reads cdof, which kinematics alone leaves stale
    for i in near:
        mujoco.mj_jac(model, data, jacp, None, pos + rot @ point[i], spec.link_bodies[i])
        jac[i] = -(rot @ direc[i]) @ jacp[:, cols]
    return jac


def ee_position(data: mujoco.MjData, spec: ArmFeatureSpec) -> np.ndarray:
    """End-effector position in the base frame, ``(3,)`` [m]."""
    pos, rot = base_frame(data, spec)
    return rot.T @ (data.site_xpos[spec.ee_site] - pos)


def goal_world(data: mujoco.MjData, spec: ArmFeatureSpec) -> np.ndarray:
    """Goal position in the world frame, ``(3,)`` [m] (from the goal site)."""
    return data.site_xpos[spec.goal_site].copy()


def place_goal(
    model: mujoco.MjModel,
    spec: ArmFeatureSpec,
    goal: np.ndarray,
    data: mujoco.MjData | None = None,
) -> None:
    """Put the goal site at ``goal`` ``(3,)`` [m, world frame], where :func:`goal_world` and
    :func:`goal_offset` read it.

    The goal of a robot scene is a mocap body carrying the site at its origin
    (:func:`sim.scene.build_spec`): its model position (where a reset puts it) and every
    keyframe's move, and in ``data`` (the running state, if given) its mocap position, with
    the kinematics rerun so that the site is there now. A scene without that body has the site
    in the world body: its position moves.
    """
    g = np.asarray(goal, dtype=float)
    body = int(model.site_bodyid[spec.goal_site])
    mocap = int(model.body_mocapid[body])
    if mocap < 0:
        model.site_pos[spec.goal_site] = g
    else:
        model.body_pos[body] = g
        model.key_mpos[:, 3 * mocap : 3 * mocap + 3] = g  # (nkey, 3 nmocap)
        if data is not None:
            data.mocap_pos[mocap] = g
    if data is not None:
        mujoco.mj_kinematics(model, data)


def goal_offset(data: mujoco.MjData, spec: ArmFeatureSpec) -> np.ndarray:
    """Goal minus end effector, in the base frame, ``(3,)`` [m]."""
    _, rot = base_frame(data, spec)
    return rot.T @ (data.site_xpos[spec.goal_site] - data.site_xpos[spec.ee_site])


def min_clearance(dist: np.ndarray) -> float:
    """Smallest link-obstacle distance of one feature evaluation [m]."""
    return float(dist.min()) if dist.size else float("inf")
