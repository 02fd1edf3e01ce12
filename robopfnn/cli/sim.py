"""``robopfnn datagen``, ``robopfnn rollout`` and ``robopfnn evaluate``: the simulated arm job.

Handlers import mujoco and the ``sim`` package lazily, so ``robopfnn --help`` stays fast.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
from typing import Any

from robopfnn.errors import ConfigError

ROLLOUT_KEYS = ("reached", "time_s", "final_error_m", "min_clearance_m", "collisions", "seed")
"""Keys every ``rollout --json`` file has (scripts may rely on them)."""


def register(sub: Any) -> None:
    """Add the simulation subcommands."""
    p = sub.add_parser(
        "datagen",
        help="expert demonstrations on random scenes -> PFNN training set",
        description="Run the mink expert on seeded random scenes in worker processes; keep the "
        "successful, physically executed reaches; write DIR/dataset.npz, DIR/episodes.jsonl "
        "(every seed with its outcome) and DIR/datagen_config.json.",
    )
    p.add_argument("--robot", default="arm", help="robot [arm]")
    p.add_argument("--episodes", type=int, default=100, help="number of episodes [100]")
    p.add_argument("-o", "--output", required=True, type=Path, help="output directory")
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="worker processes")
    p.add_argument("--seed", type=int, default=0, help="first episode seed [0]")
    p.add_argument(
        "--action-noise", type=float, default=0.03, help="executed-target noise [rad] [0.03]"
    )
    p.add_argument("--backend", choices=("process", "ray"), default="process")
    p.add_argument(
        "--handover-model",
        type=Path,
        help="DAgger-style: start each episode under this PFNN and record the expert's "
        "recovery after a random handover step",
    )
    p.add_argument(
        "--handover-clearance",
        type=float,
        default=0.0,
        help="with --handover-model: hand over earlier, as soon as a link comes closer than "
        "this to an obstacle [m] (0 = random step only) [0]",
    )
    p.add_argument(
        "--aggregation",
        choices=("handover", "relabel", "recover"),
        default="handover",
        help="with --handover-model: 'handover' records the expert's recovery after the "
        "handover step; 'relabel' (DAgger) lets the PFNN drive the whole episode and labels "
        "every state it visits with the expert's target from there; 'recover' relabels too, "
        "and where the PFNN stalls the expert drives on from there (with its own fallbacks) "
        "and that recovery is recorded [handover]",
    )
    p.add_argument(
        "--link-points",
        action=argparse.BooleanOptionalAction,
        default=False,
        help="add each link's point nearest to its nearest obstacle to the PFNN input [off]",
    )
    p.add_argument(
        "--expert-clearance",
        type=float,
        help="weight of the expert's soft clearance task, which keeps links off the hard 3 cm "
        "limit (0 = hard limit only) [sim.expert.ExpertConfig's default]",
    )
    p.add_argument(
        "--link-jacobian",
        action=argparse.BooleanOptionalAction,
        default=False,
        help="add each link's obstacle-distance gradient in joint space to the PFNN input [off]",
    )
    p.add_argument(
        "--goal-posture",
        action=argparse.BooleanOptionalAction,
        default=False,
        help="add the gap to the scene's collision-free goal posture to the PFNN input [off]",
    )
    p.add_argument(
        "--expert-witness-first",
        action=argparse.BooleanOptionalAction,
        default=False,
        help="when the expert stalls, first move in joint space toward the goal posture, then "
        "plan, then via points (default: plan, via points, goal posture) [off]",
    )
    p.add_argument("--append", type=Path, help="dataset whose rows are prepended to the output")
    p.set_defaults(func=_datagen)

    r = sub.add_parser(
        "rollout",
        help="drive the arm to a goal among obstacles with the PFNN (physics, closed loop)",
        description="The PFNN, fed measured state and obstacle features every control step, "
        "drives the arm until the end effector is within tolerance of the goal or time runs "
        "out. Without --goal a built-in default scene and goal are used; without --model the "
        "shipped default model. Prints one line; --json writes the summary (keys: "
        + ", ".join(ROLLOUT_KEYS)
        + ", ...).",
    )
    r.add_argument("--robot", default="arm", help="robot [arm]")
    r.add_argument(
        "--goal",
        help="end-effector goal X,Y,Z in metres (world frame); write --goal=-0.1,0.2,0.2 "
        "when X is negative",
    )
    r.add_argument("--obstacles", type=int, help="number of random obstacles")
    r.add_argument("--seed", type=int, help="seed of the random obstacles (and goal)")
    r.add_argument("--model", type=Path, help="PFNN model file (default: the shipped model)")
    r.add_argument("--expert", action="store_true", help="drive with the expert instead")
    r.add_argument("--max-time", type=float, default=10.0, help="time limit [s] [10]")
    r.add_argument("--video", type=Path, help="write an mp4 of the rollout")
    r.add_argument("--json", type=Path, help="write the result summary as JSON")
    r.set_defaults(func=_rollout)

    e = sub.add_parser(
        "evaluate",
        help="PFNN vs expert on held-out scenes: Markdown + JSON report and a plot",
    )
    e.add_argument("--robot", default="arm", help="robot [arm]")
    e.add_argument("--episodes", type=int, default=100, help="number of scenes [100]")
    e.add_argument("--seed", type=int, default=1_000_000, help="first held-out seed [1000000]")
    e.add_argument("--model", type=Path, help="PFNN model file (default: the shipped model)")
    e.add_argument("--json", type=Path, help="report JSON path [OUT/report.json]")
    e.add_argument(
        "-o", "--output", type=Path, default=Path("eval"), help="report directory [eval]"
    )
    e.set_defaults(func=_evaluate)


def _datagen(args: argparse.Namespace) -> int:
    from robopfnn.controller import ArmFeatureConfig
    from robopfnn.dataset import Dataset
    from sim.datagen import DatagenConfig, generate
    from sim.expert import ExpertConfig

    expert_kw: dict[str, Any] = {"witness_first": args.expert_witness_first}
    if args.expert_clearance is not None:
        expert_kw["clearance_cost"] = args.expert_clearance
    cfg = DatagenConfig(
        robot=args.robot,
        episodes=args.episodes,
        seed=args.seed,
        workers=args.workers,
        action_noise=args.action_noise,
        backend=args.backend,
        handover_model=None if args.handover_model is None else str(args.handover_model),
        handover_clearance_m=args.handover_clearance,
        aggregation=args.aggregation,
        features=ArmFeatureConfig(
            guide="field",
            link_points=args.link_points,
            goal_posture=args.goal_posture,
            link_jacobian=args.link_jacobian,
        ),
        expert=ExpertConfig(**expert_kw),
    )
    base = None if args.append is None else Dataset.load(args.append)
    ds, outcomes = generate(cfg, args.output, append=base)
    ok = sum(o.ok for o in outcomes)
    print(
        f"datagen: {ok}/{len(outcomes)} episodes kept, {ds.n} rows -> {args.output / 'dataset.npz'}"
    )
    return 0


def _rollout(args: argparse.Namespace) -> int:
    os.environ.setdefault("MUJOCO_GL", "egl")
    import numpy as np

    from sim.goals import parse_goal, scene_for_goal
    from sim.guide import GuideField
    from sim.pfnn_policy import load_arm_controller
    from sim.render import VideoRecorder
    from sim.robot import EE_SITE
    from sim.rollout import PFNNPolicy, RolloutConfig, expert_policy, run_episode
    from sim.scenes import compile_scene

    if args.robot != "arm":
        raise ConfigError(f"rollout supports robot 'arm' only so far, got {args.robot!r}")
    if not args.max_time > 0:
        raise ConfigError(f"--max-time must be > 0, got {args.max_time}")
    goal = parse_goal(args.goal) if args.goal is not None else None
    scene = scene_for_goal(args.robot, goal, obstacles=args.obstacles, seed=args.seed)
    model = compile_scene(scene)
    cfg = RolloutConfig(max_time_s=args.max_time)
    guide = GuideField(model)  # one route field, shared by the controller and the video
    policy: Any = (
        expert_policy(scene, model, cfg, guide=guide)
        if args.expert
        else PFNNPolicy(
            load_arm_controller(
                model,
                args.model,
                robot=args.robot,
                guide=guide,
                goal_posture=np.asarray(scene.q_goal),
            )
        )
    )
    rec = None
    if args.video:
        overlay = None
        if args.expert or policy.controller.builder.cfg.guide == "field":
            # the route the controller is steered along, drawn from the end effector
            ee = model.site(EE_SITE).id

            def overlay(data: Any) -> Any:
                return guide.world_route(data.site_xpos[ee])

        rec = VideoRecorder(overlay=overlay)
    res = run_episode(scene, policy, cfg, model=model, on_frame=rec)
    summary = res.summary()
    summary.update(
        goal=list(scene.goal),
        obstacles=len(scene.obstacles),
        controller="expert" if args.expert else "pfnn",
        model=None if args.expert else str(args.model or "default"),
    )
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
        f"min clearance {res.min_clearance_m * 100:.1f} cm, {res.collisions} collision steps "
        f"({summary['controller']}, {len(scene.obstacles)} obstacles, seed {scene.seed})"
        + (f", video {args.video}" if args.video else "")
    )
    return 0 if res.success else 1


def _evaluate(args: argparse.Namespace) -> int:
    from sim.evaluate import EvalConfig, evaluate

    cfg = EvalConfig(robot=args.robot, episodes=args.episodes, seed=args.seed)
    report = evaluate(cfg, args.output, args.model)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text((args.output / "report.json").read_text())
    p, e = report["pfnn"], report["expert"]
    print(
        f"evaluate: PFNN success {p['success_rate'] * 100:.1f} %, "
        f"expert {e['success_rate'] * 100:.1f} % "
        f"on {cfg.episodes} held-out scenes; report in {args.output}"
    )
    return 0
