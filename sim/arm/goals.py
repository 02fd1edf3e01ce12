"""Scenes for a user-given goal, and the built-in default scene of ``robopfnn rollout``.

:func:`scene_for_goal` validates a goal at the boundary: it must be three finite numbers,
reachable by the arm (a kinematic IK solve gets the end effector within 5 mm) and outside every
obstacle, else :class:`robopfnn.errors.ConfigError` says which.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from robopfnn.errors import ConfigError
from sim.arm.scenes import SceneConfig, random_scene, scene_from_seed
from sim.scene import Scene, compile_scene
from sim.task import DEFAULT_SCENE_SEED

DEFAULT_OBSTACLES = 4


def default_scene(robot: str = "arm") -> Scene:
    """The built-in scene and goal used when no goal is given."""
    return scene_from_seed(
        robot, DEFAULT_SCENE_SEED, SceneConfig(n_obstacles=(DEFAULT_OBSTACLES,) * 2)
    )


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
