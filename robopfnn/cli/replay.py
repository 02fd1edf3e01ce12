"""``robopfnn replay``: a BVH clip retargeted onto a robot, played in sim and on the rig.

``robopfnn replay CLIP.bvh --robot arm|biped|quadruped [--map FILE] [--mode kinematic|dynamic]
[--base free|fixed|supported] [--start S --end E] [--speed F] [--video out.mp4]
[--json out.json] [-o clip.npz] [--port P | --dry-run]``: labels the clip
(:mod:`robopfnn.motion.labelling`), retargets it by IK (:mod:`sim.replay`) with the shipped
map of its skeleton (``models_xml/<robot>/maps/``) or ``--map``, prints a one-line JSON
summary and writes what was asked. With ``--port`` or ``--dry-run`` the joint trajectory
(home -> first pose at servo speed, then the clip) streams through the bridge's safe loop,
exactly as ``robopfnn deploy --trajectory`` streams a file.
Exit code 0 when everything ran (and streamed), 1 when streaming stopped early.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import sys
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Literal

from robopfnn.cli._paths import VIDEO_SUFFIXES, in_file, out_file
from robopfnn.errors import ConfigError
from robopfnn.params import add_flags, check_fields, from_args, param

log = logging.getLogger(__name__)

SKELETON_MAPS = {"biped": "bandai", "quadruped": "dog"}
"""Shipped map of each mocap skeleton kind the labeller recognises."""


@dataclass(frozen=True)
class ReplayOptions:
    """The numeric and choice flags of ``robopfnn replay``."""

    robot: Literal["arm", "biped", "quadruped"] = param("arm", "robot to replay on")
    mode: Literal["kinematic", "dynamic"] = param(
        "kinematic", "kinematic: the retargeted poses; dynamic: tracked in physics"
    )
    base: Literal["free", "fixed", "supported"] = param(
        "free",
        "dynamic mode, legged robots: free (on its feet), fixed (welded where it "
        "starts) or supported (a soft harness along the kinematic base path)",
    )
    start: float = param(0.0, "clip start [s]", ge=0, le=1e5)
    end: float | None = param(None, "clip end [s] (default: its end)", gt=0, le=1e5)
    speed: float = param(1.0, "play the clip this many times faster", gt=0, le=10)
    rate: float | None = param(None, "streaming rate [Hz] with --port/--dry-run (default: 50 "
                               "for a legged robot, the rate its balance is checked at in "
                               "physics; 100 for the arm)", gt=0, le=1000)  # fmt: skip
    max_step: float = param(0.05, "max change per streaming tick [rad]", gt=0, le=1)

    def __post_init__(self) -> None:
        check_fields(self, "replay")
        if self.end is not None and self.end <= self.start:
            raise ConfigError(f"replay --end {self.end:g} must be after --start {self.start:g}")


LEGGED_RATE_HZ = 50.0
"""replay's streaming rate for a legged robot [Hz]: the control rate its clips are checked at
in physics (dynamic mode, :mod:`sim.replay.slowing`). On the physics rig the biped stood
through 5 of 5 Bandai takes streamed at 50 Hz and 3 of 5 at 100 Hz (docs/benchmarks.md)."""

ARM_RATE_HZ = 100.0
"""replay's streaming rate for the arm [Hz]."""


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add ``replay``."""
    p = sub.add_parser(
        "replay", help="retarget a BVH clip onto a robot and play it (sim, rig)",
        description="Retarget a BVH clip onto a robot by IK (mink) and play it kinematically or "
                    "in physics; with --port/--dry-run stream it to the servo rig.",
    )  # fmt: skip
    p.add_argument("clip", type=in_file(), metavar="CLIP.bvh")
    add_flags(p, ReplayOptions)
    p.add_argument(
        "--map",
        type=in_file(),
        default=None,
        metavar="FILE",
        help="retarget map (.toml/.json; default: the shipped map of the skeleton)",
    )
    p.add_argument(
        "--video",
        type=out_file(*VIDEO_SUFFIXES),
        default=None,
        help="side-by-side video: the mocap skeleton, the kinematic target and, in dynamic "
        "mode, the robot in physics",
    )
    p.add_argument("--json", type=out_file(".json"), default=None, help="summary JSON")
    p.add_argument(
        "-o",
        "--output",
        type=out_file(".npz"),
        default=None,
        metavar="CLIP.npz",
        help="the retargeted motion as a clip file (for PFNN training)",
    )
    p.add_argument("--port", default=None, help="stream to the servos on this port")
    p.add_argument("--dry-run", action="store_true", help="stream into an in-process mock rig")
    p.add_argument(
        "--servo-map",
        type=in_file(),
        default=None,
        metavar="PATH",
        help="servos.toml for streaming (default as in deploy)",
    )
    p.add_argument(
        "--log",
        type=out_file(".csv", beside=(".png", ".json")),
        default=Path("replay_log.csv"),
        help="streaming log (with --port/--dry-run)",
    )
    p.add_argument("--slow-to-stand", action=argparse.BooleanOptionalAction, default=True,
                   help="a legged robot on its own feet (dynamic mode --base free, or "
                        "streaming): slow the clip before each fall in physics until it "
                        "stands through it")  # fmt: skip
    p.add_argument(
        "--progress",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="progress bar while retargeting",
    )
    p.set_defaults(func=_cmd_replay)


def joint_speeds(robot: str) -> dict[str, float]:
    """No-load speed [rad/s] of each joint's servo (shipped servo map, e-manual data)."""
    import models_xml
    from hardware.control_table import SERVO_MODELS
    from hardware.servo_map import load_servo_map

    servo_map = load_servo_map(models_xml.servos_toml(robot))
    return {s.joint: SERVO_MODELS[s.model].no_load_speed_rad_s for s in servo_map.servos}


def _cmd_replay(args: argparse.Namespace) -> int:
    opts: ReplayOptions = from_args(ReplayOptions, args)
    if args.port is not None and args.dry_run:
        raise ConfigError("give at most one of --port P or --dry-run")
    from robopfnn.motion.labelling import label_file
    from sim.replay.maps import load_map, replay_model, shipped_map_path
    from sim.replay.metrics import kinematic_metrics
    from sim.replay.pipeline import retarget_clip

    clip = crop(label_file(args.clip), opts.start, opts.end)
    map_path = args.map or shipped_map_path(opts.robot, _skeleton_map(clip.skeleton, opts.robot))
    rmap = load_map(map_path)
    model = replay_model(opts.robot, rmap)
    rc = retarget_clip(clip, opts.robot, model, rmap, joint_speeds(opts.robot), speed=opts.speed,
                       progress=args.progress and sys.stderr.isatty())  # fmt: skip
    rc, slowing = _slowed_to_stand(rc, opts, args)
    summary: dict[str, Any] = {
        "clip": str(args.clip),
        "robot": opts.robot,
        "map": str(map_path),
        "mode": opts.mode,
        **kinematic_metrics(rc),
        **slowing,
    }
    physics = None
    if opts.mode == "dynamic":
        from sim.replay.playback import dynamic_replay

        metrics, physics = dynamic_replay(rc, base=opts.base)
        summary.update(metrics)
    if args.output is not None:
        from robopfnn.motion.clip import save_clip
        from sim.replay.export import to_clip

        summary["output"] = str(save_clip(to_clip(rc, clip, str(map_path)), args.output))
    if args.video is not None:
        from sim.replay.video import write_video

        summary["video"] = str(write_video(rc, clip, args.video, physics=physics))
    code = 0
    if args.port is not None or args.dry_run:
        stream = stream_to_rig(rc, opts, args)
        summary["stream"] = stream
        code = 0 if stream["reason_ok"] else 1
    summary["config"] = {**asdict(opts), "map": str(map_path)}
    if args.json is not None:
        args.json.write_text(json.dumps(summary, indent=2), encoding="utf-8")
    brief = {k: v for k, v in summary.items() if not isinstance(v, dict)}
    print(json.dumps(brief))
    return code


def _slowed_to_stand(rc: Any, opts: ReplayOptions, args: argparse.Namespace
                     ) -> tuple[Any, dict[str, Any]]:  # fmt: skip
    """``rc`` slowed until a legged robot on its own feet stands through it in physics
    (:mod:`sim.replay.slowing`) where it will be played so (dynamic mode on a free base, or
    streamed) and ``--slow-to-stand`` holds, and ``{"slowing": what was done}`` (else ``{}``)."""
    from sim.robot import robot_info

    streamed = args.port is not None or args.dry_run
    free = (opts.mode == "dynamic" and opts.base == "free") or streamed
    if not (args.slow_to_stand and free and robot_info(opts.robot).floating):
        return rc, {}
    from dataclasses import asdict

    from sim.replay.slowing import slowed_until_standing

    rc, slow = slowed_until_standing(rc)
    if not slow.stood:
        log.warning("the %s falls in physics even slowed %d times (at %s s): played as it is",
                    opts.robot, slow.tries, ", ".join(f"{t:.2f}" for t in slow.falls_s))
    return rc, {"slowing": asdict(slow)}


def _skeleton_map(skeleton: str, robot: str) -> str:
    """The shipped map name of ``skeleton`` clips (whether ``robot`` has one, the map
    lookup says: the arm has the human's only)."""
    return SKELETON_MAPS[skeleton]


def crop(clip: Any, start: float, end: float | None) -> Any:
    """Frames of ``clip`` from ``start`` to ``end`` [s]; ConfigError if none are left."""
    from dataclasses import replace

    import numpy as np

    i0 = round(start * clip.fps)
    i1 = clip.n_frames if end is None else min(clip.n_frames, round(end * clip.fps) + 1)
    if i1 - i0 < 2:
        raise ConfigError(
            f"--start/--end leave {max(0, i1 - i0)} frame(s) of the clip "
            f"({clip.duration_s:.2f} s long)"
        )
    cut = slice(i0, i1)
    return replace(
        clip,
        positions=clip.positions[cut],
        rotations=clip.rotations[cut],
        root_position=clip.root_position[cut],
        root_forward=clip.root_forward[cut],
        contacts=clip.contacts[cut],
        phase=clip.phase[cut],
        labels={k: np.asarray(v[cut]) for k, v in clip.labels.items()},
    )


def stream_to_rig(rc: Any, opts: ReplayOptions, args: argparse.Namespace) -> dict[str, Any]:
    """Write the joint trajectory (home lead-in + clip) beside the log and stream it with
    ``robopfnn deploy --trajectory`` (same checks, safe loop, log, plot and summary)."""
    import numpy as np

    from robopfnn.cli import build_parser
    from sim.replay.playback import sampled_qpos
    from sim.replay.timing import lead_in
    from sim.robot import robot_info

    rate = opts.rate or (LEGGED_RATE_HZ if robot_info(opts.robot).floating else ARM_RATE_HZ)
    speeds = joint_speeds(opts.robot)
    v = np.array([speeds.get(n, np.inf) for n in rc.joint_names])
    home = rc.model.key_qpos[0][rc.model.jnt_qposadr[rc.model.actuator_trnid[:, 0]]]
    _, qpos = sampled_qpos(rc, rate)
    q = qpos[:, rc.model.jnt_qposadr[rc.model.actuator_trnid[:, 0]]]
    q = np.concatenate([lead_in(home, q[0], v, rate), q])
    traj = args.log.with_suffix(".trajectory.npz")
    np.savez(traj, q=q, joint_names=np.array(rc.joint_names))
    argv = [
        "deploy",
        "--robot",
        opts.robot,
        "--trajectory",
        str(traj),
        "--log",
        str(args.log),
        "--rate",
        f"{rate:g}",
        "--max-step",
        f"{opts.max_step:g}",
        "--max-seconds",
        f"{len(q) / rate + 1.0:g}",
    ]
    argv += ["--dry-run"] if args.dry_run else ["--port", args.port]
    if args.servo_map is not None:
        argv += ["--servo-map", str(args.servo_map)]
    deploy = build_parser().parse_args(argv)
    with contextlib.redirect_stdout(sys.stderr):  # stdout keeps replay's one JSON line
        code = deploy.func(deploy)
    result = json.loads(args.log.with_suffix(".json").read_text(encoding="utf-8"))
    return {
        "trajectory": str(traj),
        "rate_hz": rate,
        "ticks_commanded": len(q),
        "ticks": result["ticks"],
        "reason": result["reason"],
        "reason_ok": code == 0,
        "log": str(args.log),
    }
