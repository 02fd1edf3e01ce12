"""Seeded obstacle scenes for legged robots: a floor, obstacles to walk round, a start, a goal.

:func:`random_legged_scene` draws, from one :class:`numpy.random.Generator`, a start at the
origin with a random heading, a goal on the floor 2-4 m away and 3-6 boxes and vertical
cylinders taller than a step, the first always across the straight line from start to goal so
that the robot has to go round. Every obstacle keeps the robot's footprint (its radius about
the base at the home pose, :func:`robot_footprint`) plus a margin clear of the start and the
goal, and an obstacle that would cut the goal off (no :class:`sim.legged.route.FloorRoute`
left) is drawn again. Optionally the floor carries a gentle height field (:class:`Terrain`, a
few long sine waves that fade to zero at its border so it meets the floor plane without a step).

A :class:`LeggedScene` is a :class:`sim.scene.Scene` (goal = a world point on the floor,
``q_start`` = the home joints in actuator order) plus the start pose of the free base and the
terrain, so the arm's tools (:func:`sim.scene.build_spec`, JSON) take it as it is;
:func:`build_legged_spec` adds the terrain and places the free joint at the start, and
:func:`save_legged_mjcf` / :func:`sim.scene.load_mjcf` round-trip it through MJCF.

Seeds from :data:`sim.datagen.EVAL_SEED_BASE` on are held out for evaluation, as for the arm.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np

from robopfnn.errors import ConfigError, FileFormatError
from sim import robot as robotlib
from sim.legged.route import FloorRoute, obstacle_footprint
from sim.scene import Obstacle, Scene, SpecFactory, build_spec, default_spec_factory

if TYPE_CHECKING:
    from sim.scene_file import SceneSpec

TERRAIN_HFIELD = "terrain"
"""Name of the height-field asset and geom of a scene with terrain."""


@dataclass(frozen=True)
class Terrain:
    """A gentle height field: a sum of sine waves, faded to zero at the border.

    ``h(x, y) = amplitude * n(sum_k sin(kx_k (x - cx) + ky_k (y - cy) + phase_k)) * fade``
    where ``n`` maps the sum's range on the grid to ``[0, 1]`` and ``fade`` is a smooth window
    falling from 1 to 0 over the outer ``border_m``; heights are never negative.

    Attributes:
        centre: ``(x, y)`` of the field's centre [m].
        half_size: Half side of the square field [m].
        amplitude: Highest point above the floor [m].
        waves: ``(kx, ky, phase)`` per wave [rad/m, rad/m, rad].
        cell_m: Grid spacing [m].
        border_m: Width of the fade at the border [m].
    """

    centre: tuple[float, float]
    half_size: float
    amplitude: float
    waves: tuple[tuple[float, float, float], ...]
    cell_m: float = 0.05
    border_m: float = 0.5

    @property
    def n(self) -> int:
        """Grid points per side."""
        return round(2 * self.half_size / self.cell_m) + 1

    def grid(self) -> np.ndarray:
        """Heights ``(n, n)`` [m], row ``i`` at ``y = cy - half + i * cell`` (MuJoCo's order)."""
        u = np.linspace(-self.half_size, self.half_size, self.n)
        x, y = np.meshgrid(u, u)  # [row = y, col = x]
        s = np.zeros_like(x)
        for kx, ky, ph in self.waves:
            s += np.sin(kx * x + ky * y + ph)
        span = float(s.max() - s.min())
        norm = (s - s.min()) / span if span > 0 else np.zeros_like(s)
        edge = self.half_size - np.maximum(np.abs(x), np.abs(y))  # distance to the border
        w = np.clip(edge / self.border_m, 0.0, 1.0)
        fade = w * w * (3 - 2 * w)
        return np.asarray(self.amplitude * norm * fade)

    def height(self, xy: np.ndarray) -> np.ndarray:
        """Height [m] at world points ``xy`` ``(..., 2)`` (bilinear in the grid; 0 outside)."""
        p = np.asarray(xy, dtype=float)
        g = self.grid()
        f = (p - np.asarray(self.centre) + self.half_size) / self.cell_m
        inside = np.all((f >= 0) & (f <= self.n - 1), axis=-1)
        f = np.clip(f, 0, self.n - 1 - 1e-9)
        i0 = np.floor(f).astype(int)
        t = f - i0
        c, r = i0[..., 0], i0[..., 1]
        h = (
            g[r, c] * (1 - t[..., 0]) * (1 - t[..., 1])
            + g[r, c + 1] * t[..., 0] * (1 - t[..., 1])
            + g[r + 1, c] * (1 - t[..., 0]) * t[..., 1]
            + g[r + 1, c + 1] * t[..., 0] * t[..., 1]
        )
        return np.asarray(np.where(inside, h, 0.0))


@dataclass(frozen=True)
class LeggedScene(Scene):
    """A :class:`sim.scene.Scene` for a floating-base robot.

    Attributes:
        start: Start pose of the base on the floor ``(x, y, yaw)`` [m, m, rad]; the base keeps
            its home height above the floor (plus the terrain under it).
        terrain: Height field, or None for a flat floor.
    """

    start: tuple[float, float, float] = (0.0, 0.0, 0.0)
    terrain: Terrain | None = None

    def to_json(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> LeggedScene:
        base = Scene.from_json(d)
        try:
            t = d.get("terrain")
            terrain = (
                None
                if t is None
                else Terrain(
                    centre=(float(t["centre"][0]), float(t["centre"][1])),
                    half_size=float(t["half_size"]),
                    amplitude=float(t["amplitude"]),
                    waves=tuple((float(w[0]), float(w[1]), float(w[2])) for w in t["waves"]),
                    cell_m=float(t["cell_m"]),
                    border_m=float(t["border_m"]),
                )
            )
            start = tuple(float(x) for x in d["start"])
            if len(start) != 3:
                raise ValueError(f"start has {len(start)} values, expected 3")
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            raise FileFormatError(f"malformed legged scene: {exc!r}") from exc
        return cls(**{**base.__dict__, "start": start, "terrain": terrain})

    @property
    def start_xy(self) -> np.ndarray:
        return np.array(self.start[:2])

    @property
    def goal_xy(self) -> np.ndarray:
        return np.array(self.goal[:2])


@dataclass(frozen=True)
class Footprint:
    """The robot's outline on the floor at the home pose, in the base frame.

    Attributes:
        half_length: Largest forward/backward reach of a collision geom [m].
        half_width: Largest sideways reach [m].
        radius: Largest horizontal distance of a collision geom point from the base [m].
        base_height: Base height above the floor at the home pose [m].
    """

    half_length: float
    half_width: float
    radius: float
    base_height: float


def robot_footprint(model: mujoco.MjModel, info: robotlib.RobotInfo) -> Footprint:
    """Footprint of the robot of ``model`` at its home pose (from its geoms' bounding boxes)."""
    data = mujoco.MjData(model)
    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, robotlib.HOME_KEY)
    if key >= 0:
        mujoco.mj_resetDataKeyframe(model, data, key)
    mujoco.mj_kinematics(model, data)
    base = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, info.base_body)
    if base < 0:
        raise ConfigError(f"model has no base body {info.base_body!r}")
    root = model.body_rootid == base
    geoms = np.flatnonzero(
        root[model.geom_bodyid] & ((model.geom_contype != 0) | (model.geom_conaffinity != 0))
    )
    if not len(geoms):
        raise ConfigError(f"robot {info.name!r} has no colliding geoms")
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    pos, rot = data.xpos[base], data.xmat[base].reshape(3, 3)
    pts = []
    for g in geoms:
        centre, half = model.geom_aabb[g, :3], model.geom_aabb[g, 3:]
        local = centre + signs * half  # (8, 3) in the geom frame
        world = data.geom_xpos[g] + local @ data.geom_xmat[g].reshape(3, 3).T
        pts.append((world - pos) @ rot)
    p = np.concatenate(pts)
    return Footprint(
        half_length=float(np.abs(p[:, 0]).max()),
        half_width=float(np.abs(p[:, 1]).max()),
        radius=float(np.hypot(p[:, 0], p[:, 1]).max()),
        base_height=float(pos[2]),
    )


@dataclass(frozen=True)
class LeggedSceneConfig:
    """How legged scenes are drawn.

    Attributes:
        n_obstacles: Inclusive range of the obstacle count.
        kinds: Obstacle kinds, a subset of ``("box", "cylinder")``.
        box_half: Range of box half-extents along x and y [m].
        cylinder_radius: Range of cylinder radii [m].
        height: Range of obstacle heights [m]; taller than the base, so the ray fan sees them.
        goal_distance: Range of start-goal distance [m].
        on_path_fraction: Share of obstacles (after the first, which always is) centred near
            the straight start-goal line.
        lateral_m: Std of those obstacles' offset across the line [m].
        scatter_m: Other obstacles fall within this distance of the line's midpoint [m].
        clearance_m: Gap between the robot footprint at start or goal and any obstacle [m].
        route_margin_m: Margin of the route (beyond the robot's half-width) that must exist.
        terrain_amplitude_m: Height of the terrain [m]; 0 for a flat floor.
        terrain_wavelength_m: Range of the terrain's wavelengths [m].
        terrain_waves: Number of sine waves in the terrain.
        max_tries: Attempts per obstacle before giving up.
    """

    n_obstacles: tuple[int, int] = (3, 6)
    kinds: tuple[str, ...] = ("box", "cylinder")
    box_half: tuple[float, float] = (0.08, 0.25)
    cylinder_radius: tuple[float, float] = (0.06, 0.20)
    height: tuple[float, float] = (0.25, 0.50)
    goal_distance: tuple[float, float] = (2.0, 4.0)
    on_path_fraction: float = 0.5
    lateral_m: float = 0.25
    scatter_m: float = 1.5
    clearance_m: float = 0.10
    route_margin_m: float = 0.05
    terrain_amplitude_m: float = 0.0
    terrain_wavelength_m: tuple[float, float] = (0.8, 2.5)
    terrain_waves: int = 3
    max_tries: int = 200

    def __post_init__(self) -> None:
        lo, hi = self.n_obstacles
        if not 0 <= lo <= hi:
            raise ConfigError(f"obstacle count range {self.n_obstacles} is not 0 <= lo <= hi")
        bad = [k for k in self.kinds if k not in ("box", "cylinder")]
        if bad or not self.kinds:
            raise ConfigError(f"legged obstacle kinds {self.kinds} must be box and/or cylinder")
        for name in ("box_half", "cylinder_radius", "height", "goal_distance"):
            a, b = getattr(self, name)
            if not 0 < a <= b:
                raise ConfigError(f"{name} range {(a, b)} is not 0 < lo <= hi")
        if self.terrain_amplitude_m < 0:
            raise ConfigError("terrain_amplitude_m must be >= 0")


def home_joints(model: mujoco.MjModel) -> np.ndarray:
    """Home joint angles in actuator order [rad] (``qpos0`` where there is no home key)."""
    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, robotlib.HOME_KEY)
    qpos = model.key_qpos[key] if key >= 0 else model.qpos0
    return np.array(qpos[model.jnt_qposadr[model.actuator_trnid[:, 0]]], dtype=float)


def _r4(x: float) -> float:
    """Round to 0.1 mm / 0.1 mrad, which MJCF's 6 significant digits store exactly."""
    return round(float(x), 4)


def _draw_terrain(
    rng: np.random.Generator, cfg: LeggedSceneConfig, centre: np.ndarray, half: float
) -> Terrain:
    waves = []
    for _ in range(cfg.terrain_waves):
        lam = rng.uniform(*cfg.terrain_wavelength_m)
        ang = rng.uniform(-np.pi, np.pi)
        k = 2 * np.pi / lam
        waves.append(
            (_r4(k * math.cos(ang)), _r4(k * math.sin(ang)), _r4(rng.uniform(0, 2 * np.pi)))
        )
    return Terrain(
        centre=(_r4(centre[0]), _r4(centre[1])),
        half_size=float(math.ceil(half * 10) / 10),
        amplitude=cfg.terrain_amplitude_m,
        waves=tuple(waves),
    )


def _draw_obstacle(
    rng: np.random.Generator,
    cfg: LeggedSceneConfig,
    start: np.ndarray,
    goal: np.ndarray,
    across: bool,
) -> Obstacle:
    kind = str(rng.choice(cfg.kinds))
    axis = goal - start
    length = float(np.linalg.norm(axis))
    u = axis / length
    n = np.array([-u[1], u[0]])
    height = rng.uniform(*cfg.height)
    if kind == "box":
        half = rng.uniform(*cfg.box_half, size=2)
        yaw = rng.uniform(-np.pi / 2, np.pi / 2)
        reach = float(min(half))
    else:
        half = np.full(2, rng.uniform(*cfg.cylinder_radius))
        yaw = 0.0
        reach = float(half[0])
    if across:  # on the line, off it by less than the obstacle's own inner half-size
        t = rng.uniform(0.3, 0.7)
        centre = start + t * axis + n * rng.uniform(-0.8, 0.8) * reach
    elif rng.random() < cfg.on_path_fraction:
        t = rng.uniform(0.15, 0.85)
        centre = start + t * axis + n * rng.normal(0.0, cfg.lateral_m)
    else:
        ang = rng.uniform(-np.pi, np.pi)
        rad = cfg.scatter_m * math.sqrt(rng.random())
        centre = 0.5 * (start + goal) + rad * np.array([math.cos(ang), math.sin(ang)])
    size = (
        (_r4(half[0]), _r4(half[1]), _r4(height / 2))
        if kind == "box"
        else (_r4(half[0]), _r4(height / 2), 0.0)
    )
    return Obstacle(kind, (_r4(centre[0]), _r4(centre[1]), _r4(height / 2)), size, _r4(yaw))


def random_legged_scene(
    robot: str,
    rng: np.random.Generator,
    config: LeggedSceneConfig | None = None,
    *,
    factory: SpecFactory | None = None,
    seed: int | None = None,
) -> LeggedScene:
    """Draw a legged scene whose start and goal are free and connected by a route.

    Args:
        robot: A floating-base robot name (its scene comes from ``factory`` or the shipped one).
        rng: Source of all randomness.
        config: Ranges; default :class:`LeggedSceneConfig`.
        factory: Fresh-spec factory of the robot scene (tests may pass inline MJCF).
        seed: Recorded in the scene (the caller's seed of ``rng``).

    Raises:
        ConfigError: the robot has no free base, or obstacles could not be placed.
    """
    cfg = config or LeggedSceneConfig()
    info = robotlib.robot_info(robot)
    if not info.floating:
        raise ConfigError(f"robot {robot!r} has a fixed base; legged scenes need a free one")
    model = (factory or default_spec_factory(robot))().compile()
    foot = robot_footprint(model, info)
    start = np.zeros(2)
    yaw = _r4(rng.uniform(-np.pi, np.pi))
    dist = rng.uniform(*cfg.goal_distance)
    ang = rng.uniform(-np.pi, np.pi)
    goal = np.array([_r4(dist * math.cos(ang)), _r4(dist * math.sin(ang))])
    terrain = None
    if cfg.terrain_amplitude_m > 0:
        half = 0.5 * float(np.linalg.norm(goal - start)) + cfg.scatter_m + 1.0
        terrain = _draw_terrain(rng, cfg, 0.5 * (start + goal), half)
    goal_z = _r4(float(terrain.height(goal)) if terrain is not None else 0.0)
    n = int(rng.integers(cfg.n_obstacles[0], cfg.n_obstacles[1] + 1))
    q_start = tuple(float(x) for x in home_joints(model))
    obstacles = _place_obstacles(
        rng, cfg, LeggedScene(robot, (), (goal[0], goal[1], goal_z), q_start), start, n, foot
    )
    return LeggedScene(
        robot=robot,
        obstacles=tuple(obstacles),
        goal=(float(goal[0]), float(goal[1]), goal_z),
        q_start=q_start,
        seed=seed,
        start=(float(start[0]), float(start[1]), yaw),
        terrain=terrain,
    )


def _place_obstacles(
    rng: np.random.Generator,
    cfg: LeggedSceneConfig,
    scene: LeggedScene,
    start: np.ndarray,
    n: int,
    foot: Footprint,
) -> tuple[Obstacle, ...]:
    """``n`` obstacles drawn from ``rng`` across and around the line from ``start`` ``(2,)``
    to ``scene``'s goal, each clear of both by the robot's footprint and
    ``cfg.clearance_m``, none cutting the goal off; the first always across the line.

    Raises:
        ConfigError: they could not be placed in ``cfg.max_tries`` tries each.
    """
    keep_out = foot.radius + cfg.clearance_m
    goal = np.array(scene.goal[:2])
    obstacles: list[Obstacle] = []
    tries = 0
    while len(obstacles) < n:
        tries += 1
        if tries > cfg.max_tries * max(n, 1):
            raise ConfigError(
                f"could not place {n} obstacles clear of start and goal "
                f"({len(obstacles)} placed in {tries - 1} tries)"
            )
        ob = _draw_obstacle(rng, cfg, start, goal, across=not obstacles)
        fp = obstacle_footprint(ob)
        if min(float(fp.distance(start)), float(fp.distance(goal))) < keep_out:
            continue
        trial = LeggedScene(
            scene.robot, (*obstacles, ob), scene.goal, scene.q_start, start=(0, 0, 0)
        )
        try:
            route = FloorRoute(trial, foot.half_width, cfg.route_margin_m)
        except ConfigError:
            continue
        if not math.isfinite(route.length(start)):
            continue
        obstacles.append(ob)
    return tuple(obstacles)


MAX_GOAL_DISTANCE_M = 10.0
"""Farthest goal from the start [m]: the route planner, the time limit and the shipped models
are made for courses of a few metres."""


def parse_floor_goal(text: str) -> tuple[float, float]:
    """``"X,Y"`` [m] -> ``(x, y)``, a place on the floor.

    Raises:
        ConfigError: anything else, a heading ``X,Y,YAW`` included (the walk is judged on the
            base's position only).
    """
    parts = [p.strip() for p in text.split(",")]
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        vals = []
    if len(vals) == 3:
        raise ConfigError(
            f"goal {text!r}: a heading at the goal is not judged by the walk (its verdict is "
            "the base's position); give X,Y"
        )
    if len(vals) != 2 or not all(math.isfinite(v) for v in vals):
        raise ConfigError(f"malformed goal {text!r}: expected two finite numbers X,Y in metres")
    return vals[0], vals[1]


def check_legged_goal(scene: LeggedScene, foot: Footprint, cfg: LeggedSceneConfig) -> None:
    """Refuse a goal the robot cannot walk to in ``scene``: too near the start or too far
    from it, inside or against an obstacle (the robot's footprint must fit there), or with no
    route round the obstacles.

    Raises:
        ConfigError: which, in one line.
    """
    goal, start = np.array(scene.goal[:2]), np.array(scene.start[:2])
    where = f"goal {float(goal[0]):g},{float(goal[1]):g}"
    dist = float(np.linalg.norm(goal - start))
    keep_out = foot.radius + cfg.clearance_m
    if dist < keep_out:
        raise ConfigError(f"{where} is {dist:.2f} m from the start: nearer than the robot's "
                          f"footprint ({keep_out:.2f} m)")  # fmt: skip
    if dist > MAX_GOAL_DISTANCE_M:
        raise ConfigError(f"{where} is {dist:.1f} m from the start: out of range (at most "
                          f"{MAX_GOAL_DISTANCE_M:g} m)")  # fmt: skip
    for i, ob in enumerate(scene.obstacles):
        d = float(obstacle_footprint(ob).distance(goal))
        if d < keep_out:
            what = "inside" if d < 0 else f"{d:.2f} m from"
            raise ConfigError(
                f"{where} is {what} obstacle {i} ({ob.kind} at {ob.pos[0]:g},{ob.pos[1]:g}): "
                f"the robot needs {keep_out:.2f} m round it"
            )
    try:
        route = FloorRoute(scene, foot.half_width, cfg.route_margin_m)
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}") from None
    if not math.isfinite(route.length(start)):
        raise ConfigError(f"{where} has no route from the start round the obstacles")


def legged_scene_for_goal(
    robot: str,
    goal: tuple[float, float],
    *,
    obstacles: int | None = None,
    seed: int | None = None,
    config: LeggedSceneConfig | None = None,
    default_seed: int = 0,
) -> LeggedScene:
    """The scene of a goal on the floor given by the user, checked (:func:`check_legged_goal`).

    Args:
        robot: A floating-base robot.
        goal: ``(x, y)`` [m] on the floor, in the frame of the start (at the origin).
        obstacles: Draw this many obstacles around the start and the goal (the start facing
            the goal), from ``seed`` (default 0); None: the obstacles, start and floor of the
            scene of ``seed`` (default ``default_seed``) with the goal moved.
        seed: See ``obstacles``.
        config: How obstacles are drawn (the task's).
        default_seed: The scene whose obstacles a goal alone is put among.

    Raises:
        ConfigError: a bad obstacle count, or a goal the robot cannot walk to.
    """
    cfg = config or LeggedSceneConfig()
    if obstacles is not None and not 0 <= obstacles <= 12:
        raise ConfigError(f"--obstacles must be in 0..12, got {obstacles}")
    model = default_spec_factory(robot)().compile()
    foot = robot_footprint(model, robotlib.robot_info(robot))
    g = (_r4(goal[0]), _r4(goal[1]))
    if obstacles is None:
        base = legged_scene_from_seed(robot, default_seed if seed is None else seed, cfg)
        gz = _r4(float(base.terrain.height(np.array(g))) if base.terrain is not None else 0.0)
        scene = replace(base, goal=(g[0], g[1], gz))
    else:
        s = 0 if seed is None else seed
        yaw = _r4(math.atan2(g[1], g[0])) if g != (0.0, 0.0) else 0.0
        q_start = tuple(float(x) for x in home_joints(model))
        bare = LeggedScene(robot, (), (g[0], g[1], 0.0), q_start, seed=s, start=(0.0, 0.0, yaw))
        check_legged_goal(bare, foot, cfg)
        placed = _place_obstacles(
            np.random.default_rng(s), cfg, bare, np.zeros(2), obstacles, foot
        )
        scene = replace(bare, obstacles=placed)
    check_legged_goal(scene, foot, cfg)
    return scene


def legged_scene_from_spec(spec: SceneSpec, config: LeggedSceneConfig | None = None) -> LeggedScene:
    """A legged robot's scene of a scene file's contents: the floor (flat, or the terrain),
    the start (default: at the origin facing the goal, the home joints), the goal on the floor
    (its z the floor's height there unless given), obstacles standing on the floor where their
    z is left out; checked: boxes, vertical cylinders and vertical capsules only
    (:data:`STANDING_KINDS`), each tall enough for the ray fan
    at the base's height to see and clear of the start, and a goal the robot can walk to
    (:func:`check_legged_goal`).

    Raises:
        ConfigError: what is wrong, naming the key.
    """
    cfg = config or LeggedSceneConfig()
    model = default_spec_factory(spec.robot)().compile()
    foot = robot_footprint(model, robotlib.robot_info(spec.robot))
    for k in ("x", "y"):
        if k not in spec.goal:
            raise ConfigError(f"goal.{k}: missing (a legged robot's goal is a place x, y)")
    if spec.goal_joints is not None:
        raise ConfigError("goal.joints: a legged robot's goal is a place on the floor")
    terrain = None if spec.terrain is None else Terrain(**spec.terrain)
    gx, gy = spec.goal["x"], spec.goal["y"]
    gz = spec.goal.get("z", float(terrain.height(np.array([gx, gy]))) if terrain else 0.0)
    sx, sy = spec.start.get("x", 0.0), spec.start.get("y", 0.0)
    yaw = spec.start.get("yaw", math.atan2(gy - sy, gx - sx))
    home = tuple(float(x) for x in home_joints(model))
    q_start = home if spec.start_joints is None else spec.start_joints
    if len(q_start) != len(home):
        raise ConfigError(f"start.joints: the {spec.robot} has {len(home)} joints, got "
                          f"{len(q_start)} angles")  # fmt: skip
    obstacles = tuple(_standing(ob, i, foot) for i, ob in enumerate(spec.obstacles))
    keep_out = foot.radius + cfg.clearance_m
    for i, ob in enumerate(obstacles):
        if float(obstacle_footprint(ob).distance(np.array([sx, sy]))) < keep_out:
            raise ConfigError(f"obstacles[{i}]: within {keep_out:.2f} m of the start, where the "
                              f"robot stands")  # fmt: skip
    scene = LeggedScene(spec.robot, obstacles, (gx, gy, gz), q_start, seed=spec.seed,
                        start=(sx, sy, yaw), terrain=terrain)  # fmt: skip
    check_legged_goal(scene, foot, cfg)
    return scene


STANDING_KINDS: tuple[str, ...] = ("box", "cylinder", "capsule")
"""Obstacle kinds a legged scene file may hold: those that stand on the floor on the outline
the route planner goes round (:func:`sim.legged.route.obstacle_footprint`)."""


def _standing(ob: Obstacle, i: int, foot: Footprint) -> Obstacle:
    """``ob`` (standing on the floor where its z is NaN: its lowest point on it), refused where
    the legged features cannot see it."""
    if ob.kind not in STANDING_KINDS:
        raise ConfigError(f"obstacles[{i}].kind: the legged features see boxes, vertical "
                          f"cylinders and vertical capsules only, not a {ob.kind}")  # fmt: skip
    if math.isnan(ob.pos[2]):  # its centre as high above the floor as its top is above it
        half_h = replace(ob, pos=(ob.pos[0], ob.pos[1], 0.0)).top_z
        ob = replace(ob, pos=(ob.pos[0], ob.pos[1], half_h))
    if ob.top_z <= foot.base_height:
        raise ConfigError(
            f"obstacles[{i}]: its top at {ob.top_z:.3f} m is below the base ({foot.base_height:.3f}"
            " m), where the ray fan that sees obstacles runs: make it taller"
        )
    return ob


def legged_scene_from_seed(
    robot: str,
    seed: int,
    config: LeggedSceneConfig | None = None,
    *,
    factory: SpecFactory | None = None,
) -> LeggedScene:
    """The scene drawn from ``np.random.default_rng(seed)`` (datagen and evaluation use this)."""
    return random_legged_scene(
        robot, np.random.default_rng(seed), config, factory=factory, seed=seed
    )


def _free_joint_qposadr(spec: mujoco.MjSpec, body: str) -> int:
    """qpos address of the free joint of ``body`` in ``spec`` (joints in tree order)."""
    sizes = {
        mujoco.mjtJoint.mjJNT_FREE: 7,
        mujoco.mjtJoint.mjJNT_BALL: 4,
        mujoco.mjtJoint.mjJNT_SLIDE: 1,
        mujoco.mjtJoint.mjJNT_HINGE: 1,
    }
    adr = 0
    for j in spec.joints:
        if j.type == mujoco.mjtJoint.mjJNT_FREE and j.parent.name == body:
            return adr
        adr += sizes[j.type]
    raise ConfigError(f"body {body!r} has no free joint")


def build_legged_spec(scene: LeggedScene, base: mujoco.MjSpec) -> mujoco.MjSpec:
    """Add obstacles, goal and terrain of ``scene`` to ``base`` and put the free base at the
    start pose, in the body's default position and in every keyframe (modified in place)."""
    build_spec(scene, base)
    info = robotlib.robot_info(scene.robot)
    x, y, yaw = scene.start
    ground = 0.0
    if scene.terrain is not None:
        t = scene.terrain
        g = t.grid()
        top = float(g.max())
        hf = base.add_hfield()
        hf.name = TERRAIN_HFIELD
        hf.nrow = hf.ncol = t.n
        # heights go in normalised (MuJoCo scales them by size[2]): exact whatever its own
        # normalisation does, since the data already span [0, 1]
        hf.size = [t.half_size, t.half_size, max(top, 1e-6), 0.05]
        hf.userdata = (g / max(top, 1e-12)).ravel().tolist()
        geom = base.worldbody.add_geom()
        geom.name = TERRAIN_HFIELD
        geom.type = mujoco.mjtGeom.mjGEOM_HFIELD
        geom.hfieldname = TERRAIN_HFIELD
        geom.pos = [t.centre[0], t.centre[1], 0.0]
        geom.group = robotlib.FLOOR_GROUP
        geom.contype = robotlib.OBSTACLE_CONTYPE
        geom.conaffinity = robotlib.OBSTACLE_CONAFFINITY
        geom.rgba = [0.35, 0.45, 0.35, 1.0]
        ground = _ground_under_start(scene)
    body = base.body(info.base_body)
    if body is None:
        raise ConfigError(f"scene has no base body {info.base_body!r}")
    adr = _free_joint_qposadr(base, info.base_body)
    z = float(body.pos[2]) + ground
    quat = [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]
    body.pos = [x, y, z]
    body.quat = quat
    for key in base.keys:
        qpos = list(key.qpos)
        if len(qpos) >= adr + 7:
            home_z = qpos[adr + 2]
            qpos[adr : adr + 7] = [x, y, home_z + ground, *quat]
            key.qpos = qpos
    return base


def _ground_under_start(scene: LeggedScene, r: float = 0.3) -> float:
    """Highest terrain point within ``r`` [m] of the start (covers a legged robot's feet)."""
    assert scene.terrain is not None
    u = np.linspace(-r, r, 11)
    gx, gy = np.meshgrid(u, u)
    pts = np.stack([gx.ravel(), gy.ravel()], 1) + np.asarray(scene.start[:2])
    return float(scene.terrain.height(pts).max())


def compile_legged_scene(scene: LeggedScene, factory: SpecFactory | None = None) -> mujoco.MjModel:
    """Compiled model of ``scene`` (robot scene from ``factory``, default the shipped robot)."""
    spec = build_legged_spec(scene, (factory or default_spec_factory(scene.robot))())
    return spec.compile()


def save_legged_mjcf(
    scene: LeggedScene, path: str | Path, factory: SpecFactory | None = None
) -> Path:
    """Write ``scene`` as one MJCF file with the scene JSON beside it (``.json``); load the
    model back with :func:`sim.scene.load_mjcf` and the scene with
    :func:`load_legged_scene_json`."""
    path = Path(path)
    spec = build_legged_spec(scene, (factory or default_spec_factory(scene.robot))())
    spec.compile()
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(spec.to_xml())
    path.with_suffix(".json").write_text(json.dumps(scene.to_json(), indent=1))
    return path


def load_legged_scene_json(path: str | Path) -> LeggedScene:
    """Read the scene JSON written by :func:`save_legged_mjcf`."""
    path = Path(path)
    try:
        return LeggedScene.from_json(json.loads(path.read_text()))
    except (OSError, json.JSONDecodeError) as exc:
        raise FileFormatError(f"{path}: unreadable scene JSON ({exc})") from exc
