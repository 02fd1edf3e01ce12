"""Retarget maps: which mocap joints drive which robot frames, as data files.

A map is a TOML (or JSON) file, one per robot and skeleton, shipped under
``models_xml/<robot>/maps/<skeleton>.toml``; users write their own for another skeleton or
robot. Layout (every cost is a pair: stage 1, stage 2 of the IK, see :mod:`sim.replay.retarget`)::

    robot = "arm"                      # the robot the frames belong to
    skeleton = "bandai"                # a name for the mocap skeleton
    heading = "per_frame"              # per_frame: follow the subject's facing; initial: fixed
    posture_cost = 0.01                # pull toward the home pose [-]
    workspace = {center = [0.16, 0.0, 0.19], radius = 0.16}   # fixed bases, optional [m]

    [root]
    mocap = "UpperArm_R"               # the mocap joint anchoring everything
    frame = "upper_arm"                # the robot body that stands for it
    position_cost = [0.0, 0.0]         # floating bases only: track the scaled root motion
    orientation_cost = [0.0, 0.0]

    [[target]]
    mocap = "Hand_R"
    frame = "ee"
    frame_type = "site"                # body | site | geom
    position_cost = [1.0, 10.0]
    orientation_cost = [0.0, 0.0]
    anchor = "UpperArm_R"              # optional: measure from this mocap joint ...
    anchor_frame = "upper_arm"         # ... placed where this robot frame sits (default: root)
    contact = "Foot_L"                 # optional: the clip contact column that locks it
    lock = "position"                  # position: a locked frame's point is pinned; pose:
                                       # also its orientation, held flat at its heading
    scale = 0.8                        # optional: overrides the limb-length scale

    [[site]]                           # optional: frames the map adds to the robot model
    name = "left_hand"                 # (a hand at the end of a forearm with no site)
    body = "left_forearm"
    pos = [0.0, 0.0, -0.087]           # in the body's frame [m]

A fixed-base robot's workspace is not the subject's: a human hand hangs below the shoulder,
where an arm standing on a table has its base. ``workspace`` fits the subject's reach into a
ball the robot reaches everywhere: the root joint goes to ``center`` and every offset is
scaled by ``radius`` over the longest mocap chain of the targets (one scale for all, so the
limb keeps its shape); without it, each target has its own limb-length scale.

``[[site]]`` tables add frames to the robot without editing its MJCF:
:func:`replay_model` compiles the robot's scene with them (sites carry no mass and collide
with nothing, so the physics is unchanged).

Loading checks the file's own consistency (:func:`load_map`); :func:`check_skeleton` and
:func:`check_robot` check it against a clip's joints and a robot model, each naming everything
missing at once.
"""

from __future__ import annotations

import json
import tomllib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import mujoco

import models_xml
from robopfnn.errors import ConfigError

FrameType = Literal["body", "site", "geom"]
Heading = Literal["per_frame", "initial"]
Lock = Literal["position", "pose"]

FRAME_TYPES: tuple[str, ...] = ("body", "site", "geom")
HEADINGS: tuple[str, ...] = ("per_frame", "initial")
LOCKS: tuple[str, ...] = ("position", "pose")
MAP_SUFFIXES: tuple[str, ...] = (".toml", ".json")


class MapError(ConfigError):
    """A retarget map is malformed or does not fit its skeleton or robot."""


@dataclass(frozen=True)
class Target:
    """One robot frame driven by one mocap joint.

    Attributes:
        mocap: Mocap joint name.
        frame: Robot frame name.
        frame_type: ``"body"``, ``"site"`` or ``"geom"``.
        position_cost: Position cost per IK stage ``(stage 1, stage 2)`` [1/m].
        orientation_cost: Orientation cost per IK stage [1/rad].
        anchor: Mocap joint the offset is measured from (default: the root's).
        anchor_frame: Robot frame where the anchor sits (default: the root's).
        contact: Clip contact column locking the target in stance, or None.
        lock: What a stance lock pins: ``"position"`` (the frame's point) or ``"pose"``
            (point and orientation, the latter flat at the frame's heading).
        scale: Fixed scale [-]; None: robot chain length over mocap chain length.
    """

    mocap: str
    frame: str
    frame_type: FrameType = "body"
    position_cost: tuple[float, float] = (0.0, 1.0)
    orientation_cost: tuple[float, float] = (0.0, 0.0)
    anchor: str | None = None
    anchor_frame: str | None = None
    contact: str | None = None
    lock: Lock = "position"
    scale: float | None = None


@dataclass(frozen=True)
class Site:
    """A frame the map adds to the robot.

    Attributes:
        name: Site name (must not exist in the model).
        body: Body carrying it.
        pos: ``(3,)`` position in the body's frame [m].
    """

    name: str
    body: str
    pos: tuple[float, float, float]


@dataclass(frozen=True)
class RetargetMap:
    """A parsed map (see the module docstring for the file layout).

    Attributes:
        robot: Robot name.
        skeleton: Mocap skeleton name.
        root: The root target (its mocap joint anchors all others).
        targets: The other targets.
        heading: ``"per_frame"`` or ``"initial"``.
        posture_cost: Cost of the pull toward the home pose [-].
        workspace: ``(center (3,), radius)`` [m] of a fixed-base robot's reach ball, or None.
        sites: Frames the map adds to the robot model.
        source: File it came from (for messages).
    """

    robot: str
    skeleton: str
    root: Target
    targets: tuple[Target, ...]
    heading: Heading = "per_frame"
    posture_cost: float = 0.01
    workspace: tuple[tuple[float, float, float], float] | None = None
    sites: tuple[Site, ...] = ()
    source: str = "<map>"

    def mocap_joints(self) -> tuple[str, ...]:
        """Every mocap joint the map reads, in order of first use."""
        names: list[str] = []
        for t in (self.root, *self.targets):
            for n in (t.mocap, t.anchor):
                if n is not None and n not in names:
                    names.append(n)
        return tuple(names)

    def anchor_of(self, target: Target) -> tuple[str, str]:
        """``(mocap joint, robot frame)`` a target's offset is measured from."""
        return (target.anchor or self.root.mocap, target.anchor_frame or self.root.frame)


def shipped_map_path(robot: str, skeleton: str) -> Path:
    """``models_xml/<robot>/maps/<skeleton>.toml``; MapError naming the shipped maps if none."""
    try:
        folder = models_xml.robot_dir(robot) / "maps"
    except KeyError as exc:
        raise MapError(str(exc.args[0])) from None
    path = folder / f"{skeleton}.toml"
    if not path.is_file():
        have = sorted(p.stem for p in folder.glob("*.toml")) if folder.is_dir() else []
        raise MapError(
            f"no shipped map of skeleton {skeleton!r} for robot {robot!r}; shipped: "
            f"{', '.join(have) or 'none'} (give a map file)"
        )
    return path


def load_map(path: str | Path) -> RetargetMap:
    """Read a map file; raises :class:`MapError` naming the file and the problem."""
    path = Path(path)
    if path.suffix.lower() not in MAP_SUFFIXES:
        raise MapError(f"{path}: a map is a .toml or .json file")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise MapError(f"{path}: cannot read the map ({exc})") from None
    try:
        doc = json.loads(text) if path.suffix.lower() == ".json" else tomllib.loads(text)
    except ValueError as exc:
        raise MapError(f"{path}: not valid {path.suffix[1:].upper()}: {exc}") from None
    return parse_map(doc, str(path))


_TOP_KEYS = {
    "robot", "skeleton", "heading", "posture_cost", "workspace", "root", "target", "site",
}  # fmt: skip
_TARGET_KEYS = {
    "mocap", "frame", "frame_type", "position_cost", "orientation_cost", "anchor",
    "anchor_frame", "contact", "lock", "scale",
}  # fmt: skip
_SITE_KEYS = {"name", "body", "pos"}


def parse_map(doc: Mapping[str, Any], source: str = "<map>") -> RetargetMap:
    """A :class:`RetargetMap` from a parsed document; MapError on any malformed field."""
    if not isinstance(doc, Mapping):
        raise MapError(f"{source}: a map is a table of keys, got {type(doc).__name__}")
    _no_unknown(doc, _TOP_KEYS, source, "the map")
    for key in ("robot", "skeleton", "root", "target"):
        if key not in doc:
            raise MapError(f"{source}: the map has no {key!r}")
    heading = doc.get("heading", "per_frame")
    if heading not in HEADINGS:
        raise MapError(f"{source}: heading {heading!r}, expected one of {', '.join(HEADINGS)}")
    posture = _number(doc.get("posture_cost", 0.01), source, "posture_cost")
    raw_targets = doc["target"]
    if not isinstance(raw_targets, list) or not raw_targets:
        raise MapError(f"{source}: 'target' must be a non-empty list of tables ([[target]])")
    root = _target(doc["root"], source, "root")
    targets = tuple(_target(t, source, f"target {k + 1}") for k, t in enumerate(raw_targets))
    frames = [t.frame for t in targets]
    twice = sorted({f for f in frames if frames.count(f) > 1})
    if twice:
        raise MapError(f"{source}: robot frame(s) {', '.join(twice)} driven by two targets")
    raw_sites = doc.get("site", [])
    if not isinstance(raw_sites, list):
        raise MapError(f"{source}: 'site' must be a list of tables ([[site]])")
    sites = tuple(_site(d, source, f"site {k + 1}") for k, d in enumerate(raw_sites))
    names = [st.name for st in sites]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise MapError(f"{source}: site(s) {', '.join(twice)} added twice")
    return RetargetMap(
        sites=sites,
        workspace=_workspace(doc["workspace"], source) if "workspace" in doc else None,
        robot=_text(doc["robot"], source, "robot"),
        skeleton=_text(doc["skeleton"], source, "skeleton"),
        root=root,
        targets=targets,
        heading=heading,
        posture_cost=posture,
        source=source,
    )


def _no_unknown(doc: Mapping[str, Any], known: set[str], source: str, where: str) -> None:
    unknown = sorted(set(doc) - known)
    if unknown:
        raise MapError(f"{source}: {where} has unknown key(s) {', '.join(unknown)}")


def _text(v: Any, source: str, what: str) -> str:
    if not isinstance(v, str) or not v:
        raise MapError(f"{source}: {what} must be a non-empty string, got {v!r}")
    return v


def _number(v: Any, source: str, what: str, positive: bool = False) -> float:
    ok = isinstance(v, int | float) and not isinstance(v, bool) and v == v and abs(v) != 1e999
    if not ok or v < 0 or (positive and v == 0):
        rule = "> 0" if positive else ">= 0"
        raise MapError(f"{source}: {what} must be a finite number {rule}, got {v!r}")
    return float(v)


def _pair(v: Any, source: str, what: str) -> tuple[float, float]:
    if isinstance(v, int | float) and not isinstance(v, bool):
        v = [v, v]
    if not isinstance(v, list) or len(v) != 2:
        raise MapError(f"{source}: {what} must be a number or [stage1, stage2], got {v!r}")
    return (_number(v[0], source, what), _number(v[1], source, what))


def _vector3(v: Any, source: str, what: str) -> tuple[float, float, float]:
    ok = (
        isinstance(v, list)
        and len(v) == 3
        and all(isinstance(x, int | float) and not isinstance(x, bool) and abs(x) < 1e3 for x in v)
    )
    if not ok:
        raise MapError(f"{source}: {what} must be [x, y, z] in metres, got {v!r}")
    return float(v[0]), float(v[1]), float(v[2])


def _site(doc: Any, source: str, where: str) -> Site:
    if not isinstance(doc, Mapping):
        raise MapError(f"{source}: {where} must be a table")
    _no_unknown(doc, _SITE_KEYS, source, where)
    for key in ("name", "body"):
        if key not in doc:
            raise MapError(f"{source}: {where} has no {key!r}")
    return Site(
        name=_text(doc["name"], source, f"{where} name"),
        body=_text(doc["body"], source, f"{where} body"),
        pos=_vector3(doc.get("pos", [0.0, 0.0, 0.0]), source, f"{where} pos"),
    )


def _workspace(doc: Any, source: str) -> tuple[tuple[float, float, float], float]:
    if not isinstance(doc, Mapping) or set(doc) != {"center", "radius"}:
        raise MapError(f"{source}: workspace must be {{center = [x, y, z], radius = r}}")
    c = _vector3(doc["center"], source, "workspace center")
    r = _number(doc["radius"], source, "workspace radius", positive=True)
    return c, r


def _target(doc: Any, source: str, where: str) -> Target:
    if not isinstance(doc, Mapping):
        raise MapError(f"{source}: {where} must be a table")
    _no_unknown(doc, _TARGET_KEYS, source, where)
    for key in ("mocap", "frame"):
        if key not in doc:
            raise MapError(f"{source}: {where} has no {key!r}")
    frame_type = doc.get("frame_type", "body")
    if frame_type not in FRAME_TYPES:
        raise MapError(
            f"{source}: {where} frame_type {frame_type!r}, expected one of {', '.join(FRAME_TYPES)}"
        )
    lock = doc.get("lock", "position")
    if lock not in LOCKS:
        raise MapError(f"{source}: {where} lock {lock!r}, expected one of {', '.join(LOCKS)}")
    opt = {k: _text(doc[k], source, f"{where} {k}") if k in doc else None
           for k in ("anchor", "anchor_frame", "contact")}  # fmt: skip
    scale = doc.get("scale")
    return Target(
        mocap=_text(doc["mocap"], source, f"{where} mocap"),
        frame=_text(doc["frame"], source, f"{where} frame"),
        frame_type=frame_type,
        position_cost=_pair(doc.get("position_cost", [0.0, 1.0]), source, f"{where} position_cost"),
        orientation_cost=_pair(
            doc.get("orientation_cost", [0.0, 0.0]), source, f"{where} orientation_cost"
        ),
        anchor=opt["anchor"],
        anchor_frame=opt["anchor_frame"],
        contact=opt["contact"],
        lock=lock,
        scale=None if scale is None else _number(scale, source, f"{where} scale", positive=True),
    )


def check_skeleton(
    rmap: RetargetMap, joint_names: Sequence[str], contact_names: Iterable[str] = (),
    clip_source: str = "the clip",
) -> None:  # fmt: skip
    """Raise :class:`MapError` naming every mocap joint (and contact) the map needs that the
    clip lacks."""
    have = set(joint_names)
    missing = [n for n in rmap.mocap_joints() if n not in have]
    if missing:
        raise MapError(
            f"map {rmap.source} (skeleton {rmap.skeleton!r}) needs mocap joint(s) "
            f"{', '.join(missing)} that {clip_source} lacks; it has {', '.join(joint_names)}"
        )
    contacts = set(contact_names)
    lacking = [t.contact for t in rmap.targets if t.contact and t.contact not in contacts]
    if lacking:
        raise MapError(
            f"map {rmap.source} locks on contact(s) {', '.join(lacking)} that {clip_source} "
            f"does not label; it labels {', '.join(sorted(contacts)) or 'none'}"
        )


_OBJ = {
    "body": mujoco.mjtObj.mjOBJ_BODY,
    "site": mujoco.mjtObj.mjOBJ_SITE,
    "geom": mujoco.mjtObj.mjOBJ_GEOM,
}


def check_robot(rmap: RetargetMap, model: mujoco.MjModel, robot: str) -> None:
    """Raise :class:`MapError` if the map is for another robot or names frames the model lacks."""
    if rmap.robot != robot:
        raise MapError(f"map {rmap.source} is for robot {rmap.robot!r}, not {robot!r}")
    wanted = [(rmap.root.frame, "body")]
    for t in rmap.targets:
        wanted.append((t.frame, t.frame_type))
        if t.anchor_frame is not None:
            wanted.append((t.anchor_frame, "body"))
    missing = [f"{kind} {name}" for name, kind in wanted
               if mujoco.mj_name2id(model, _OBJ[kind], name) < 0]  # fmt: skip
    if missing:
        raise MapError(
            f"map {rmap.source} names robot frame(s) {robot!r} lacks: {', '.join(missing)}"
        )


SUPPORT_BODY = "replay_support"
"""Mocap body a supported base is welded to (:func:`replay_model`)."""


def replay_model(robot: str, rmap: RetargetMap, support: tuple[float, float] | None = None
                 ) -> mujoco.MjModel:  # fmt: skip
    """The scene of ``robot`` compiled with the map's ``[[site]]`` frames added.

    Args:
        robot: Robot name.
        rmap: The map.
        support: For a floating base, ``(time constant [s], damping ratio [-])`` of a weld
            from the base to a mocap body :data:`SUPPORT_BODY` (a harness that holds the
            base where the mocap body is put); None: no harness.

    Raises :class:`MapError` naming a site whose body the robot lacks or whose name it
    already uses.
    """
    from sim.robot import robot_info, robot_spec

    spec = robot_spec(robot)
    bodies = {b.name for b in spec.bodies}
    have = {s.name for s in spec.sites}
    bad = [f"{s.name} (no body {s.body!r})" for s in rmap.sites if s.body not in bodies]
    bad += [f"{s.name} (the robot has one)" for s in rmap.sites if s.name in have]
    if bad:
        raise MapError(f"map {rmap.source} cannot add site(s) to {robot!r}: {', '.join(bad)}")
    for s in rmap.sites:
        site = spec.body(s.body).add_site()
        site.name = s.name
        site.pos = list(s.pos)
        site.group = 5  # hidden, as the robots' own frame sites
    if support is not None:
        base = spec.body(robot_info(robot).base_body)
        holder = spec.worldbody.add_body()
        holder.name = SUPPORT_BODY
        holder.mocap = True
        holder.pos = list(base.pos)
        holder.quat = list(base.quat)
        weld = spec.add_equality()
        weld.type = mujoco.mjtEq.mjEQ_WELD
        weld.objtype = mujoco.mjtObj.mjOBJ_BODY
        weld.name1 = SUPPORT_BODY
        weld.name2 = base.name
        weld.solref = [support[0], support[1]]
    return spec.compile()
