"""Which scene a command runs: a scene file, an MJCF course, a seed, a goal among obstacles,
or the task's default; and the words that name it so that the same flags give it back."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING, Any

from robopfnn.errors import ConfigError

if TYPE_CHECKING:
    from sim.scene import Scene
    from sim.task import Task

DEFAULT_ROBOT = "arm"
"""The robot of a command given no ``--robot`` and no scene file."""
MJCF_SUFFIXES = (".xml", ".mjcf")


def add_scene_flags(p: argparse.ArgumentParser) -> None:
    """``--robot``, ``--goal``, ``--scene``, ``--obstacles`` and ``--seed``: the flags that
    choose a scene (:func:`resolve_scene`)."""
    from robopfnn.cli._paths import in_file
    from robopfnn.params import bounded
    from sim.registry import task_names

    p.add_argument("--robot", choices=task_names(),
                   help=f"robot (its task) [a scene file's robot, or {DEFAULT_ROBOT}]")
    p.add_argument("--goal", help="goal in metres (world frame): the arm's end effector X,Y,Z, "
                   "or a legged robot's place on the floor X,Y; write --goal=-0.1,0.2,0.2 when "
                   "X is negative")
    p.add_argument("--scene", type=in_file(), metavar="FILE",
                   help="the scene: a scene file (.toml, see 'robopfnn scene'), or an MJCF "
                   "course whose box, cylinder, sphere and capsule geoms are the obstacles "
                   "(.xml, with --goal)")
    p.add_argument("--obstacles", type=bounded(int, ge=0, le=12),
                   help="with --goal: this many random obstacles (0..12) round start and goal")
    p.add_argument("--seed", type=bounded(int, ge=0, le=2**32 - 1),
                   help="the scene of this seed (alone: the scene datagen and evaluate draw); "
                   "with --goal, the seed of its obstacles")  # fmt: skip


def resolve_scene(
    robot: str | None,
    scene_path: Path | None,
    goal: str | None,
    obstacles: int | None,
    seed: int | None,
) -> tuple[Task[Any, Any, Any], Scene, str]:
    """The task, the scene and how to name it: ``--scene FILE`` (a scene file, or an MJCF
    course of obstacles with ``--goal``), ``--seed S`` alone (the task's scene S), ``--goal``
    among the obstacles of ``--seed`` or ``--obstacles K`` drawn ones, or the default scene.

    Raises:
        RobopfnnError: flags that contradict each other, or what the file or task refuses.
    """
    from sim.registry import task_for

    if scene_path is not None:
        return _from_file(robot, scene_path, goal, obstacles, seed)
    task = task_for(robot or DEFAULT_ROBOT)
    if goal is None and obstacles is None:
        if seed is None:
            return task, task.default_scene(), "the default scene"
        return task, task.scene(seed), f"the scene of seed {seed} (--seed {seed})"
    scene = task.scene_for_goal(goal, obstacles, seed)
    flags = " ".join(
        f for f in (
            f"--goal={goal}" if goal is not None else "",
            f"--obstacles {obstacles}" if obstacles is not None else "",
            f"--seed {seed}" if seed is not None else "",
        ) if f
    )  # fmt: skip
    return task, scene, f"{len(scene.obstacles)} obstacles ({flags})"


def _from_file(
    robot: str | None, path: Path, goal: str | None, obstacles: int | None, seed: int | None
) -> tuple[Task[Any, Any, Any], Scene, str]:
    from sim.registry import task_for
    from sim.scene_file import SceneSpec, is_scene_file, load_scene

    if obstacles is not None or seed is not None:
        raise ConfigError("--scene gives the obstacles: --obstacles and --seed go without it")
    if is_scene_file(path):
        if goal is not None:
            raise ConfigError(f"{path} holds its goal: --goal goes with an MJCF course")
        task, scene = load_scene(path, robot)
        return task, scene, f"scene file {path} (--scene {path})"
    if path.suffix.lower() not in MJCF_SUFFIXES:
        raise ConfigError(f"--scene {path}: a scene file (.toml) or an MJCF course (.xml)")
    if goal is None:
        raise ConfigError(f"{path} is an MJCF course, obstacles only: give its --goal too")
    from sim.scene import ALL_KINDS
    from sim.scene_mjcf import obstacles_from_mjcf

    task = task_for(robot or DEFAULT_ROBOT)
    spec = SceneSpec(path, task.robot, {}, None, task.goal_from_text(goal), None,
                     obstacles_from_mjcf(path, kinds=ALL_KINDS))  # fmt: skip
    try:
        scene = task.scene_from_spec(spec)
    except ConfigError as exc:
        raise spec.error(str(exc)) from None
    return task, scene, f"MJCF course {path} (--scene {path} --goal={goal})"
