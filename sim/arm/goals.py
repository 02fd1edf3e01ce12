"""Scenes for a user-given goal, and the built-in default scene of ``robopfnn rollout``.

:func:`scene_for_goal` validates a goal at the boundary: it must be three finite numbers,
reachable by the arm (a kinematic IK solve gets the end effector within 5 mm) and outside every
obstacle, else :class:`robopfnn.errors.ConfigError` says which. :func:`moved_goal` checks a
goal that moves within a compiled scene the same way and finds its collision-free witness
posture (``sim.arm.task.ArmStage.move_goal``).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import replace
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from robopfnn.errors import ConfigError
from robopfnn.geometry import wrap_angle
from sim.arm.scenes import SceneConfig, random_scene, scene_from_seed
from sim.scene import Obstacle, Scene, compile_scene
from sim.task import DEFAULT_SCENE_SEED

if TYPE_CHECKING:
    from sim.scene_file import SceneSpec

DEFAULT_OBSTACLES = 4
GOAL_CLEARANCE_M = 0.02
"""How far a goal point must stay from every obstacle's surface [m]."""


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
    q_goal = goal_witness(model, g, np.asarray(base.q_start))
    if q_goal is None:
        raise ConfigError(
            f"unreachable goal {tuple(float(x) for x in g)}: the arm's end effector cannot get "
            "within 5 mm of it"
        )
    if seed is None and obstacles is None:
        clash = obstacle_clash(g, base.obstacles)
        if clash is not None:
            i, where = clash
            ob = base.obstacles[i]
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


def goal_witness(model: mujoco.MjModel, goal: np.ndarray, q_start: np.ndarray) -> np.ndarray | None:
    """A posture ``(n,)`` [rad] reaching ``goal`` ``(3,)`` [m] (kinematic IK, limits, no
    obstacles), or None: solved from the start turned to face the goal (:func:`turned_to`)
    first, then from the start as it is. Turned first, a goal behind the base is reached the
    way a person expects, the arm swung round, rather than bent back over its shoulder (what
    the least change from the home pose gives), and a ``--obstacles`` draw keeps clear of
    that posture (random obstacles keep clear of the start and the witness)."""
    from sim.arm.expert import solve_position_ik

    starts = [q for q in (turned_to(model, goal, q_start), q_start) if q is not None]
    for q0 in starts:
        q = solve_position_ik(model, goal, q0)
        if q is not None:
            return q
    return None


def turned_to(model: mujoco.MjModel, goal: np.ndarray, q: np.ndarray) -> np.ndarray | None:
    """``q`` with its first joint turned so that the end effector's azimuth about that joint is
    the goal's (clipped to the range its actuator can be sent to), where the first joint is a
    hinge about the vertical; None where it is not (nothing to turn)."""
    from sim.robot import EE_SITE

    jnt = int(model.actuator_trnid[0, 0])
    if model.jnt_type[jnt] != mujoco.mjtJoint.mjJNT_HINGE:
        return None
    data = mujoco.MjData(model)
    adr = model.jnt_qposadr[model.actuator_trnid[:, 0]]
    data.qpos[adr] = q
    mujoco.mj_kinematics(model, data)
    axis, anchor = data.xaxis[jnt], data.xanchor[jnt]
    if abs(axis[2]) < 0.99:
        return None
    ee = data.site_xpos[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, EE_SITE)]
    turn = wrap_angle(math.atan2(goal[1] - anchor[1], goal[0] - anchor[0])
                      - math.atan2(ee[1] - anchor[1], ee[0] - anchor[0]))  # fmt: skip
    out = np.array(q, dtype=float)
    out[0] = q[0] + np.sign(axis[2]) * turn
    if model.actuator_ctrllimited[0]:  # where the servo can be sent
        out[0] = np.clip(out[0], *model.actuator_ctrlrange[0])
    elif model.jnt_limited[jnt]:
        out[0] = np.clip(out[0], *model.jnt_range[jnt])
    return out


def obstacle_clash(goal: np.ndarray, obstacles: Sequence[Obstacle]) -> tuple[int, str] | None:
    """The index of the first of ``obstacles`` nearer than :data:`GOAL_CLEARANCE_M` to
    ``goal`` ``(3,)`` [m] and where the goal lies (``"inside"``, ``"1.2 cm from"``), or None."""
    for i, ob in enumerate(obstacles):
        d = ob.distance_to_point(goal)
        if d < GOAL_CLEARANCE_M:
            return i, "inside" if d < 0 else f"{d * 100:.1f} cm from"
    return None


def moved_goal(
    model: mujoco.MjModel,
    obstacles: Sequence[Obstacle],
    goal: Sequence[float] | np.ndarray,
    starts: Sequence[np.ndarray],
    *,
    rng: np.random.Generator | None = None,
    restarts: int = 8,
) -> tuple[np.ndarray, np.ndarray]:
    """A new goal within a compiled scene, checked as :func:`scene_for_goal` checks one, and a
    collision-free witness posture at it.

    The witness is :func:`sim.arm.expert.solve_position_ik` from each of ``starts`` (joint
    angles ``(n,)`` [rad]) in turn, then from up to ``restarts`` random configurations
    (:meth:`sim.arm.planner.JointPlanner.sample`): the first solution that
    :meth:`sim.arm.planner.JointPlanner.free` accepts (no contact, every link clear of the
    obstacles by the planner's margin). A kinematic IK from a start far from any free
    solution ends in a colliding one; a random start finds another branch.

    Args:
        model: The compiled scene.
        obstacles: Its obstacles.
        goal: The new goal ``(3,)`` [m], world frame.
        starts: Where the IK starts, in order of preference (at least one).
        rng: Source of the random starts (default: seed 0, so a goal gets the same witness
            every time).
        restarts: How many random starts to try after ``starts``.

    Returns:
        The goal ``(3,)`` [m] and its witness ``(n,)`` [rad].

    Raises:
        ConfigError: naming the point: malformed, below the floor, inside or within
            :data:`GOAL_CLEARANCE_M` of an obstacle, out of reach, or reached only in
            postures that touch an obstacle, the floor or the arm itself.
    """
    from sim.arm.expert import solve_position_ik
    from sim.arm.planner import JointPlanner

    g = np.asarray(goal, dtype=float)
    if g.shape != (3,) or not np.all(np.isfinite(g)):
        raise ConfigError(f"malformed goal {goal!r}: expected three finite numbers x, y, z [m]")
    at = f"goal ({', '.join(f'{v:g}' for v in g)})"
    if g[2] < 0.0:
        raise ConfigError(f"{at} is below the floor (z < 0)")
    clash = obstacle_clash(g, obstacles)
    if clash is not None:
        ob = obstacles[clash[0]]
        raise ConfigError(f"{at} is {clash[1]} obstacle {clash[0]} ({ob.kind} at {ob.pos})")
    planner = JointPlanner(model)
    rng = rng if rng is not None else np.random.default_rng(0)
    given = [np.asarray(q0, dtype=float) for q0 in starts]
    drawn = (planner.sample(rng, given[0]) for _ in range(restarts))
    reached = False
    for q0 in itertools.chain(given, drawn):
        q = solve_position_ik(model, g, q0)
        reached |= q is not None
        if q is not None and planner.free(q):
            return g, q
    if not reached:
        raise ConfigError(f"{at} is out of the arm's reach: its end effector cannot get within "
                          "5 mm of it")  # fmt: skip
    raise ConfigError(
        f"{at}: every posture found at it touches an obstacle, the floor or the arm itself"
    )


def arm_scene_from_spec(spec: SceneSpec) -> Scene:
    """The arm's scene of a scene file's contents: the start joints (default: home), the goal
    and its witness posture (default: solved by IK), checked: the goal reachable and clear of
    every obstacle by 2 cm, no obstacle touching the arm at its start.

    Raises:
        ConfigError: what is wrong, naming the key.
    """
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
    clash = obstacle_clash(g, spec.obstacles)
    if clash is not None:
        raise ConfigError(f"goal: {tuple(float(x) for x in g)} is {clash[1]} obstacles[{clash[0]}]")
    goal = (float(g[0]), float(g[1]), float(g[2]))
    model = compile_scene(Scene(spec.robot, spec.obstacles, goal, q_start))
    _start_clear(model, q_start)
    if spec.goal_joints is not None:
        q_goal = _joints(spec.goal_joints, home, "goal.joints")
    else:
        solved = goal_witness(model, g, np.asarray(q_start))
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
