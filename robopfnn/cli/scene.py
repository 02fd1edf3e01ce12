"""``robopfnn scene``: write any scene as a scene file, and draw it from above.

The scene comes from the same flags as ``rollout``'s (a seed, a goal among obstacles, a scene
file or an MJCF course, or the default), so ``rollout --scene course.toml`` then runs exactly
the episode those flags run.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import Any

from robopfnn.cli._paths import out_file
from robopfnn.errors import ConfigError


def register(sub: Any) -> None:
    """Add the ``scene`` subcommand."""
    from robopfnn.cli._scene import add_scene_flags

    p = sub.add_parser(
        "scene",
        help="write a scene (seeded, your goal, your file) as a scene file and/or a picture",
        description="Build the scene that rollout's scene flags name and write it as a scene "
        "file (-o course.toml: robot, start, goal, obstacles, floor; 'rollout --scene "
        "course.toml' gives the same episode) and/or draw it from above (--png: obstacles, "
        "start, goal and the planned route).",
    )
    add_scene_flags(p)
    p.add_argument("-o", "--output", type=out_file(".toml"), help="scene file to write")
    p.add_argument("--png", type=out_file(".png"), help="picture from above to write")
    p.add_argument("--name", help="the scene's name, written into the file")
    p.add_argument("--notes", help="notes written into the file")
    p.set_defaults(func=_scene)


def _scene(args: argparse.Namespace) -> int:
    os.environ.setdefault("MUJOCO_GL", "egl")
    from robopfnn.cli._scene import resolve_scene
    from sim.scene_file import write_scene_file

    if args.output is None and args.png is None:
        raise ConfigError("give -o FILE.toml, --png FILE.png or both")
    task, scene, label = resolve_scene(args.robot, args.scene, args.goal, args.obstacles,
                                       args.seed)  # fmt: skip
    wrote = []
    if args.output is not None:
        wrote.append(str(write_scene_file(scene, args.output, name=args.name, notes=args.notes)))
    if args.png is not None:
        wrote.append(str(_picture(task, scene, args.png, args.name or label.split(" (")[0])))
    print(f"scene: {task.robot}, {len(scene.obstacles)} obstacles, goal "
          f"{', '.join(f'{v:g}' for v in scene.goal)} ({label}) -> {', '.join(wrote)}")  # fmt: skip
    return 0


def _picture(task: Any, scene: Any, path: Path, title: str) -> Path:
    """The scene from above with the route the task plans from the start."""
    import mujoco
    import numpy as np

    from sim.scene_plot import plot_scene

    stage = task.stage(scene)
    data = mujoco.MjData(stage.model)
    adr = stage.model.jnt_qposadr[stage.model.actuator_trnid[:, 0]]
    data.qpos[adr] = scene.q_start
    mujoco.mj_forward(stage.model, data)
    overlay = stage.frame_overlay(None)
    route = None if overlay is None else np.asarray(overlay(data))
    return plot_scene(scene, path, route=route, title=f"{task.robot}: {title}")

