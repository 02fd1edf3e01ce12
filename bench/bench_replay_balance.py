"""What tips a legged robot replaying mocap in physics: each clip on a free base, as
retargeted and with one thing changed at a time.

Needs ../shared/mocap. Per clip (``--robot biped``: the Bandai waves ``bye`` and ``byebye``
of every style; ``--robot quadruped``: dog walk, trot and standing stretches) it retargets
once and plays in physics (``sim.replay.playback.track``, 50 Hz control) these variants:

- ``clip``: as ``robopfnn replay --mode dynamic --base free`` plays it (slowed before each
  fall until it stands, :mod:`sim.replay.slowing`, unless ``--no-slow-to-stand``; the other
  variants start from that clip too);
- ``hold_first``: the first pose held for the clip's duration (can the robot stand in it?);
- ``servos_x3``: servo gains and torque limits three times the shipped ones (servo lag);
- ``no_self_collision``: robot geoms do not collide with each other (self-contact);
- ``from_frame_15``: the clip without its first 15 frames (the start);
- ``quarter_speed``: four times slower (dynamics against statics);
- ``balance``: with the tilt and gyro feedback of ``sim.replay.balance`` (default gains).

One JSON line per clip and variant: ``time_to_fall_s`` (null: no fall), the largest tilt
from the target [deg] and the first steps of the physics trace (``sim.replay.trace``); the
kinematic ``balance_violations`` per clip; then the falls per variant.

    OMP_NUM_THREADS=1 python bench/bench_replay_balance.py --robot biped [--clips N]
        [--variants clip quarter_speed ...] [--no-ik-balance]
"""

from __future__ import annotations

import argparse
import copy
import json
from collections import Counter
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from robopfnn.cli.replay import crop, joint_speeds
from robopfnn.motion.labelling import label_file
from sim.replay.balance import BalanceFeedback
from sim.replay.maps import load_map, replay_model, shipped_map_path
from sim.replay.metrics import balance_metrics, kinematic_metrics
from sim.replay.pipeline import RetargetedClip, retarget_clip
from sim.replay.playback import dynamic_metrics, track
from sim.replay.retarget import RetargetConfig
from sim.replay.slowing import slowed_until_standing
from sim.replay.trace import PhysicsTrace
from sim.robot import robot_info

MOCAP = Path(__file__).resolve().parents[2] / "shared" / "mocap"
DOG = [("D1_007_KAN01_001", 1.0, 5.0), ("D1_009_KAN01_002", 4.1, 7.1),  # walk, trot
       ("D1_025_KAN01_001", 2.0, 6.0), ("D1_003_KAN01_001", 2.0, 6.0),  # walk, stand
       ("D1_006_KAN01_001", 2.0, 6.0), ("D1_001_KAN01_001", 14.0, 18.0)]  # fmt: skip


WAVES = ("bye", "byebye")
"""The Bandai contents the biped's figures are taken on (feet still, the upper body moving)."""


def clips(robot: str, contents: tuple[str, ...] = WAVES) -> list[tuple[Path, float, float | None]]:
    if robot == "biped":
        data = MOCAP / "bandai1" / "data"
        return [(p, 0.0, None) for c in contents
                for p in sorted(data.glob(f"dataset-1_{c}_*_001.bvh"))]  # fmt: skip
    return [(MOCAP / "dog" / f"{name}.bvh", a, b) for name, a, b in DOG]


def variants(rc: RetargetedClip) -> dict[str, RetargetedClip]:
    stiff = copy.deepcopy(rc.model)
    stiff.actuator_gainprm[:, 0] *= 3.0
    stiff.actuator_biasprm[:, 1] *= 3.0
    stiff.actuator_forcerange *= 3.0
    apart = copy.deepcopy(rc.model)
    robot = (apart.geom_bodyid != 0) & ((apart.geom_contype != 0) | (apart.geom_conaffinity != 0))
    apart.geom_contype[robot] = 4  # the floor (contype 2, conaffinity 1) still sees them
    apart.geom_conaffinity[robot] = 2
    return {
        "clip": rc,
        "hold_first": replace(rc, qpos=np.tile(rc.qpos[0], (len(rc.qpos), 1))),
        "servos_x3": replace(rc, model=stiff),
        "no_self_collision": replace(rc, model=apart),
        "from_frame_15": replace(rc, qpos=rc.qpos[15:], t_s=rc.t_s[15:] - rc.t_s[15]),
        "quarter_speed": replace(rc, t_s=rc.t_s * 4.0),
    }


VARIANTS = ("clip", "hold_first", "servos_x3", "no_self_collision", "from_frame_15",
            "quarter_speed", "balance")


def play(rc: RetargetedClip, balance: bool = False) -> dict[str, Any]:
    info = robot_info(rc.robot)
    traces: list[PhysicsTrace] = []

    def hook(env: Any, ref: np.ndarray) -> PhysicsTrace:
        traces.append(PhysicsTrace(env, ref, info.base_body, info.foot_geoms))
        return traces[-1]

    fb = BalanceFeedback(rc.model, info.base_body, info.foot_geoms) if balance else None
    run = track(rc, 0.02, "free", hook, balance=fb)
    tr = traces[0]
    s = tr.summary(0.02)
    dyn = dynamic_metrics(rc, 0.02, "free", tracked=run)
    return {
        "time_to_fall_s": s["time_to_fall_s"],
        "base_frame_error_median_m": dyn["dynamic_tracking_error_base_frame_median_m"],
        "tilt_from_target_max_deg": round(float(np.nanmax(tr.tilt_from_reference_deg)), 1),
        "self_contact_steps": s["self_contact_steps"],
        "first_step": s["first_step"],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", choices=("biped", "quadruped"), default="biped")
    parser.add_argument("--clips", type=int, default=None, help="only the first N clips")
    parser.add_argument("--contents", nargs="+", default=list(WAVES), metavar="C",
                        help="the biped's Bandai contents (bye byebye bow guide respond call "
                             "...) [bye byebye]")
    parser.add_argument("--variants", nargs="+", default=None, metavar="NAME",
                        help=f"only these variants (of {', '.join(VARIANTS)})")
    parser.add_argument("--no-ik-balance", action="store_true",
                        help="retarget without the IK's balance limit (RetargetConfig.balance)")
    parser.add_argument("--no-slow-to-stand", action="store_true",
                        help="play as retargeted: without replay's slowing before each fall "
                             "(sim.replay.slowing)")
    parser.add_argument("--ik-balance-margin", type=float, default=None, metavar="M",
                        help="the balance limit's margin [m] (RetargetConfig.balance_margin_m)")
    args = parser.parse_args()
    unknown = sorted(set(args.variants or ()) - set(VARIANTS))
    if unknown:
        parser.error(f"unknown variant(s) {', '.join(unknown)}; variants: {', '.join(VARIANTS)}")
    cfg = RetargetConfig(balance=not args.no_ik_balance)
    if args.ik_balance_margin is not None:
        cfg = replace(cfg, balance_margin_m=args.ik_balance_margin)
    rmap = load_map(shipped_map_path(args.robot, "bandai" if args.robot == "biped" else "dog"))
    model = replay_model(args.robot, rmap)
    falls: Counter[str] = Counter()
    todo = clips(args.robot, tuple(args.contents))[: args.clips]
    for path, start, end in todo:
        rc = retarget_clip(crop(label_file(path), start, end), args.robot, model, rmap,
                           joint_speeds(args.robot), cfg)  # fmt: skip
        name = path.stem + (f"@{start:g}-{end:g}" if end is not None else "")
        slowing = {}
        if not args.no_slow_to_stand:  # as replay plays a legged robot on its own feet
            rc, slow = slowed_until_standing(rc)
            slowing = {"slowing": {"stood": slow.stood, "tries": slow.tries}}
        kin = kinematic_metrics(rc)
        print(json.dumps({"clip": name, **balance_metrics(rc), **slowing,
                          "time_stretch": round(rc.time_stretch, 3),
                          "tracking_error_median_m": kin["tracking_error_median_m"]}),
              flush=True)  # fmt: skip
        wanted = args.variants or VARIANTS
        runs = {k: play(v) for k, v in variants(rc).items() if k in wanted}
        if "balance" in wanted:
            runs["balance"] = play(rc, balance=True)
        for k, r in runs.items():
            falls[k] += r["time_to_fall_s"] is not None
            print(json.dumps({"clip": name, "variant": k, **r}), flush=True)
    print(json.dumps({"clips": len(todo), "falls": dict(falls)}))


if __name__ == "__main__":
    main()
