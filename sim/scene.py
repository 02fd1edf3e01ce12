"""Scenes: a robot, its start, its goal and static obstacles, as plain data and as MuJoCo models.

A :class:`Scene` is plain data (obstacles, goal, start pose, a collision-free witness pose at
the goal, the seed it came from) so it can be logged as JSON; :func:`build_spec` turns it into
an MjSpec of the robot's ``scene.xml`` plus static obstacle geoms in
:data:`sim.robot.OBSTACLE_GROUP`, and :func:`save_mjcf` / :func:`load_mjcf` round-trip it
through an MJCF file. Each robot family draws its own scenes (:mod:`sim.arm.scenes`,
:mod:`sim.legged.scenes`) on this base.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from robopfnn.errors import ConfigError, FileFormatError
from sim import robot as robotlib

KINDS: tuple[str, ...] = ("box", "cylinder", "sphere")
"""The kinds the arm's random scenes draw from (:class:`sim.arm.scenes.SceneConfig`): kept as
they are so that every seed draws the scene it always drew."""
ALL_KINDS: tuple[str, ...] = (*KINDS, "capsule")
"""Every kind an :class:`Obstacle` can be (scene files, MJCF courses)."""
GEOM_TYPE = {
    "box": mujoco.mjtGeom.mjGEOM_BOX,
    "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
    "sphere": mujoco.mjtGeom.mjGEOM_SPHERE,
    "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE,
}


@dataclass(frozen=True)
class Obstacle:
    """One static obstacle.

    Attributes:
        kind: ``"box"``, ``"cylinder"`` (vertical axis), ``"sphere"`` or ``"capsule"``
            (vertical axis).
        pos: Centre in the world frame [m].
        size: MuJoCo geom size [m]: box half-extents; cylinder (radius, half-height, 0);
            sphere (radius, 0, 0); capsule (radius, half-length of the cylindrical part, 0),
            so that it reaches ``half-length + radius`` above and below its centre.
        yaw: Rotation about the world z axis [rad] (boxes only).
    """

    kind: str
    pos: tuple[float, float, float]
    size: tuple[float, float, float]
    yaw: float = 0.0

    def distance_to_point(self, p: np.ndarray) -> float:
        """Signed distance [m] from point ``p`` (3,) to the obstacle surface (negative inside)."""
        d = np.asarray(p, dtype=float) - np.asarray(self.pos)
        if self.kind == "sphere":
            return float(np.linalg.norm(d) - self.size[0])
        if self.kind == "capsule":  # distance to the axis segment, less the radius
            dz = max(abs(d[2]) - self.size[1], 0.0)
            return math.sqrt(d[0] ** 2 + d[1] ** 2 + dz**2) - self.size[0]
        if self.kind == "cylinder":
            radial = math.hypot(d[0], d[1]) - self.size[0]
            axial = abs(d[2]) - self.size[1]
            outside = math.hypot(max(radial, 0.0), max(axial, 0.0))
            return outside + min(max(radial, axial), 0.0)
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        local = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]])
        q = np.abs(local) - np.asarray(self.size)
        return float(np.linalg.norm(np.maximum(q, 0.0)) + min(float(q.max()), 0.0))

    @property
    def top_z(self) -> float:
        """Height of the obstacle's highest point [m]."""
        if self.kind == "capsule":
            return self.pos[2] + self.size[1] + self.size[0]
        return self.pos[2] + (
            self.size[0] if self.kind == "sphere" else self.size[2 if self.kind == "box" else 1]
        )


@dataclass(frozen=True)
class Scene:
    """A robot, its obstacles, its goal and its start pose.

    Attributes:
        robot: Robot name (``"arm"``).
        obstacles: Static obstacles.
        goal: End-effector goal in the world frame [m].
        q_start: Start joint angles in actuator order [rad].
        q_goal: A collision-free configuration whose end effector is at ``goal`` (a witness
            that the goal is reachable), or empty when unknown.
        seed: Seed the scene was drawn with, or None.
    """

    robot: str
    obstacles: tuple[Obstacle, ...]
    goal: tuple[float, float, float]
    q_start: tuple[float, ...]
    q_goal: tuple[float, ...] = ()
    seed: int | None = None

    def to_json(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> Scene:
        try:
            return cls(
                robot=str(d["robot"]),
                obstacles=tuple(
                    Obstacle(str(o["kind"]), tuple(o["pos"]), tuple(o["size"]), float(o["yaw"]))
                    for o in d["obstacles"]
                ),
                goal=tuple(float(x) for x in d["goal"]),  # type: ignore[arg-type]
                q_start=tuple(float(x) for x in d["q_start"]),
                q_goal=tuple(float(x) for x in d.get("q_goal", ())),
                seed=d.get("seed"),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise FileFormatError(f"malformed scene: {exc!r}") from exc


SpecFactory = Callable[[], mujoco.MjSpec]


def default_spec_factory(robot: str) -> SpecFactory:
    """A factory of fresh scene specs of a shipped robot."""
    return lambda: robotlib.robot_spec(robot)


def build_spec(scene: Scene, base: mujoco.MjSpec) -> mujoco.MjSpec:
    """Add ``scene``'s obstacles and goal to ``base`` (modified in place and returned)."""
    for i, ob in enumerate(scene.obstacles):
        g = base.worldbody.add_geom()
        g.name = f"obstacle{i}"
        g.type = GEOM_TYPE[ob.kind]
        g.size = list(ob.size)
        g.pos = list(ob.pos)
        # 5 decimals print exactly in MJCF (6 significant digits): save/load is lossless
        g.quat = [round(math.cos(ob.yaw / 2), 5), 0.0, 0.0, round(math.sin(ob.yaw / 2), 5)]
        g.group = robotlib.OBSTACLE_GROUP
        g.contype = robotlib.OBSTACLE_CONTYPE
        g.conaffinity = robotlib.OBSTACLE_CONAFFINITY
        g.rgba = [0.75, 0.35, 0.25, 1.0]
    goal_body = base.body(robotlib.GOAL_BODY)
    if goal_body is not None:
        goal_body.pos = list(scene.goal)
        for key in base.keys:
            mpos = list(key.mpos)
            if mpos:  # the goal is the only mocap body of a robot scene
                key.mpos = list(scene.goal) + mpos[3:]
    else:
        site = base.site(robotlib.GOAL_SITE)
        if site is None:
            raise ConfigError("scene has neither a goal mocap body nor a goal site")
        site.pos = list(scene.goal)
    return base


def compile_scene(scene: Scene, factory: SpecFactory | None = None) -> mujoco.MjModel:
    """Compiled model of ``scene`` (robot scene from ``factory``, default the shipped robot)."""
    spec = build_spec(scene, (factory or default_spec_factory(scene.robot))())
    return spec.compile()


def save_mjcf(scene: Scene, path: str | Path, factory: SpecFactory | None = None) -> Path:
    """Write ``scene`` as one MJCF file, with the scene JSON beside it (``.json``)."""
    path = Path(path)
    spec = build_spec(scene, (factory or default_spec_factory(scene.robot))())
    spec.compile()
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(spec.to_xml())
    path.with_suffix(".json").write_text(json.dumps(scene.to_json(), indent=1))
    return path


def load_mjcf(path: str | Path) -> mujoco.MjModel:
    """Compile an MJCF written by :func:`save_mjcf`."""
    path = Path(path)
    if not path.is_file():
        raise FileFormatError(f"{path}: no such scene file")
    try:
        return mujoco.MjModel.from_xml_path(str(path))
    except ValueError as exc:
        raise FileFormatError(f"{path}: cannot load scene: {exc}") from exc


def load_scene_json(path: str | Path) -> Scene:
    """Read the scene JSON written by :func:`save_mjcf`."""
    path = Path(path)
    try:
        return Scene.from_json(json.loads(path.read_text()))
    except (OSError, json.JSONDecodeError) as exc:
        raise FileFormatError(f"{path}: unreadable scene JSON ({exc})") from exc
