"""``play`` for a task whose goal moves (the arm's reach): a goal timeline instead of velocity
commands, headless, or a marker the user drags in MuJoCo's viewer
(:func:`sim.arm.follow.follow_goals`, :class:`sim.arm.viewer.GoalViewer`)."""

from __future__ import annotations

import argparse
import json
import os
from typing import Any

from robopfnn.cli._paths import chosen_model
from robopfnn.errors import ConfigError

RANDOM_SECONDS = 20.0
"""Length of a headless run on a random goal sequence [s]."""
VIEWER_SECONDS = 3600.0
"""Longest run in the viewer [s]."""


def play_goals(args: argparse.Namespace, task: Any) -> int:
    """Run ``task``'s robot under ``--goals``, a seeded random goal sequence (headless) or the
    viewer's marker; 0 when every goal was reached without an obstacle contact."""
    from robopfnn.models import default_model_path

    _refuse(args, task)
    scene, label = _scene(args, task)
    stage = task.stage(scene, None if args.headless else _draggable(scene))
    args.model = chosen_model(args.model)
    settings = task.rollout_config().settings()
    policy = stage.expert(settings) if args.expert else stage.pfnn(args.model)
    script, named = _script(args, stage)
    seconds = args.seconds or (VIEWER_SECONDS if script is None else script.duration_s)
    run, extra = _run(args, stage, policy, script, settings, seconds)
    summary = {
        **run.summary(),
        **extra,
        "robot": task.robot,
        "controller": "expert" if args.expert else "pfnn",
        "model": None if args.expert else str(args.model or default_model_path(task.robot)),
        "goals_from": named,
        "scene": label,
    }
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({**summary, "trace": run.trace()}, indent=1))
    _print(summary)
    done = summary["goals_reached"] == summary["goals"] and not summary["obstacle_contact_steps"]
    return 0 if done else 1


def _refuse(args: argparse.Namespace, task: Any) -> None:
    """Flags of the commanded robots, which a moving goal has no use for."""
    if args.commands is not None:
        raise ConfigError(f"the {task.robot}'s {task.name} task takes no velocity commands: "
                          "give it goals (--goals FILE)")  # fmt: skip
    if args.plot:
        raise ConfigError("--plot draws velocity commands; for goals keep --json or --video")
    task.check_style(args.style)


def _scene(args: argparse.Namespace, task: Any) -> tuple[Any, str]:
    """The scene and its name: ``--scene FILE``, ``--seed S`` (that seed's scene; with
    ``--open``, a goal drawn from S and no obstacles) or the default scene."""
    from robopfnn.cli._scene import resolve_scene

    if args.scene is not None:
        _, scene, label = resolve_scene(args.robot, args.scene, None, None, None)
        return scene, label
    if args.open:
        seed = args.seed or 0
        return task.scene_for_goal(None, 0, seed), f"no obstacles (goal of seed {seed})"
    if args.seed is not None:
        return task.scene(args.seed), f"the scene of seed {args.seed}"
    return task.default_scene(), "the default scene"


def _draggable(scene: Any) -> Any:
    from sim.arm.viewer import draggable_goal_model

    return draggable_goal_model(scene)


def _script(args: argparse.Namespace, stage: Any) -> tuple[Any, str]:
    """The goal timeline and how to name it: ``--goals FILE`` (each goal checked against the
    scene first), goals drawn from ``--seed`` (headless), or None: the viewer's marker."""
    import numpy as np

    from robopfnn.command.goals import read_goal_timeline
    from sim.arm.follow import check_timeline, random_goal_timeline

    if args.goals is not None:
        timeline = read_goal_timeline(args.goals)
        try:
            check_timeline(stage, timeline)
        except ConfigError as exc:
            raise ConfigError(f"{args.goals}: {exc}") from None
        return timeline, f"goals {args.goals}"
    if not args.headless:
        return None, "the viewer's marker"
    seed = args.seed or 0
    rng = np.random.default_rng([seed, 3])  # its own stream: the scene of the seed stays
    timeline = random_goal_timeline(stage, rng, args.seconds or RANDOM_SECONDS)
    return timeline, f"random goals of seed {seed}"


def _run(
    args: argparse.Namespace, stage: Any, policy: Any, script: Any, settings: Any, seconds: float
) -> tuple[Any, dict[str, Any]]:
    """The run headless (with a video if asked) or in the viewer, and what it adds to the
    summary."""
    from sim.arm.follow import follow_goals

    if args.headless:
        from sim.render import stage_recorder

        rec = None
        if args.video:
            rec = stage_recorder(stage, policy, settings.control_period_s, seconds, args.video)
        run = follow_goals(stage, policy, script, settings, seconds, on_frame=rec)
        if rec is None:
            return run, {}
        rec.save(args.video)
        rec.close()
        return run, {"video": str(args.video)}
    from sim.arm.viewer import GoalViewer

    if "DISPLAY" not in os.environ and "WAYLAND_DISPLAY" not in os.environ:
        raise ConfigError("no display for the viewer: use --headless (or run under Xvfb)")
    viewer = GoalViewer(stage, script)
    try:
        run = follow_goals(stage, policy, script or viewer, settings, seconds,
                           on_frame=viewer.frame, keep_going=viewer.running)  # fmt: skip
    finally:
        viewer.close()
    return run, {"late_steps": viewer.late_steps}


def _print(s: dict[str, Any]) -> None:
    print(f"play: {s['seconds']:.1f} s, {s['goals_reached']} of {s['goals']} goals reached, "
          f"{s['obstacle_contact_steps']} contact steps ({s['controller']}, {s['goals_from']}, "
          f"{s['scene']})")  # fmt: skip
    for i, seg in enumerate(s["segments"]):
        when = f"reached in {seg['reached_s']:.2f} s" if seg["reached"] else "not reached"
        print(f"  goal {i} at {seg['start_s']:.2f} s {tuple(seg['goal'])}: {when}, closest "
              f"{seg['min_error_m'] * 100:.1f} cm")  # fmt: skip
    for r in s["refused"]:
        print(f"  refused at {r['t']:.2f} s: {r['why']}")
