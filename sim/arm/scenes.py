"""Seeded random obstacle scenes for the arm (:class:`sim.scene.Scene`).

:func:`random_scene` draws a goal by sampling a collision-free joint configuration and taking
its end-effector position (so every goal is reachable), then places obstacles (boxes,
cylinders, spheres; count and size ranges from :class:`SceneConfig`) partly across the straight
path from start to goal, rejecting any that come within ``clearance_m`` of the robot at the
start pose or at the goal pose, or of the goal point itself.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import mujoco
import numpy as np

from robopfnn.errors import ConfigError
from sim import robot as robotlib
from sim.env import GeomClasses, count_contacts
from sim.scene import (
    ALL_KINDS,
    GEOM_TYPE,
    KINDS,
    Obstacle,
    Scene,
    SpecFactory,
    build_spec,
    default_spec_factory,
)


@dataclass(frozen=True)
class SceneConfig:
    """How random scenes are drawn.

    Attributes:
        n_obstacles: Inclusive range of the obstacle count.
        half_size: Range of obstacle half-sizes / radii [m].
        kinds: Obstacle kinds to draw from.
        radius: Range of horizontal distance of obstacle centres from the base [m].
        goal_radius: Range of horizontal distance of goals from the base [m].
        goal_height: Range of goal heights above the floor [m].
        min_goal_travel: Minimum distance from the start end effector to the goal [m].
        clearance_m: Minimum gap between obstacles and the robot at start and goal poses and
            between obstacles and the goal point [m].
        on_path_fraction: Share of obstacles centred near the straight start-goal path.
        start_noise_rad: Std of Gaussian noise added to the home pose for the start [rad].
        max_tries: Attempts before giving up on a goal or an obstacle.
    """

    n_obstacles: tuple[int, int] = (3, 6)
    half_size: tuple[float, float] = (0.02, 0.05)
    kinds: tuple[str, ...] = KINDS
    radius: tuple[float, float] = (0.10, 0.35)
    goal_radius: tuple[float, float] = (0.12, 0.32)
    goal_height: tuple[float, float] = (0.06, 0.35)
    min_goal_travel: float = 0.10
    clearance_m: float = 0.03
    on_path_fraction: float = 0.5
    start_noise_rad: float = 0.0
    max_tries: int = 200

    def __post_init__(self) -> None:
        lo, hi = self.n_obstacles
        if not 0 <= lo <= hi:
            raise ConfigError(f"obstacle count range {self.n_obstacles} is not 0 <= lo <= hi")
        if not 0 < self.half_size[0] <= self.half_size[1]:
            raise ConfigError(f"obstacle size range {self.half_size} is not 0 < lo <= hi")
        bad = [k for k in self.kinds if k not in KINDS]
        if bad or not self.kinds:
            raise ConfigError(f"obstacle kinds {self.kinds} must be a non-empty subset of {KINDS}")


_PROBE_Z = -10.0  # parked probes sit far below the floor (floor and obstacles never collide)


@dataclass
class _Checker:
    """Kinematic model of the robot with one probe obstacle per kind, to test poses and
    candidate obstacles without compiling a model per candidate."""

    model: mujoco.MjModel
    data: mujoco.MjData = field(init=False)
    classes: GeomClasses = field(init=False)
    qpos_adr: np.ndarray = field(init=False)
    ee: int = field(init=False)
    probes: dict[str, int] = field(init=False)

    def __post_init__(self) -> None:
        self.data = mujoco.MjData(self.model)
        self.classes = GeomClasses(self.model)
        self.qpos_adr = self.model.jnt_qposadr[self.model.actuator_trnid[:, 0]]
        self.ee = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, robotlib.EE_SITE)
        if self.ee < 0:
            raise ConfigError(f"model has no end-effector site {robotlib.EE_SITE!r}")
        self.probes = {
            k: mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, f"_probe_{k}")
            for k in ALL_KINDS
        }

    @classmethod
    def from_spec(cls, spec: mujoco.MjSpec) -> _Checker:
        """Compile ``spec`` with parked probe geoms added (one per obstacle kind)."""
        for k in ALL_KINDS:
            g = spec.worldbody.add_geom()
            g.name = f"_probe_{k}"
            g.type = GEOM_TYPE[k]
            g.size = [0.01, 0.01, 0.01]
            g.pos = [0.0, 0.0, _PROBE_Z]
            g.group = robotlib.OBSTACLE_GROUP
            g.contype = robotlib.OBSTACLE_CONTYPE
            g.conaffinity = robotlib.OBSTACLE_CONAFFINITY
        return cls(spec.compile())

    def pose(self, q: np.ndarray) -> np.ndarray:
        """Set pose ``q``, run kinematics + collision; returns the ee position (3,)."""
        self.data.qpos[self.qpos_adr] = q
        mujoco.mj_forward(self.model, self.data)
        return self.data.site_xpos[self.ee].copy()

    def clearance(self, geoms: np.ndarray, distmax: float) -> float:
        """Smallest distance [m] between the robot (current pose) and ``geoms``."""
        best = distmax
        for g in geoms:
            for r in self.classes.robot:
                d = mujoco.mj_geomDistance(self.model, self.data, int(r), int(g), distmax, None)
                best = min(best, d)
        return best

    def obstacle_clearance(self, ob: Obstacle, q: np.ndarray, distmax: float) -> float:
        """Smallest robot distance [m] to obstacle ``ob`` with the robot at pose ``q``."""
        g = self.probes[ob.kind]
        m = self.model
        m.geom_pos[g] = ob.pos
        m.geom_quat[g] = [math.cos(ob.yaw / 2), 0.0, 0.0, math.sin(ob.yaw / 2)]
        m.geom_size[g] = ob.size
        m.geom_aabb[g] = [0.0, 0.0, 0.0, *_half_extents(ob)]
        m.geom_rbound[g] = _bounding_radius(ob)
        try:
            self.data.qpos[self.qpos_adr] = q
            mujoco.mj_kinematics(m, self.data)
            # world geoms are static: kinematics leaves their orientation as compiled
            self.data.geom_xpos[g] = ob.pos
            mujoco.mju_quat2Mat(self.data.geom_xmat[g], m.geom_quat[g])
            return self.clearance(np.array([g]), distmax)
        finally:
            m.geom_pos[g] = [0.0, 0.0, _PROBE_Z]


def _half_extents(ob: Obstacle) -> tuple[float, float, float]:
    """Half extents [m] of ``ob``'s bounding box in its own frame (MuJoCo's ``geom_aabb``)."""
    s = ob.size
    return {
        "box": (s[0], s[1], s[2]),
        "cylinder": (s[0], s[0], s[1]),
        "sphere": (s[0], s[0], s[0]),
        "capsule": (s[0], s[0], s[1] + s[0]),
    }[ob.kind]


def _bounding_radius(ob: Obstacle) -> float:
    """Radius [m] of ``ob``'s bounding sphere about its centre (MuJoCo's ``geom_rbound``)."""
    s = ob.size
    return {
        "box": math.sqrt(s[0] ** 2 + s[1] ** 2 + s[2] ** 2),
        "cylinder": math.hypot(s[0], s[1]),
        "sphere": s[0],
        "capsule": s[0] + s[1],
    }[ob.kind]


def arm_joint_mask(model: mujoco.MjModel, ee_site: int) -> np.ndarray:
    """``(nu,)`` bool: actuated hinge joints that move the end-effector site (not the gripper)."""
    chain = set()
    b = int(model.site_bodyid[ee_site])
    while b > 0:
        chain.add(b)
        b = int(model.body_parentid[b])
    jnt = model.actuator_trnid[:, 0]
    return np.array(
        [
            model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE and int(model.jnt_bodyid[j]) in chain
            for j in jnt
        ]
    )


def _home_q(model: mujoco.MjModel) -> np.ndarray:
    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, robotlib.HOME_KEY)
    qpos = model.key_qpos[key] if key >= 0 else model.qpos0
    return np.array(qpos[model.jnt_qposadr[model.actuator_trnid[:, 0]]], dtype=float)


def _draw_goal(
    chk: _Checker,
    rng: np.random.Generator,
    cfg: SceneConfig,
    ee_start: np.ndarray,
    accept: Callable[[np.ndarray], bool] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """A goal and the posture reaching it, drawn until one passes the checks (``accept``: one
    more, on the goal ``(3,)`` [m] with the checker at the posture)."""
    m = chk.model
    jnt = m.actuator_trnid[:, 0]
    lo, hi = m.jnt_range[jnt, 0], m.jnt_range[jnt, 1]
    limited = m.jnt_limited[jnt].astype(bool)
    lo = np.where(limited, lo, -np.pi)
    hi = np.where(limited, hi, np.pi)
    home = _home_q(m)
    hinge = arm_joint_mask(m, chk.ee)
    base = chk.data.xpos[m.body_rootid[m.site_bodyid[chk.ee]]].copy()
    for _ in range(cfg.max_tries):
        q = np.where(hinge, rng.uniform(lo, hi), home)  # the gripper stays at home
        ee = chk.pose(q)
        r = math.hypot(ee[0] - base[0], ee[1] - base[1])
        if not (cfg.goal_radius[0] <= r <= cfg.goal_radius[1]):
            continue
        if not (cfg.goal_height[0] <= ee[2] <= cfg.goal_height[1]):
            continue
        if np.linalg.norm(ee - ee_start) < cfg.min_goal_travel:
            continue
        c = count_contacts(chk.data, chk.classes)
        if c.floor or c.self_:
            continue
        if chk.clearance(chk.classes.floor, 0.05) < cfg.clearance_m / 2:
            continue
        if accept is not None and not accept(ee):
            continue
        return ee, q
    raise ConfigError(f"could not draw a reachable goal in {cfg.max_tries} tries")


def _draw_obstacle(
    rng: np.random.Generator,
    cfg: SceneConfig,
    ee_start: np.ndarray,
    goal: np.ndarray,
    base: np.ndarray,
) -> Obstacle:
    kind = str(rng.choice(cfg.kinds))
    hs = rng.uniform(*cfg.half_size, size=3)
    if rng.random() < cfg.on_path_fraction:
        t = rng.uniform(0.25, 0.75)
        centre = ee_start + t * (goal - ee_start) + rng.normal(0.0, 0.04, size=3)
    else:
        ang = rng.uniform(-np.pi, np.pi)
        rad = rng.uniform(*cfg.radius)
        centre = base + np.array([rad * math.cos(ang), rad * math.sin(ang), 0.0])
        centre[2] = rng.uniform(0.0, max(cfg.goal_height[1], 0.05))
    if kind == "sphere":
        size = (float(hs[0]), 0.0, 0.0)
        centre[2] = max(centre[2], hs[0])
    elif kind == "cylinder":
        size = (float(hs[0]), float(hs[2]), 0.0)
        centre[2] = max(centre[2], hs[2])
    else:
        size = (float(hs[0]), float(hs[1]), float(hs[2]))
        centre[2] = max(centre[2], hs[2])
    yaw = round(float(rng.uniform(-np.pi, np.pi)), 4) if kind == "box" else 0.0
    return Obstacle(kind, _r3(centre), _r3(size), yaw)


def _r3(v: np.ndarray | tuple[float, ...]) -> tuple[float, float, float]:
    """Round to 0.1 mm, which MJCF's 6 significant digits store exactly."""
    return (round(float(v[0]), 4), round(float(v[1]), 4), round(float(v[2]), 4))


def random_scene(
    robot: str,
    rng: np.random.Generator,
    config: SceneConfig | None = None,
    *,
    factory: SpecFactory | None = None,
    goal: np.ndarray | None = None,
    q_goal: np.ndarray | None = None,
    n_obstacles: int | None = None,
    seed: int | None = None,
) -> Scene:
    """Draw a scene whose start pose and goal are free of obstacles.

    Args:
        robot: Robot name (its scene comes from ``factory`` or the shipped robot).
        rng: Source of all randomness.
        config: Ranges; default :class:`SceneConfig`.
        factory: Fresh-spec factory of the robot scene (tests pass inline MJCF).
        goal: Fixed goal [m] (3,) instead of a random one; pass ``q_goal`` with it if known.
        q_goal: Collision-free configuration reaching ``goal``.
        n_obstacles: Fixed obstacle count instead of a random one from the config range.
        seed: Recorded in the scene (the caller's seed of ``rng``).
    """
    cfg = config or SceneConfig()
    factory = factory or default_spec_factory(robot)
    chk = _Checker.from_spec(factory())
    home = _home_q(chk.model)
    q_start = home.copy()
    if cfg.start_noise_rad > 0:
        jnt = chk.model.actuator_trnid[:, 0]
        hinge = arm_joint_mask(chk.model, chk.ee)
        for _ in range(cfg.max_tries):
            cand = home + np.where(hinge, rng.normal(0.0, cfg.start_noise_rad, home.shape), 0.0)
            cand = np.clip(cand, chk.model.jnt_range[jnt, 0], chk.model.jnt_range[jnt, 1])
            chk.pose(cand)
            c = count_contacts(chk.data, chk.classes)
            if not (c.floor or c.self_) and chk.clearance(chk.classes.floor, 0.05) >= 0.01:
                q_start = cand
                break
    ee_start = chk.pose(q_start)
    base = chk.data.xpos[chk.model.body_rootid[chk.model.site_bodyid[chk.ee]]].copy()
    qg: np.ndarray | None
    if goal is None:
        goal_arr, qg = _draw_goal(chk, rng, cfg, ee_start)
        goal_arr = np.asarray(_r3(goal_arr))
    else:
        goal_arr = np.asarray(_r3(np.asarray(goal, dtype=float)))
        qg = None if q_goal is None else np.asarray(q_goal, dtype=float)
    n = (
        int(rng.integers(cfg.n_obstacles[0], cfg.n_obstacles[1] + 1))
        if n_obstacles is None
        else n_obstacles
    )
    obstacles: list[Obstacle] = []
    tries = 0
    while len(obstacles) < n:
        tries += 1
        if tries > cfg.max_tries * max(n, 1):
            raise ConfigError(
                f"could not place {n} obstacles clear of the start pose and goal "
                f"({len(obstacles)} placed in {tries - 1} tries)"
            )
        ob = _draw_obstacle(rng, cfg, ee_start, goal_arr, base)
        if ob.distance_to_point(goal_arr) < cfg.clearance_m + 0.02:
            continue
        poses = [q_start] + ([qg] if qg is not None else [])
        if all(
            chk.obstacle_clearance(ob, q, cfg.clearance_m * 2) >= cfg.clearance_m for q in poses
        ):
            obstacles.append(ob)
    return Scene(
        robot=robot,
        obstacles=tuple(obstacles),
        goal=_r3(goal_arr),
        q_start=tuple(float(x) for x in q_start),
        q_goal=() if qg is None else tuple(float(x) for x in qg),
        seed=seed,
    )


def draw_scene_goal(
    scene: Scene,
    rng: np.random.Generator,
    away_from: np.ndarray,
    config: SceneConfig | None = None,
    *,
    max_travel_m: float = math.inf,
    factory: SpecFactory | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """A new goal in ``scene``, its obstacles in place, drawn as :func:`random_scene` draws
    one (a collision-free posture's end effector, in the goal ranges, at least
    ``min_goal_travel`` and at most ``max_travel_m`` from ``away_from`` ``(3,)`` [m]), that
    also keeps ``clearance_m + 0.02`` between the goal point and every obstacle and
    ``clearance_m`` between the posture and them (as :func:`random_scene` keeps its
    obstacles from the goal).

    Returns:
        The goal ``(3,)`` [m] (rounded to 0.1 mm) and the posture ``(n,)`` [rad] reaching it.

    Raises:
        ConfigError: no such goal in ``config.max_tries`` draws.
    """
    cfg = config or SceneConfig()
    chk = _Checker(build_spec(scene, (factory or default_spec_factory(scene.robot))()).compile())
    obstacles = chk.classes.obstacle
    chk.pose(np.asarray(scene.q_start))  # the base's place, which the goal ranges are about
    start = np.asarray(away_from, dtype=float)

    def clear(goal: np.ndarray) -> bool:
        if np.linalg.norm(goal - start) > max_travel_m:
            return False
        if any(ob.distance_to_point(goal) < cfg.clearance_m + 0.02 for ob in scene.obstacles):
            return False
        return (
            not obstacles.size or chk.clearance(obstacles, 2 * cfg.clearance_m) >= cfg.clearance_m
        )

    goal, q = _draw_goal(chk, rng, cfg, start, clear)
    return np.asarray(_r3(goal)), q


def scene_from_seed(
    robot: str, seed: int, config: SceneConfig | None = None, *, factory: SpecFactory | None = None
) -> Scene:
    """The scene drawn from ``np.random.default_rng(seed)`` (datagen and evaluation use this)."""
    return random_scene(robot, np.random.default_rng(seed), config, factory=factory, seed=seed)
