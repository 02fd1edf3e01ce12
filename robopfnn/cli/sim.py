"""``robopfnn datagen``, ``robopfnn rollout`` and ``robopfnn evaluate``: the simulated jobs.

Each works on the task of ``--robot`` (:mod:`sim.task`). Flags come from the config dataclasses
(:func:`robopfnn.params.add_flags`), so ranges and defaults are declared once. Handlers import
mujoco and the ``sim`` package lazily, so ``robopfnn --help`` stays fast.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
from pathlib import Path
from typing import Any

from robopfnn.cli._paths import (
    check_output_file,
    chosen_model,
    in_file,
    in_path,
    model_file,
    out_dir,
    out_file,
)
from robopfnn.errors import ConfigError
from robopfnn.params import bounded, flag_name

MODEL_HELP = (
    "PFNN model: a model file, or a robot's name (or 'default') for its shipped model "
    "[the robot's shipped model]"
)

ROLLOUT_KEYS = ("reached", "time_s", "final_error_m", "min_clearance_m", "collisions", "seed")
"""Keys every ``rollout --json`` file has (scripts may rely on them)."""


def register(sub: Any) -> None:
    """Add the simulation subcommands."""
    _register_datagen(sub)
    _register_rollout(sub)
    _register_evaluate(sub)


def _register_datagen(sub: Any) -> None:
    from robopfnn.params import add_flags
    from sim.config import DatagenConfig

    p = sub.add_parser(
        "datagen",
        help="expert demonstrations on random scenes -> PFNN training set",
        description="Run the robot task's expert on seeded random scenes in worker processes; "
        "keep the successful, physically executed runs; write DIR/dataset.npz, "
        "DIR/episodes.jsonl (every seed with its outcome) and DIR/datagen_config.json.",
    )
    p.add_argument("-o", "--output", required=True, type=out_dir(), help="output directory")
    add_flags(p, DatagenConfig, defaults={"workers": os.cpu_count() or 1})
    p.add_argument(
        "--handover-model",
        type=in_file(),
        help="aggregate data with this PFNN (see --aggregation): by default it drives first "
        "and the expert's recovery after a random handover step is recorded",
    )
    for group, cls in zip(("PFNN input (arm)", "expert (arm)"), _flag_groups(), strict=True):
        add_flags(p.add_argument_group(group), cls)
    p.add_argument(
        "--append", type=in_file(), help="dataset whose rows are prepended to the output"
    )
    p.add_argument(
        "--scene",
        type=in_path(),
        metavar="FILE_OR_DIR",
        help="train on your course: every episode runs on this scene file (a folder: its "
        "*.toml files in turn), the seeds drawing only the noise",
    )
    p.add_argument(
        "--append-stride",
        type=bounded(int, ge=1, le=1000),
        default=1,
        metavar="K",
        help="with --append: keep every K-th of its rows (the new rows all) [1]",
    )
    p.set_defaults(func=_datagen)


def _register_rollout(sub: Any) -> None:
    from robopfnn.cli._scene import add_scene_flags
    from robopfnn.params import add_flags
    from sim.config import RolloutConfig

    r = sub.add_parser(
        "rollout",
        help="drive a robot to a goal among obstacles with the PFNN (physics, closed loop)",
        description="The PFNN, fed measured state and obstacle features every control step, "
        "drives the robot until it is within tolerance of the goal or time runs out. Without "
        "--goal a built-in default scene and goal are used; --seed S alone replays scene S of "
        "datagen and evaluate exactly; without --model the shipped default model. Prints one "
        "line; --json writes the summary (keys: " + ", ".join(ROLLOUT_KEYS) + ", ...).",
    )
    add_scene_flags(r)
    r.add_argument("--model", type=model_file(), help=MODEL_HELP)
    r.add_argument("--expert", action="store_true", help="drive with the expert instead")
    r.add_argument(
        "--style",
        help="legged style, a gait at a speed class (quadruped: trot-normal, trot-slow, "
        "walk-slow) [the robot's first; a model without a style input walks only that one]",
    )
    r.add_argument(
        "--mode",
        choices=("dynamic", "kinematic"),
        default="dynamic",
        help="dynamic: physics; kinematic: no dynamics, the robot posed where the controller "
        "says each step (a legged robot's base moved by the PFNN's predicted velocity), "
        "contacts still checked, to see what the network intends [dynamic]",
    )
    r.add_argument(
        "--runtime",
        choices=("cubic", "linear", "constant"),
        default="cubic",
        help="PFNN runtime: exact cubic phase function, or 10 / 50 precomputed phases [cubic]",
    )
    add_flags(r, RolloutConfig, omit_defaults="the robot's; arm: 10 s, 2 cm")
    r.add_argument("--video", type=out_file(".mp4", ".gif"), help="write a video of the rollout")
    r.add_argument("--json", type=out_file(".json"), help="write the result summary as JSON")
    r.set_defaults(func=_rollout)


def _register_evaluate(sub: Any) -> None:
    from robopfnn.params import add_flags
    from sim.config import EvalConfig

    e = sub.add_parser(
        "evaluate",
        help="PFNN vs expert on held-out scenes: Markdown + JSON report and a plot",
    )
    add_flags(e, EvalConfig)
    e.add_argument("--model", type=model_file(), help=MODEL_HELP)
    e.add_argument(
        "--scene",
        type=in_path(),
        metavar="FILE_OR_DIR",
        help="evaluate on your own scenes: a scene file, or a folder of them (*.toml), "
        "instead of the held-out seeds (the files' robot)",
    )
    e.add_argument("--json", type=out_file(".json"), help="report JSON path [OUT/report.json]")
    e.add_argument("-o", "--output", type=out_dir(), default=Path("eval"), help="report dir [eval]")
    e.set_defaults(func=_evaluate)


def _datagen(args: argparse.Namespace) -> int:
    from robopfnn.dataset import Dataset
    from robopfnn.params import from_args
    from sim.datagen import DatagenConfig, generate
    from sim.registry import task_for

    if args.append is None and args.append_stride != 1:
        raise ConfigError("--append-stride thins the rows of --append: give --append too")
    base = None if args.append is None else Dataset.load(args.append).every(args.append_stride)
    task = task_for(args.robot)
    own = task.flag_settings()
    mine = {cls for cls, _ in own.values()}
    for cls in _flag_groups():
        if cls not in mine:
            _refuse_flags(args, cls)
    cfg = from_args(
        DatagenConfig,
        args,
        handover_model=None if args.handover_model is None else str(args.handover_model),
        scene=None if args.scene is None else str(args.scene),
        **{name: from_args(cls, args, **fixed) for name, (cls, fixed) in own.items()},
    )
    cfg = task.resolve(cfg)  # the task's defaults and checks, before any episode
    ds, outcomes = generate(cfg, args.output, append=base)
    ok = sum(o.ok for o in outcomes)
    print(
        f"datagen: {ok}/{len(outcomes)} episodes kept, {ds.n} rows -> {args.output / 'dataset.npz'}"
    )
    return 0


def _flag_groups() -> tuple[type, ...]:
    """The settings classes whose flags ``datagen`` offers beside its own (each task says
    which it reads: :meth:`sim.task.Task.flag_settings`)."""
    from robopfnn.controller import ArmFeatureConfig
    from sim.arm.expert_config import ExpertConfig

    return (ArmFeatureConfig, ExpertConfig)


def _refuse_flags(args: argparse.Namespace, cls: type) -> None:
    """Flags of ``cls`` mean nothing for a task that does not read them: refuse them."""
    for f in dataclasses.fields(cls):
        if "bound" in f.metadata and getattr(args, f.name, f.default) != f.default:
            raise ConfigError(f"{flag_name(f)} is not a flag of the {args.robot}'s task")


def _check_model_file(path: Path, robot: str) -> None:
    """Refuse a damaged model file, or one for another robot, at once.

    Raises:
        RobopfnnError: what the model file loader says.
    """
    from robopfnn.pfnn.modelfile import load_model

    load_model(path, robot=robot)


def _rollout(args: argparse.Namespace) -> int:
    os.environ.setdefault("MUJOCO_GL", "egl")
    from robopfnn.cli._scene import resolve_scene
    from robopfnn.models import default_model_path
    from sim.render import stage_recorder
    from sim.rollout import run_episode

    task, scene, label = resolve_scene(args.robot, args.scene, args.goal, args.obstacles,
                                       args.seed)  # fmt: skip
    args.model = chosen_model(args.model)
    if args.model is not None and not args.expert:
        _check_model_file(args.model, task.robot)
    task.check_style(args.style)
    given = {f: getattr(args, f) for f in ("max_time_s", "tolerance_m") if hasattr(args, f)}
    cfg = task.rollout_config(**given)
    stage = task.stage(scene, style=args.style)
    policy: Any = (
        stage.expert(cfg.settings()) if args.expert else stage.pfnn(args.model, args.runtime)
    )
    rec = None
    if args.video:
        seconds = stage.time_limit_s(cfg.settings())
        rec = stage_recorder(stage, policy, cfg.control_period_s, seconds, args.video)
    res = run_episode(
        scene, policy, cfg, stage=stage, on_frame=rec, kinematic=args.mode == "kinematic"
    )
    summary = res.summary()
    summary.update(
        robot=task.robot,
        scene=label,
        goal=list(scene.goal),
        obstacles=len(scene.obstacles),
        controller="expert" if args.expert else "pfnn",
        mode=args.mode,
        model=None if args.expert else str(args.model or default_model_path(task.robot)),
    )
    if args.style is not None:
        summary["style"] = args.style
    if rec is not None:
        rec.save(args.video)
        rec.close()
        summary["video"] = str(args.video)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(summary, indent=1))
    word = "reached" if res.reached else "NOT reached"
    print(
        f"rollout: goal {word} in {res.time_s:.2f} s, "
        f"final error {res.final_error_m * 100:.1f} cm, "
        f"min clearance {res.min_clearance_m * 100:.1f} cm, {res.collisions} collision steps"
        + (f", fell ({res.falls} steps)" if res.falls else "")
        + f" ({summary['controller']}, {label})"
        + (f", video {args.video}" if args.video else "")
    )
    return 0 if res.success else 1


def _evaluate(args: argparse.Namespace) -> int:
    from robopfnn.params import from_args
    from sim.evaluate import EvalConfig, evaluate
    from sim.registry import task_for

    args.model = chosen_model(args.model)
    scenes = None if args.scene is None else _scene_set(args.scene, args.robot)
    robot = args.robot if scenes is None else scenes[0][1].robot
    cfg = task_for(robot).resolve(from_args(EvalConfig, args, robot=robot))
    if scenes is not None:
        cfg = dataclasses.replace(cfg, episodes=len(scenes))
    if args.model is not None:
        _check_model_file(args.model, cfg.robot)
    for name in ("report.json", "report.md", "report.png"):
        check_output_file(args.output / name)
    if cfg.task == "command":
        return _evaluate_commands(cfg, args)
    report = evaluate(cfg, args.output, args.model, scenes)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text((args.output / "report.json").read_text())
    p, e = report["pfnn"], report["expert"]
    print(
        f"evaluate: PFNN success {p['success_rate'] * 100:.1f} %, "
        f"expert {e['success_rate'] * 100:.1f} % "
        f"on {cfg.episodes} {'scenes of yours' if scenes else 'held-out scenes'}; "
        f"report in {args.output}"
    )
    return 0


def _evaluate_commands(cfg: Any, args: argparse.Namespace) -> int:
    from sim.command_eval import evaluate_commands

    if args.scene is not None:
        raise ConfigError("--task command walks open floors: it takes no --scene")
    report = evaluate_commands(cfg, args.output, args.model)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text((args.output / "report.json").read_text())
    p, e = report["pfnn"], report["expert"]
    fmt = lambda v: "-" if v is None else f"{v:.3f}"  # noqa: E731
    print(
        f"evaluate: velocity error median PFNN {fmt(p['velocity_error_median_mps'])} m/s "
        f"(expert {fmt(e['velocity_error_median_mps'])}), turn rate "
        f"{fmt(p['yaw_rate_error_median_radps'])} rad/s "
        f"(expert {fmt(e['yaw_rate_error_median_radps'])}), falls {p['fall_rate'] * 100:.0f} % "
        f"(expert {e['fall_rate'] * 100:.0f} %) on {cfg.episodes} held-out timelines; "
        f"report in {args.output}"
    )
    return 0


def _scene_set(path: Path, robot: str) -> list[tuple[str, Any]]:
    """The scenes of a scene file or of a folder's ``*.toml`` files (the files' robot;
    ``robot``, the flag's, must agree unless it is the flag's default)."""
    from sim.config import EvalConfig
    from sim.scene_file import load_scene_set

    out = load_scene_set(path)
    theirs = out[0][1].robot
    default = next(f.default for f in dataclasses.fields(EvalConfig) if f.name == "robot")
    if robot not in (theirs, default):
        raise ConfigError(f"--scene {path}: scenes of the {theirs}, not of the {robot}")
    return out
