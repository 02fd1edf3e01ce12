"""``robopfnn play``: steer a robot live in MuJoCo's viewer, or run the same loop headless."""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
from typing import Any

from robopfnn.cli._commands import LIVE_SOURCES
from robopfnn.cli._paths import chosen_model, in_file, model_file, out_file
from robopfnn.cli._play_character import add_character_flag
from robopfnn.errors import ConfigError
from robopfnn.params import bounded


def register(sub: Any) -> None:
    """Add ``play``."""
    from sim.registry import task_names

    p = sub.add_parser(
        "play",
        help="steer a legged robot live in the MuJoCo viewer (keys or a gamepad), or headless "
        "from a command timeline; move the arm's goal from a goal timeline",
        description="Each control step a command (forward speed, turn rate, stop) sets the "
        "PFNN's desired future trajectory, blended from the current motion as in the original "
        "PFNN demo. In the viewer: up/W and down/S step the speed, left/A and right/D the "
        "turn rate, space stops, R resets (a quarter of the range a press; MuJoCo's own "
        "viewer shortcuts stay on the same keys); a run walks one --style. --headless runs "
        "without a window: --commands FILE (JSON or CSV timeline) or a seeded random timeline "
        "(--seed S --seconds T); --video, --json and --plot keep what it did. Commands and "
        "the timeline format: docs/commands.md. The arm follows a goal that moves instead: "
        "--goals FILE (JSON: time and x, y, z per row), headless a seeded random sequence of "
        "reachable goals (--seed S, a new one every 4 s), in the viewer the green ball, moved "
        "with the mouse (double-click it, then Ctrl+right-drag); --json keeps, per goal, "
        "whether and when it was reached.",
    )
    p.add_argument("--robot", choices=task_names(), help="robot [quadruped]")
    add_character_flag(p)
    p.add_argument(
        "--scene",
        type=in_file(),
        metavar="FILE",
        help="obstacles of a scene file (.toml) [an open floor]",
    )
    p.add_argument(
        "--seed",
        type=bounded(int, ge=0, le=2**32 - 1),
        help="the random timeline's seed, and the obstacles of that seed's scene unless --open [0]",
    )
    p.add_argument("--open", action="store_true", help="an open floor, even with --seed")
    p.add_argument(
        "--commands",
        metavar="FILE|keyboard|gamepad",
        help="where commands come from: a timeline file (.json/.csv), or live "
        "keys or a gamepad (viewer only) [viewer: a gamepad when one is connected, "
        "else the keyboard; headless: a random timeline]",
    )
    p.add_argument(
        "--seconds",
        type=bounded(float, gt=0, le=3600),
        help="longest run [s] [headless: 20, or the timeline's end; viewer: 3600]",
    )
    p.add_argument("--goals", type=in_file(), metavar="FILE", help="the arm: a goal timeline "
                   "(.json) [headless: random goals of --seed; viewer: drag it]")  # fmt: skip
    p.add_argument("--model", type=model_file(), help="PFNN model [the robot's shipped model]")
    p.add_argument("--expert", action="store_true", help="steer the expert instead of the PFNN")
    p.add_argument(
        "--style",
        help="style to walk in (quadruped: trot-normal, trot-slow, walk-slow) [the robot's first]",
    )
    p.add_argument("--headless", action="store_true", help="no window")
    p.add_argument("--video", type=out_file(".mp4", ".gif"), help="headless: write a video")
    p.add_argument("--json", type=out_file(".json"), help="write the run's summary and trace")
    p.add_argument("--plot", type=out_file(".png"), help="draw commanded vs measured velocity")
    p.set_defaults(func=_play)  # fmt: skip


def _stage(args: argparse.Namespace) -> tuple[Any, Any, str]:
    """The task, its stage on the chosen floor, and the floor's name."""
    from robopfnn.cli._scene import resolve_scene
    from sim.registry import task_for

    task = task_for(args.robot)
    if not task.takes_commands:
        raise ConfigError(f"the {args.robot}'s {task.name} task takes no velocity commands")
    if args.scene is not None:
        task, scene, label = resolve_scene(args.robot, args.scene, None, None, None)
    elif args.seed is not None and not args.open:
        scene, label = task.scene(args.seed), f"the scene of seed {args.seed}"
    else:
        scene, label = task.command_scene(args.seed or 0), "an open floor"
    task.check_style(args.style)
    return task, task.stage(scene, style=args.style), label


def _source(args: argparse.Namespace, stage: Any) -> tuple[Any, str]:
    """The command source and how to name it."""
    import numpy as np

    from robopfnn.cli._commands import gamepad, timeline_or_live
    from robopfnn.command.sources import KeyboardSource, random_timeline

    ranges = stage.command_ranges()
    given = args.commands
    if given in LIVE_SOURCES and args.headless:
        raise ConfigError(f"--commands {given} is live: it needs the viewer (drop --headless)")
    timeline = timeline_or_live(given, ranges) if given is not None else None
    if timeline is not None:
        return timeline
    if args.headless:
        seed = args.seed or 0
        style = stage.style.name if stage.style is not None else None
        src = random_timeline(ranges, np.random.default_rng(seed), args.seconds or 20.0, style)
        return src, f"random timeline of seed {seed}"
    if given != "keyboard":
        pad = gamepad(ranges, required=given == "gamepad")
        if pad is not None:
            return pad, "gamepad"
    return KeyboardSource(ranges), "keyboard"


def _play(args: argparse.Namespace) -> int:
    from robopfnn.cli._play_goals import play_goals
    from sim.registry import task_for

    if args.video and not args.headless:
        raise ConfigError("--video records a headless run: add --headless")
    if args.character is not None:
        from robopfnn.cli._play_character import play_character

        return play_character(args)
    if args.follow_physics is not None:
        raise ConfigError("--follow-physics is for a robot following a --character")
    args.robot = args.robot or "quadruped"
    task = task_for(args.robot)
    if task.takes_goal_moves:
        return play_goals(args, task)
    if args.goals is not None:
        raise ConfigError(f"--goals moves a goal; the {args.robot} takes --commands")
    from sim.steer import run_summary

    task, stage, floor = _stage(args)
    args.model = chosen_model(args.model)
    settings = task.rollout_config().settings()
    policy = stage.expert(settings) if args.expert else stage.pfnn(args.model)
    source, named = _source(args, stage)
    seconds = args.seconds or getattr(source, "duration_s", 20.0 if args.headless else 3600.0)
    run, rec, session = _run(args, stage, policy, source, settings, seconds)
    window = stage.period_s()
    summary = {
        **run_summary(run, window),
        "robot": task.robot,
        "controller": "expert" if args.expert else "pfnn",
        "model": None if args.expert else str(args.model or _default_model(task.robot)),
        "commands": named,
        "floor": floor,
        "style": stage.style.name if stage.style is not None else None,
    }
    if session is not None:
        summary["late_steps"] = session.late_steps
    _outputs(args, run, rec, summary, window)
    _print(summary)
    return 1 if summary["fell"] else 0


def _default_model(robot: str) -> Path:
    from robopfnn.models import default_model_path

    return default_model_path(robot)


def _run(
    args: argparse.Namespace, stage: Any, policy: Any, source: Any, settings: Any, seconds: float
) -> tuple[Any, Any, Any]:
    """Run the loop headless (with a video recorder if asked) or in the viewer."""
    from sim.steer import run_commands

    if args.headless:
        rec = _recorder(args, stage, policy, settings, seconds) if args.video else None
        return run_commands(stage, policy, source, settings, seconds, on_frame=rec), rec, None
    from robopfnn.command.sources import KeyboardSource
    from sim.play import ViewerSession

    if "DISPLAY" not in os.environ and "WAYLAND_DISPLAY" not in os.environ:
        raise ConfigError("no display for the viewer: use --headless (or run under Xvfb)")
    keys = source if isinstance(source, KeyboardSource) else KeyboardSource(stage.command_ranges())
    session = ViewerSession(keys, stage.spec.base_body, policy)
    try:
        run = run_commands(stage, policy, source, settings, seconds, on_frame=session.frame,
                           on_command=session.command, keep_going=session.running,
                           stop_on_fall=False)  # fmt: skip
    finally:
        session.close()
    return run, None, session


def _recorder(
    args: argparse.Namespace, stage: Any, policy: Any, settings: Any, seconds: float
) -> Any:
    from sim.render import stage_recorder

    return stage_recorder(stage, policy, settings.control_period_s, seconds, args.video)


def _outputs(
    args: argparse.Namespace, run: Any, rec: Any, summary: dict[str, Any], w: float
) -> None:
    from sim.play import plot_run, run_trace

    if rec is not None:
        rec.save(args.video)
        rec.close()
        summary["video"] = str(args.video)
    if args.plot:
        title = f"{summary['robot']} ({summary['controller']}): {summary['commands']}"
        summary["plot"] = str(plot_run(run, w, args.plot, title))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({**summary, "trace": run_trace(run, w)}, indent=1))


def _print(s: dict[str, Any]) -> None:
    v, w = s["velocity_error_mps"], s["yaw_rate_error_radps"]
    err = "no judged steps" if v is None else f"velocity error {v:.3f} m/s, turn {w:.3f} rad/s"
    fell = f", FELL at {s['time_to_fall_s']:.2f} s" if s["fell"] else ", no fall"
    print(f"play: {s['seconds']:.1f} s, {err}{fell}, {s['contact_steps']} contact steps "
          f"({s['controller']}, {s['commands']}, {s['floor']})")  # fmt: skip
