"""Obstacle courses read from a user's MJCF file.

A user may build an obstacle course in any MJCF tool and hand it over as one file:
:func:`obstacles_from_mjcf` compiles it with MuJoCo and turns every static geom (a geom of the
worldbody or of a body welded to it, i.e. one with no joint on its path to the world) into an
:class:`sim.scene.Obstacle` in the world frame. The floor (planes, height fields) and geoms of
moving bodies (a robot included in the file, mocap bodies) are skipped silently; anything that an
``Obstacle`` cannot represent (an ellipsoid, a mesh, a tilted box) is refused with a one-line
:class:`robopfnn.errors.ConfigError`.
"""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np

from robopfnn.errors import ConfigError, FileFormatError
from sim.scene import ALL_KINDS, Obstacle

#: Obstacle kind of each MuJoCo geom type that an obstacle may be.
KIND_OF_TYPE: dict[int, str] = {
    int(mujoco.mjtGeom.mjGEOM_BOX): "box",
    int(mujoco.mjtGeom.mjGEOM_CYLINDER): "cylinder",
    int(mujoco.mjtGeom.mjGEOM_SPHERE): "sphere",
    int(mujoco.mjtGeom.mjGEOM_CAPSULE): "capsule",
}
#: Geom types that make up the floor; skipped without a word.
FLOOR_TYPES: frozenset[int] = frozenset(
    {int(mujoco.mjtGeom.mjGEOM_PLANE), int(mujoco.mjtGeom.mjGEOM_HFIELD)}
)
#: Largest horizontal component [unit vector] of a geom's z axis that still counts as vertical.
TILT_TOL = 1e-6

_TYPE_WORD: dict[int, str] = {
    int(mujoco.mjtGeom.mjGEOM_ELLIPSOID): "an ellipsoid",
    int(mujoco.mjtGeom.mjGEOM_MESH): "a mesh",
    int(mujoco.mjtGeom.mjGEOM_SDF): "an SDF",
}


def _either(words: tuple[str, ...]) -> str:
    """``("a", "b", "c")`` -> ``"a, b or c"``."""
    return words[0] if len(words) == 1 else ", ".join(words[:-1]) + " or " + words[-1]


def _article(word: str) -> str:
    return ("an " if word[0] in "aeiou" else "a ") + word


def _f(x: float) -> float:
    """``x`` as a plain float, with ``-0.0`` made ``0.0``."""
    return float(x) + 0.0


def obstacles_from_mjcf(
    path: str | Path,
    kinds: tuple[str, ...] = ALL_KINDS,
) -> tuple[Obstacle, ...]:
    """The static obstacles of the MJCF file ``path``, in geom order.

    Every geom whose body is welded to the world (``model.body_weldid == 0``) becomes an
    :class:`~sim.scene.Obstacle` with its world position [m] (after composing all body and geom
    frames), its MuJoCo size [m] (box half-extents; cylinder (radius, half-height, 0); sphere
    (radius, 0, 0); capsule (radius, half-length of the cylindrical part, 0)) and, for a box,
    its yaw [rad] about the world z axis (0.0 for the other kinds). Planes and height fields
    (the floor) and geoms of bodies that move (have joints, or are mocap bodies) are skipped.

    Args:
        path: The MJCF file; its includes and assets resolve relative to it as in MuJoCo.
        kinds: Obstacle kinds accepted, a subset of ``("box", "cylinder", "sphere",
            "capsule")``.

    Returns:
        The obstacles, at least one.

    Raises:
        FileFormatError: The file is missing or unreadable, or MuJoCo rejects it.
        ConfigError: ``kinds`` is empty or names an unknown kind; a static geom is of a type
            that is not in ``kinds`` (an ellipsoid, a mesh, ...) or is tilted (only rotations
            about the vertical axis are representable; cylinders and capsules must be
            upright); or the file holds no obstacle geoms at all.
    """
    known = tuple(KIND_OF_TYPE.values())
    if not kinds or any(k not in known for k in kinds):
        raise ConfigError(f"obstacle kinds {kinds!r}: each must be one of {_either(known)}")
    try:
        model = mujoco.MjModel.from_xml_path(str(path))
    except ValueError as exc:
        msg = " ".join(str(exc).split())
        raise FileFormatError(f"{path}: MuJoCo cannot load it: {msg}") from exc
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)

    wanted = _either(kinds)
    obstacles: list[Obstacle] = []
    for i in range(model.ngeom):
        gtype = int(model.geom_type[i])
        if gtype in FLOOR_TYPES or int(model.body_weldid[model.geom_bodyid[i]]) != 0:
            continue
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, i)
        label = f"geom {name!r}" if name else f"geom #{i}"
        kind = KIND_OF_TYPE.get(gtype)
        if kind is None or kind not in kinds:
            if kind is not None:
                what = _article(kind)
            else:
                what = _TYPE_WORD.get(gtype, f"of geom type {gtype}")
            raise ConfigError(f"{path}: {label} is {what}; obstacles are {wanted} geoms")
        xmat = np.asarray(data.geom_xmat[i], dtype=float).reshape(3, 3)
        pos = tuple(_f(x) for x in data.geom_xpos[i])
        size = np.asarray(model.geom_size[i], dtype=float)
        if kind != "sphere":
            tilt = math.hypot(xmat[0, 2], xmat[1, 2])
            if tilt > TILT_TOL:
                deg = math.degrees(math.asin(min(tilt, 1.0)))  # off the nearer of +z, -z
                raise ConfigError(
                    f"{path}: {label} is tilted {deg:.3g} deg off the vertical; "
                    "only rotations about the vertical axis are representable"
                )
        yaw = _f(math.atan2(xmat[1, 0], xmat[0, 0])) if kind == "box" else 0.0
        if kind == "box":
            sz = (_f(size[0]), _f(size[1]), _f(size[2]))
        elif kind == "sphere":
            sz = (_f(size[0]), 0.0, 0.0)
        else:
            sz = (_f(size[0]), _f(size[1]), 0.0)
        obstacles.append(Obstacle(kind, (pos[0], pos[1], pos[2]), sz, yaw))
    if not obstacles:
        raise ConfigError(f"{path}: holds no {wanted} geoms")
    return tuple(obstacles)
