"""``play --character``: a PFNN trained on mocap steered as a kinematic character
(:mod:`robopfnn.motion.character`), headless from a command timeline or a seeded random one,
drawn as a skeleton in MuJoCo (:mod:`sim.character.skeleton`) and judged against its own
mocap (:mod:`robopfnn.motion.character_run`)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from robopfnn.cli._commands import LIVE_SOURCES
from robopfnn.cli._paths import chosen_model
from robopfnn.errors import ConfigError

RANDOM_SECONDS = 20.0
"""Length of a headless run on a random timeline [s]."""


def add_character_flag(p: argparse.ArgumentParser) -> None:
    """Add ``--character`` to ``play``."""
    from robopfnn.motion.character_spec import CHARACTERS

    p.add_argument(
        "--character",
        choices=sorted(CHARACTERS),
        help="steer a kinematic character: a PFNN trained on mocap (--model), headless, drawn "
        "as a skeleton; --json keeps its foot sliding, bone-length and command errors",
    )


def play_character(args: argparse.Namespace) -> int:
    """Run the character of ``--model``; 0 when it did not diverge."""
    from robopfnn.motion.character import Character
    from robopfnn.motion.character_run import judge_run, run_character
    from robopfnn.motion.character_spec import character_spec
    from robopfnn.pfnn.modelfile import load_model

    path = _refuse(args)
    model = load_model(path)
    spec = character_spec(model, args.character)
    source, named = _source(args, spec.ranges)
    seconds = args.seconds or getattr(source, "duration_s", RANDOM_SECONDS)
    character = Character(model, spec=spec)
    scene = rec = None
    hook = None
    if args.video:
        from sim.character.skeleton import SkeletonScene, frame_hook, skeleton_recorder

        scene = SkeletonScene(spec)
        rec = skeleton_recorder(scene, seconds, args.video)
        hook = frame_hook(scene, rec)
    run = run_character(character, source, seconds, on_frame=hook)
    summary: dict[str, Any] = {
        **judge_run(run, spec),
        "character": args.character,
        "model": str(path),
        "commands": named,
        "mode": character.cfg.mode,
    }
    if rec is not None:
        summary["video"] = str(rec.save(args.video))
        rec.close()
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({**summary, "trace": _trace(run)}, indent=1))
    _print(summary)
    return 1 if summary["diverged"] else 0


def _refuse(args: argparse.Namespace) -> Path:
    """The model file; refuses what a character run has no use for."""
    if args.robot is not None:
        raise ConfigError("a robot following the character (--robot with --character) is not "
                          "built yet; drop --robot")  # fmt: skip
    for flag, given in (("--expert", args.expert), ("--goals", args.goals),
                        ("--scene", args.scene), ("--plot", args.plot)):  # fmt: skip
        if given:
            raise ConfigError(f"{flag} is for the robots; a character takes --commands")
    if not args.headless:
        raise ConfigError("the character viewer is not built yet: add --headless")
    path = chosen_model(args.model)
    if path is None:
        raise ConfigError(
            f"--character {args.character} needs --model MODEL (a PFNN trained on mocap: "
            "label -> dataset -> train); none ships yet"
        )
    return path


def _source(args: argparse.Namespace, ranges: Any) -> tuple[Any, str]:
    """A timeline file's source, or a seeded random timeline within the mocap's ranges."""
    import numpy as np

    from robopfnn.cli._commands import timeline_or_live
    from robopfnn.command.sources import random_timeline

    if args.commands in LIVE_SOURCES:
        raise ConfigError(f"--commands {args.commands} is live: it needs the viewer")
    if args.commands is not None:
        found = timeline_or_live(args.commands, ranges)
        assert found is not None
        return found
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
