"""``play --character``: a PFNN trained on mocap steered as a kinematic character
(:mod:`robopfnn.motion.character`), headless from a command timeline or a seeded random one,
drawn as a skeleton in MuJoCo (:mod:`sim.character.skeleton`) and judged against its own
mocap (:mod:`robopfnn.motion.character_run`)."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Any

from robopfnn.cli._commands import LIVE_SOURCES
from robopfnn.cli._paths import chosen_model
from robopfnn.errors import ConfigError

RANDOM_SECONDS = 20.0
"""Length of a headless run on a random timeline [s]."""
VIEWER_SECONDS = 3600.0
"""Longest run in the viewer [s] (closing the window ends it sooner)."""


def add_character_flag(p: argparse.ArgumentParser) -> None:
    """Add ``--character`` to ``play``."""
    from robopfnn.motion.character_spec import CHARACTERS

    p.add_argument(
        "--character",
        choices=sorted(CHARACTERS),
        help="steer a kinematic character, a PFNN trained on mocap (--model; default: the "
        "character's shipped model), drawn as a skeleton: in the viewer by keys (arrows/WASD, "
        "Q/E, 1-9 and ,/. styles, 0 default, space stop, R reset) or --headless from a "
        "timeline; --robot R follows it (headless, retargeted by the replay's IK); --json "
        "keeps its foot sliding, bone-length and command errors",
    )
    p.add_argument(
        "--follow-physics",
        choices=("supported", "free"),
        help="with --character and --robot: also play the robot's following in physics, its "
        "base held by the replay's harness (supported) or on its own feet (free); the video "
        "shows it beside the kinematic target",
    )


def play_character(args: argparse.Namespace) -> int:
    """Run the character of ``--model``; 0 when it did not diverge."""
    from robopfnn.motion.character import Character
    from robopfnn.motion.character_run import judge_run
    from robopfnn.motion.character_spec import character_spec
    from robopfnn.pfnn.modelfile import load_model

    path = _refuse(args)
    model = load_model(path)
    spec = character_spec(model, args.character)
    source, named = _source(args, spec.ranges)
    default_s = RANDOM_SECONDS if args.headless else VIEWER_SECONDS
    seconds = args.seconds or getattr(source, "duration_s", default_s)
    map_path = _follow_map(args, spec) if args.robot is not None else None
    character = Character(model, spec=spec)
    run, late = _run(args, character, source, seconds)
    summary: dict[str, Any] = {
        **judge_run(run, spec),
        "character": args.character,
        "model": str(path),
        "commands": named,
        "mode": character.cfg.mode,
    }
    if map_path is not None:
        summary["follower"] = _follow(args, run, spec, map_path)
    if args.video:
        summary["video"] = str(args.video)
    if late is not None:
        summary["late_frames"] = late
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({**summary, "trace": _trace(run)}, indent=1))
    _print(summary)
    return 1 if summary["diverged"] else 0


def _run(args: argparse.Namespace, character: Any, source: Any, seconds: float
         ) -> tuple[Any, int | None]:  # fmt: skip
    """The run headless (with a video when asked) or in the viewer, and the viewer's late
    frames (None headless)."""
    from robopfnn.command.sources import KeyboardSource
    from robopfnn.motion.character_run import run_character
    from sim.character.skeleton import SkeletonScene, frame_hook, skeleton_recorder

    if args.headless and (not args.video or args.robot is not None):
        return run_character(character, source, seconds), None
    scene = SkeletonScene(character.spec)
    if args.headless:
        rec = skeleton_recorder(scene, seconds, args.video)
        try:
            run = run_character(character, source, seconds, on_frame=frame_hook(scene, rec))
            rec.save(args.video)
        finally:
            rec.close()
        return run, None
    from sim.character.live import CharacterViewer

    if "DISPLAY" not in os.environ and "WAYLAND_DISPLAY" not in os.environ:
        raise ConfigError("no display for the viewer: use --headless (or run under Xvfb)")
    keys = source if isinstance(source, KeyboardSource) else KeyboardSource(character.spec.ranges)
    viewer = CharacterViewer(scene, keys)
    try:
        run = run_character(character, source, seconds, on_frame=viewer.frame,
                            keep_going=viewer.running)  # fmt: skip
    finally:
        viewer.close()
    return run, viewer.late_steps


def _follow_map(args: argparse.Namespace, spec: Any) -> Path:
    """The map of the character's skeleton onto ``--robot``, checked against the skeleton
    before anything runs."""
    from robopfnn.cli.replay import SKELETON_MAPS
    from sim.replay.maps import check_skeleton, load_map, shipped_map_path

    path = shipped_map_path(args.robot, SKELETON_MAPS[spec.skeleton])
    contacts = [spec.joint_names[k] for k in spec.contact_joints]
    check_skeleton(load_map(path), spec.joint_names, contacts, f"the {args.character}")
    return path


def _follow(args: argparse.Namespace, run: Any, spec: Any, map_path: Path) -> dict[str, Any]:
    """The robot's kinematic following of the run, its metrics, and its video (``--video``:
    the replay's picture, the character's skeleton beside the robot)."""
    from robopfnn.cli.replay import joint_speeds
    from sim.character.follow import follow
    from sim.replay.metrics import kinematic_metrics

    rc, clip, _ = follow(run, spec, args.robot, joint_speeds(args.robot), map_path,
                         progress=sys.stderr.isatty())  # fmt: skip
    metrics = kinematic_metrics(rc)
    out: dict[str, Any] = {"robot": args.robot, "map": str(map_path), "mode": "kinematic",
                           **_flat(metrics)}  # fmt: skip
    physics = None
    if args.follow_physics is not None:
        from sim.replay.playback import dynamic_replay

        dynamic, physics = dynamic_replay(rc, base=args.follow_physics)
        out["physics"] = {"base": args.follow_physics, **_flat(dynamic)}
    if args.video:
        from sim.replay.video import write_video

        write_video(rc, clip, args.video, physics=physics)
    return out


def _flat(metrics: dict[str, Any]) -> dict[str, Any]:
    """The figures of ``metrics`` that are not tables."""
    return {k: v for k, v in metrics.items() if not isinstance(v, dict)}


def _refuse(args: argparse.Namespace) -> Path:
    """The model file; refuses what a character run has no use for."""
    if args.follow_physics is not None and args.robot is None:
        raise ConfigError("--follow-physics plays a robot's following: add --robot")
    if args.robot is not None and not args.headless:
        raise ConfigError("a robot follows the character headless (its poses are retargeted "
                          "after the run): add --headless")  # fmt: skip
    for flag, given in (("--expert", args.expert), ("--goals", args.goals),
                        ("--scene", args.scene), ("--plot", args.plot)):  # fmt: skip
        if given:
            raise ConfigError(f"{flag} is for the robots; a character takes --commands")
    path = chosen_model(args.model)
    if path is not None:
        return path
    from robopfnn.models import default_model_path, shipped_robots

    if args.character not in shipped_robots():
        raise ConfigError(
            f"--character {args.character} needs --model MODEL (a PFNN trained on mocap: "
            "label -> dataset -> train); none ships for it"
        )
    return default_model_path(args.character)


def _source(args: argparse.Namespace, ranges: Any) -> tuple[Any, str]:
    """A timeline file's source; headless a seeded random timeline within the mocap's ranges,
    in the viewer a gamepad when one is connected, else the keyboard."""
    import numpy as np

    from robopfnn.cli._commands import gamepad, timeline_or_live
    from robopfnn.command.sources import KeyboardSource, random_timeline

    given = args.commands
    if given in LIVE_SOURCES and args.headless:
        raise ConfigError(f"--commands {given} is live: it needs the viewer (drop --headless)")
    found = timeline_or_live(given, ranges) if given is not None else None
    if found is not None:
        return found
    if not args.headless:
        pad = gamepad(ranges, required=given == "gamepad") if given != "keyboard" else None
        return (pad, "gamepad") if pad is not None else (KeyboardSource(ranges), "keyboard")
    seed = args.seed or 0
    rng = np.random.default_rng(seed)
    return random_timeline(
        ranges, rng, args.seconds or RANDOM_SECONDS
    ), f"random timeline of seed {seed}"


def _trace(run: Any) -> dict[str, Any]:
    """Per frame: time, command, root pose, predicted contacts, phase."""
    return {
        "t": run.t.round(4).tolist(),
        "commanded": run.commanded.round(4).tolist(),
        "root": run.root.round(4).tolist(),
        "contacts": run.contacts.round(3).tolist(),
        "phase": run.phase.round(4).tolist(),
    }


def _print(s: dict[str, Any]) -> None:
    def f(key: str) -> str:
        v = s[key]
        return "n/a" if v is None else f"{v:.4f}"

    print(f"play --character {s['character']}: {s['seconds']:.1f} s, {s['distance_m']:.1f} m; "
          f"speed error {f('speed_error_median_mps')} m/s, turn {f('yaw_rate_error_median_radps')} "
          f"rad/s; foot sliding {f('foot_sliding_median_m_per_frame')} m/frame (mocap "
          f"{f('mocap_foot_sliding_median_m_per_frame')}); bone error max "
          f"{f('bone_length_error_max_m')} m; {'DIVERGED' if s['diverged'] else 'no divergence'}"
          f" ({s['commands']})")  # fmt: skip
