"""Scene files: a robot's course as a small, versioned TOML text a person can write.

The format (``format = "robopfnn-scene"``, ``version = 1``)::

    format = "robopfnn-scene"
    version = 1
    robot = "quadruped"          # the task that runs it (robopfnn robots, or a plug-in's)
    name = "hallway"             # optional
    notes = "two boxes, one bin" # optional
    seed = 1000003               # optional: the seed the scene was drawn from (information)

    [start]                      # optional
    x = 0.0                      # legged: the base on the floor [m], heading [rad]
    y = 0.0
    yaw = 0.0                    # (default: facing the goal)
    joints = [0.0, ...]          # optional: start joint angles [rad] in actuator order
                                 # (default: the robot's home pose)
    [goal]
    x = 2.0                      # [m]; the arm: the end-effector goal x, y, z;
    y = 0.5                      # legged robots: a place on the floor (z optional: the
    z = 0.0                      # floor's height there)
    joints = [...]               # arm, optional: a collision-free posture at the goal
                                 # (default: solved by IK)
    [[obstacles]]                # any number
    kind = "box"                 # box | cylinder (vertical) | capsule (vertical) |
                                 # sphere (arm)
    pos = [1.0, 0.2, 0.2]        # centre [m]; legged: z optional (standing on the floor)
    size = [0.2, 0.1, 0.2]       # box: half extents; cylinder: [radius, half height];
    yaw = 0.3                    # capsule: [radius, half length of its straight part]
                                 # (MuJoCo's size: it reaches half length + radius above
                                 # and below its centre); sphere: [radius]  [m];
                                 # yaw [rad], boxes only
    [[obstacles]]                # e.g. a post with round ends, 0.5 m tall, standing on
    kind = "capsule"             # the floor (legged; an arm's obstacle gives z: 0.25)
    pos = [1.5, -0.4]
    size = [0.1, 0.15]           # radius 0.1 m, straight part 2 * 0.15 = 0.3 m

    [floor]                      # optional; default flat
    kind = "terrain"             # flat | terrain (legged robots)
    centre = [1.0, 0.2]          # terrain: sum of sine waves faded at the border
    half_size = 3.0              # (sim.legged.scenes.Terrain)
    amplitude = 0.03
    waves = [[2.0, 1.0, 0.5], [0.5, -3.0, 1.0]]
    cell_m = 0.05                # optional
    border_m = 0.5               # optional

:func:`read_scene_file` checks the text (unknown keys, wrong types, sizes) and returns a
:class:`SceneSpec`; the robot's task turns it into its scene and checks what only it knows
(reach, overlaps with start and goal, what its features can see:
:meth:`sim.task.Task.scene_from_spec`). :func:`write_scene_file` writes any scene, a drawn one
included, with every number exact (Python's shortest round-trip repr), so the file gives back
the very scene.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from robopfnn.errors import ConfigError, FileFormatError
from sim.scene import ALL_KINDS, Obstacle, Scene

if TYPE_CHECKING:
    from sim.task import Task

FORMAT = "robopfnn-scene"
VERSION = 1
SUFFIXES = (".toml",)
"""File names a scene file has."""

_TOP = {"format", "version", "robot", "name", "notes", "seed", "start", "goal", "obstacles",
        "floor"}  # fmt: skip
_START = {"x", "y", "yaw", "joints"}
_GOAL = {"x", "y", "z", "joints"}
_OBSTACLE = {"kind", "pos", "size", "yaw"}
_TERRAIN = {"kind", "centre", "half_size", "amplitude", "waves", "cell_m", "border_m"}
_SIZES = {"box": 3, "cylinder": 2, "sphere": 1, "capsule": 2}
"""Numbers in an obstacle's ``size``, per kind (the leading ones of MuJoCo's geom size)."""


@dataclass(frozen=True)
class SceneSpec:
    """A scene file's contents, checked for form; the task makes the scene of it.

    Attributes:
        path: The file.
        robot: Robot (task) name.
        start: ``x``, ``y``, ``yaw`` [m, m, rad] as given (legged robots).
        start_joints: Start joint angles [rad], or None for the home pose.
        goal: ``x``, ``y`` and, where given, ``z`` [m].
        goal_joints: A posture at the goal [rad] (the arm's witness), or None.
        obstacles: The obstacles; a legged file's ``pos`` without z has z = NaN (on the floor).
        terrain: The ``[floor]`` table of kind terrain, or None for a flat floor.
        name: Optional name.
        notes: Optional notes.
        seed: The seed the scene was drawn from, if the file says.
    """

    path: Path
    robot: str
    start: dict[str, float]
    start_joints: tuple[float, ...] | None
    goal: dict[str, float]
    goal_joints: tuple[float, ...] | None
    obstacles: tuple[Obstacle, ...]
    terrain: dict[str, Any] | None = None
    name: str | None = None
    notes: str | None = None
    seed: int | None = None

    def error(self, message: str) -> ConfigError:
        """A refusal naming this file."""
        return ConfigError(f"{self.path}: {message}")


def is_scene_file(path: str | Path) -> bool:
    """Whether ``path`` names a scene file (by its suffix)."""
    return Path(path).suffix.lower() in SUFFIXES


def read_scene_file(path: str | Path) -> SceneSpec:
    """Read and check a scene file.

    Raises:
        FileFormatError: not a readable TOML scene file of a known version.
        ConfigError: an unknown key, a value of the wrong type or size; the message names the
            file and the key.
    """
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except OSError as exc:
        raise FileFormatError(f"{p}: cannot read the scene file ({exc.strerror or exc})") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise FileFormatError(f"{p}: not a TOML scene file: {exc}") from None
    where = _Where(p)
    if data.get("format") != FORMAT:
        raise FileFormatError(f"{p}: format must be {FORMAT!r}, got {data.get('format')!r}")
    if data.get("version") != VERSION:
        raise FileFormatError(
            f"{p}: scene file version {data.get('version')!r}; this robopfnn reads {VERSION}"
        )
    where.keys(data, _TOP, "")
    start = where.table(data, "start", required=False)
    goal = where.table(data, "goal", required=True)
    where.keys(start, _START, "start.")
    where.keys(goal, _GOAL, "goal.")
    return SceneSpec(
        path=p,
        robot=where.text(data, "robot", required=True) or "",
        start={k: where.number(start, k, "start.") for k in ("x", "y", "yaw") if k in start},
        start_joints=where.numbers(start, "joints", "start.") if "joints" in start else None,
        goal={k: where.number(goal, k, "goal.") for k in ("x", "y", "z") if k in goal},
        goal_joints=where.numbers(goal, "joints", "goal.") if "joints" in goal else None,
        obstacles=tuple(
            where.obstacle(o, i) for i, o in enumerate(where.array(data, "obstacles"))
        ),
        terrain=where.floor(data),
        name=where.text(data, "name"),
        notes=where.text(data, "notes"),
        seed=where.integer(data, "seed"),
    )


class _Where:
    """The checks of :func:`read_scene_file`, each naming the file and the key."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def fail(self, key: str, what: str) -> ConfigError:
        return ConfigError(f"{self.path}: {key}: {what}")

    def keys(self, table: dict[str, Any], known: set[str], prefix: str) -> None:
        for k in table:
            if k not in known:
                raise self.fail(prefix + k, f"unknown key (known: {', '.join(sorted(known))})")

    def table(self, data: dict[str, Any], key: str, *, required: bool) -> dict[str, Any]:
        if key not in data:
            if required:
                raise self.fail(key, "missing")
            return {}
        value = data[key]
        if not isinstance(value, dict):
            raise self.fail(key, f"must be a table ([{key}]), got {type(value).__name__}")
        return value

    def array(self, data: dict[str, Any], key: str) -> list[dict[str, Any]]:
        value = data.get(key, [])
        if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
            raise self.fail(key, f"must be an array of tables ([[{key}]])")
        return value

    def text(self, data: dict[str, Any], key: str, *, required: bool = False) -> str | None:
        if key not in data:
            if required:
                raise self.fail(key, "missing")
            return None
        if not isinstance(data[key], str):
            raise self.fail(key, f"must be a string, got {data[key]!r}")
        return str(data[key])

    def integer(self, data: dict[str, Any], key: str) -> int | None:
        value = data.get(key)
        if value is not None and (isinstance(value, bool) or not isinstance(value, int)):
            raise self.fail(key, f"must be a whole number, got {value!r}")
        return value

    def number(self, data: dict[str, Any], key: str, prefix: str = "") -> float:
        value = data[key]
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(
            value
        ):
            raise self.fail(prefix + key, f"must be a finite number, got {value!r}")
        return float(value)

    def numbers(
        self, data: dict[str, Any], key: str, prefix: str = "", sizes: tuple[int, ...] = ()
    ) -> tuple[float, ...]:
        value = data[key]
        if not isinstance(value, list):
            raise self.fail(prefix + key, f"must be an array of numbers, got {value!r}")
        out = tuple(self.number({key: v}, key, prefix) for v in value)
        if sizes and len(out) not in sizes:
            n = " or ".join(map(str, sizes))
            raise self.fail(prefix + key, f"must hold {n} numbers, got {len(out)}")
        return out

    def obstacle(self, o: dict[str, Any], i: int) -> Obstacle:
        prefix = f"obstacles[{i}]."
        self.keys(o, _OBSTACLE, prefix)
        for k in ("kind", "pos", "size"):
            if k not in o:
                raise self.fail(prefix + k, "missing")
        kind = o["kind"]
        if kind not in _SIZES:
            words = ", ".join(ALL_KINDS[:-1]) + " or " + ALL_KINDS[-1]
            raise self.fail(prefix + "kind", f"must be {words}, got {kind!r}")
        pos = self.numbers(o, "pos", prefix, (2, 3))
        size = self.numbers(o, "size", prefix, (_SIZES[kind],))
        if min(size) <= 0:
            raise self.fail(prefix + "size", f"must be positive, got {list(size)}")
        yaw = self.number(o, "yaw", prefix) if "yaw" in o else 0.0
        if yaw and kind != "box":
            raise self.fail(prefix + "yaw", f"turns boxes only; a {kind} is round")
        full = (*pos, math.nan) if len(pos) == 2 else pos
        return Obstacle(kind, full, (*size, 0.0, 0.0)[:3], yaw)  # type: ignore[arg-type]

    def floor(self, data: dict[str, Any]) -> dict[str, Any] | None:
        floor = self.table(data, "floor", required=False)
        kind = floor.get("kind", "flat")
        if kind == "flat":
            self.keys(floor, {"kind"}, "floor.")
            return None
        if kind != "terrain":
            raise self.fail("floor.kind", f"must be flat or terrain, got {kind!r}")
        self.keys(floor, _TERRAIN, "floor.")
        for k in ("centre", "half_size", "amplitude", "waves"):
            if k not in floor:
                raise self.fail("floor." + k, "missing")
        waves = floor["waves"]
        if not isinstance(waves, list) or not waves:
            raise self.fail("floor.waves", "must be an array of [kx, ky, phase] arrays")
        out: dict[str, Any] = {
            "centre": self.numbers(floor, "centre", "floor.", (2,)),
            "half_size": self.number(floor, "half_size", "floor."),
            "amplitude": self.number(floor, "amplitude", "floor."),
            "waves": tuple(
                self.numbers({"waves": w}, "waves", "floor.", (3,)) for w in waves
            ),
        }
        for k in ("cell_m", "border_m"):
            if k in floor:
                out[k] = self.number(floor, k, "floor.")
        if out["half_size"] <= 0 or out["amplitude"] < 0:
            raise self.fail("floor", "half_size must be > 0 and amplitude >= 0")
        return out


def _obstacle_table(ob: Obstacle) -> dict[str, Any]:
    n = _SIZES.get(ob.kind, 3)
    row: dict[str, Any] = {"kind": ob.kind, "pos": list(ob.pos), "size": list(ob.size[:n])}
    if ob.yaw:
        row["yaw"] = ob.yaw
    return row


def scene_table(
    scene: Scene, *, name: str | None = None, notes: str | None = None
) -> dict[str, Any]:
    """The TOML document of ``scene`` (every number exact)."""
    doc: dict[str, Any] = {"format": FORMAT, "version": VERSION, "robot": scene.robot}
    if name:
        doc["name"] = name
    if notes:
        doc["notes"] = notes
    if scene.seed is not None:
        doc["seed"] = int(scene.seed)
    start: dict[str, Any] = {}
    legged_start = getattr(scene, "start", None)
    if legged_start is not None:
        start.update(zip(("x", "y", "yaw"), (float(v) for v in legged_start), strict=True))
    start["joints"] = [float(v) for v in scene.q_start]
    doc["start"] = start
    goal: dict[str, Any] = dict(zip(("x", "y", "z"), (float(v) for v in scene.goal), strict=True))
    if scene.q_goal:
        goal["joints"] = [float(v) for v in scene.q_goal]
    doc["goal"] = goal
    doc["obstacles"] = [_obstacle_table(o) for o in scene.obstacles]
    terrain = getattr(scene, "terrain", None)
    if terrain is not None:
        doc["floor"] = {
            "kind": "terrain",
            "centre": list(terrain.centre),
            "half_size": terrain.half_size,
            "amplitude": terrain.amplitude,
            "waves": [list(w) for w in terrain.waves],
            "cell_m": terrain.cell_m,
            "border_m": terrain.border_m,
        }
    return doc


def write_scene_file(
    scene: Scene, path: str | Path, *, name: str | None = None, notes: str | None = None
) -> Path:
    """Write ``scene`` as a scene file (atomically: a temporary file, then renamed).

    Raises:
        ConfigError: ``path`` does not end in ``.toml``.
    """
    p = Path(path)
    if not is_scene_file(p):
        raise ConfigError(f"{p}: a scene file ends in .toml")
    text = _toml(scene_table(scene, name=name, notes=notes))
    p.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", dir=p.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        os.replace(tmp, p)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return p


def load_scene(path: str | Path, robot: str | None = None) -> tuple[Task[Any, Any, Any], Scene]:
    """The task and the scene of a scene file, checked by the task
    (:meth:`sim.task.Task.scene_from_spec`).

    Args:
        path: The file.
        robot: The robot the user asked for, if any: it must be the file's.

    Raises:
        RobopfnnError: the file is unreadable or malformed, names another robot, or holds a
            scene the task refuses; the message names the file.
    """
    from sim.registry import task_for

    spec = read_scene_file(path)
    if robot is not None and robot != spec.robot:
        raise spec.error(f"a scene of the {spec.robot}, not of the {robot} (--robot)")
    try:
        task = task_for(spec.robot)
        return task, task.scene_from_spec(spec)
    except ConfigError as exc:
        text = str(exc)
        raise (exc if text.startswith(str(spec.path)) else spec.error(text)) from None


def _value(v: Any) -> str:
    """A TOML value: strings quoted (JSON escapes are TOML's), floats exact, arrays inline."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    raise TypeError(f"no TOML for {type(v).__name__}")


def _toml(doc: dict[str, Any]) -> str:
    """The scene document as TOML: plain keys first, then its tables, then its arrays of
    tables (one ``[[obstacles]]`` block per obstacle)."""
    lines = [f"{k} = {_value(v)}" for k, v in doc.items() if not isinstance(v, dict | list)]
    for k, v in doc.items():
        if isinstance(v, dict):
            lines += ["", f"[{k}]", *(f"{kk} = {_value(vv)}" for kk, vv in v.items())]
    for k, v in doc.items():
        if isinstance(v, list):
            for row in v:
                lines += ["", f"[[{k}]]", *(f"{kk} = {_value(vv)}" for kk, vv in row.items())]
    return "\n".join(lines) + "\n"


def load_scene_set(path: str | Path) -> list[tuple[str, Scene]]:
    """The scenes of a scene file, or of a folder's ``*.toml`` files in name order, each with
    its file's path, all of one robot.

    Raises:
        RobopfnnError: no scene file there, scenes of several robots, or one the task refuses.
    """
    p = Path(path)
    files = sorted(p.glob("*.toml")) if p.is_dir() else [p]
    if not files:
        raise ConfigError(f"{p}: the folder holds no scene files (*.toml)")
    out = [(str(f), load_scene(f)[1]) for f in files]
    robots = sorted({sc.robot for _, sc in out})
    if len(robots) > 1:
        raise ConfigError(f"{p}: scenes of several robots ({', '.join(robots)})")
    return out
