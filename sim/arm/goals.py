"""Scenes for a user-given goal, and the built-in default scene of ``robopfnn rollout``.

:func:`scene_for_goal` validates a goal at the boundary: it must be three finite numbers,
reachable by the arm (a kinematic IK solve gets the end effector within 5 mm) and outside every
obstacle, else :class:`robopfnn.errors.ConfigError` says which.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from robopfnn.errors import ConfigError
from sim.arm.scenes import SceneConfig, random_scene, scene_from_seed
from sim.scene import Scene, compile_scene
from sim.task import DEFAULT_SCENE_SEED

if TYPE_CHECKING:
    from sim.scene_file import SceneSpec

DEFAULT_OBSTACLES = 4


def default_scene(robot: str = "arm") -> Scene:
    """The built-in scene and goal used when no goal is given (drawn like the scenes of
    seeds, with :data:`DEFAULT_OBSTACLES` obstacles: not the scene of any seed, so it names
    none)."""
    drawn = scene_from_seed(
        robot, DEFAULT_SCENE_SEED, SceneConfig(n_obstacles=(DEFAULT_OBSTACLES,) * 2)
    )
    return replace(drawn, seed=None)


def parse_goal(text: str) -> np.ndarray:
    """``"X,Y,Z"`` [m] -> ``(3,)``; ConfigError on anything else."""
    parts = [p.strip() for p in text.split(",")]
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        raise ConfigError(
            f"malformed goal {text!r}: expected three numbers X,Y,Z in metres"
        ) from None
    if len(vals) != 3 or not np.all(np.isfinite(vals)):
        raise ConfigError(f"malformed goal {text!r}: expected three finite numbers X,Y,Z in metres")
    return np.array(vals)


def scene_for_goal(
    robot: str,
    goal: Sequence[float] | np.ndarray | None,
    *,
    obstacles: int | None = None,
    seed: int | None = None,
) -> Scene:
    """The scene a rollout (or a deploy) runs in.

    Args:
        robot: Robot name.
        goal: End-effector goal [m] in the world frame, or None for the default scene's goal.
        obstacles: Number of random obstacles; None (with ``seed`` None) keeps the default
            scene's obstacles.
        seed: Seed of the random obstacles (and, without a goal, of the random goal).

    Raises:
        ConfigError: malformed, unreachable or obstructed goal, or a bad obstacle count.
    """
    from sim.arm.expert import solve_position_ik

    if obstacles is not None and not 0 <= obstacles <= 12:
        raise ConfigError(f"--obstacles must be in 0..12, got {obstacles}")
    if goal is None:
        if seed is None and obstacles is None:
            return default_scene(robot)
        n = DEFAULT_OBSTACLES if obstacles is None else obstacles
        s = DEFAULT_SCENE_SEED if seed is None else seed
        return random_scene(robot, np.random.default_rng(s), SceneConfig(), n_obstacles=n, seed=s)
    g = np.asarray(goal, dtype=float)
    if g.shape != (3,) or not np.all(np.isfinite(g)):
        raise ConfigError(f"malformed goal {goal!r}: expected three finite numbers X,Y,Z in metres")
    if g[2] < 0.0:
        raise ConfigError(f"unreachable goal {tuple(g)}: it is below the floor (z < 0)")
    base = default_scene(robot)
    model = compile_scene(Scene(robot, (), tuple(g), base.q_start))
    q_goal = solve_position_ik(model, g, np.asarray(base.q_start))
    if q_goal is None:
        raise ConfigError(
            f"unreachable goal {tuple(float(x) for x in g)}: the arm's end effector cannot get "
            "within 5 mm of it"
        )
    if seed is None and obstacles is None:
        for i, ob in enumerate(base.obstacles):
            d = ob.distance_to_point(g)
            if d < 0.02:
                where = "inside" if d < 0 else f"{d * 100:.1f} cm from"
                raise ConfigError(
                    f"goal {tuple(float(x) for x in g)} is {where} obstacle {i} ({ob.kind} at "
                    f"{ob.pos}) of the default scene; pick another goal or --obstacles/--seed"
                )
        return Scene(robot, base.obstacles, tuple(g), base.q_start, tuple(q_goal), None)
    n = DEFAULT_OBSTACLES if obstacles is None else obstacles
    s = 0 if seed is None else seed
    return random_scene(
        robot, np.random.default_rng(s), SceneConfig(), goal=g, q_goal=q_goal, n_obstacles=n, seed=s
    )


def arm_scene_from_spec(spec: SceneSpec) -> Scene:
    """The arm's scene of a scene file's contents: the start joints (default: home), the goal
    and its witness posture (default: solved by IK), checked: the goal reachable and clear of
    every obstacle by 2 cm, no obstacle touching the arm at its start.

    Raises:
        ConfigError: what is wrong, naming the key.
    """
    from sim.arm.expert import solve_position_ik

    if spec.start:
        raise ConfigError("start.x/y/yaw place a legged robot; the arm's base is fixed "
                          "(give start.joints)")  # fmt: skip
    missing = [k for k in ("x", "y", "z") if k not in spec.goal]
    if missing:
        raise ConfigError(f"goal.{missing[0]}: missing (the arm's goal is a point x, y, z)")
    for i, ob in enumerate(spec.obstacles):
        if not np.all(np.isfinite(ob.pos)):
            raise ConfigError(f"obstacles[{i}].pos: the arm's obstacles need x, y and z")
    home = default_scene(spec.robot).q_start
    q_start = _joints(spec.start_joints, home, "start.joints")
    g = np.array([spec.goal["x"], spec.goal["y"], spec.goal["z"]])
    if g[2] < 0.0:
        raise ConfigError(f"goal: {tuple(g)} is below the floor (z < 0)")
    for i, ob in enumerate(spec.obstacles):
        d = ob.distance_to_point(g)
        if d < 0.02:
            where = "inside" if d < 0 else f"{d * 100:.1f} cm from"
            raise ConfigError(f"goal: {tuple(float(x) for x in g)} is {where} obstacles[{i}]")
    goal = (float(g[0]), float(g[1]), float(g[2]))
    model = compile_scene(Scene(spec.robot, spec.obstacles, goal, q_start))
    _start_clear(model, q_start)
    if spec.goal_joints is not None:
        q_goal = _joints(spec.goal_joints, home, "goal.joints")
    else:
        solved = solve_position_ik(model, g, np.asarray(q_start))
        if solved is None:
            raise ConfigError(f"goal: {tuple(float(x) for x in g)} is out of the arm's reach")
        q_goal = tuple(float(v) for v in solved)
    return Scene(spec.robot, spec.obstacles, goal, q_start, q_goal, spec.seed)


def _joints(
    given: tuple[float, ...] | None, home: tuple[float, ...], key: str
) -> tuple[float, ...]:
    if given is None:
        return tuple(home)
    if len(given) != len(home):
        raise ConfigError(f"{key}: the arm has {len(home)} joints, got {len(given)} angles")
    return tuple(given)


def _start_clear(model: mujoco.MjModel, q_start: tuple[float, ...]) -> None:
    """Refuse obstacles that touch the arm at its start pose."""
    from sim.env import GeomClasses

    data = mujoco.MjData(model)
    adr = model.jnt_qposadr[model.actuator_trnid[:, 0]]
    data.qpos[adr] = q_start
    mujoco.mj_forward(model, data)
    classes = GeomClasses(model)
    for c in data.contact[: data.ncon]:
        g1, g2 = int(c.geom1), int(c.geom2)
        for mine, other in ((g1, g2), (g2, g1)):
            if c.dist <= 0 and classes.is_robot[mine] and classes.is_obstacle[other]:
                name = model.geom(other).name.removeprefix("obstacle")
                raise ConfigError(f"obstacles[{name}]: touches the arm at its start pose "
                                  f"({model.body(model.geom_bodyid[mine]).name})")  # fmt: skip
