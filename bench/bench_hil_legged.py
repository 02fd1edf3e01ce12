"""Hardware in the loop for a legged robot: its deploy on the physics rig (the quadruped's or
the biped's, ``--robot``), with its base state from the OpenCR's IMU on the bus and leg
odometry.

For each held-out scene seed S (from 1,000,000) this runs, each command in its own process:

1. ``robopfnn rollout --robot quadruped --seed S --json R.json``: the PFNN in simulated physics,
   with the simulator's base state;
2. ``robopfnn mock-rig --robot quadruped --physics --scene-seed S --state-out T.json``: virtual
   servos and a virtual OpenCR (ID 200) on a MuJoCo simulation of the scene, in real time;
3. ``robopfnn deploy --robot quadruped --port PTY --scene-seed S --max-step M --max-seconds L``:
   dynamixel-sdk over the pty, the streaming loop, the PFNN fed the measured servo state and
   the base state of ``sim.legged.odometry.ImuLegOdometry``; L is the rollout's time limit.

Deploy first stands the robot up from its limp slump (``sim.legged.stand_up.StandUp``, 2 s, added to
L), then judges the goal on its own estimate of the base; the rig's truth (T.json, the
simulated trunk when deploy's servos let go at the end) says whether the robot really got
there (within the task's 0.15 m) and how far odometry drifted (estimated minus true base
position on the floor at the end). The result goes to ``--json`` (default bench_hil_legged.json).

The JSON also holds ``estimated_success`` (deploy's own verdict), ``true_success`` (the trunk
truly within the tolerance, upright, no obstacle contact) and ``drift_median_fraction`` (the
drift at the end over the distance walked, the route's length from the start).

``--pose-source sim`` adds motion capture from the rig's truth (10 Hz, 1 cm noise, 50 ms
delay) fused into deploy's base state (``deploy --pose-source``). ``--estimator`` chooses
deploy's base-state estimator (``deploy --estimator``: ``ekf``, the Kalman filter of
``sim.legged.ekf``, or ``odometry``; default: deploy's).

Usage: python bench/bench_hil_legged.py [--robot quadruped|biped] [--scenes 10]
    [--first 1000000] [--max-step R] [--pose-source none|sim] [--estimator ekf|odometry]
    [--json F]
"""

from __future__ import annotations

import argparse
import json
import math
import tempfile
from pathlib import Path
from typing import Any

import hil_harness  # beside this script

TOLERANCE_M = 0.15
"""The legged task's goal tolerance."""


MAX_STEP = {"quadruped": 0.12, "biped": 0.096}
"""Default deploy --max-step [rad per 20 ms tick]: the slowest servo's no-load speed (the
XL430-W250's 57 rpm; the biped's XM430-W350s, 46 rpm)."""


def _rollout(robot: str, seed: int, out: Path) -> dict[str, Any]:
    r = hil_harness.rollout(robot, seed, out)
    return {"success": bool(r["success"]), "time_s": r["time_s"], "steps": r["steps"],
            "final_error_m": r["final_error_m"], "fell": r["fell"], "goal": r["goal"]}


def _free_port() -> int:
    """A free UDP port on loopback (for the simulated pose source)."""
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _deploy(robot: str, seed: int, out: Path, max_step: float, limit_s: float,
            pose_source: bool = False, estimator: str | None = None) -> dict[str, Any]:  # fmt: skip
    truth = out / f"truth_{seed}.json"
    rig_args = ["--state-out", str(truth)]
    deploy_args = [] if estimator is None else ["--estimator", estimator]
    if pose_source:  # motion capture from the simulation's truth: 10 Hz, 1 cm, 50 ms
        url = f"udp://127.0.0.1:{_free_port()}"
        rig_args += ["--pose-to", url, "--pose-rate", "10", "--pose-noise", "0.01",
                     "--pose-delay", "0.05"]  # fmt: skip
        deploy_args += ["--pose-source", url]
    s, rc, wall = hil_harness.deploy_on_rig(
        robot, seed, out, rig_args,
        ["--max-step", str(max_step), "--max-seconds", f"{limit_s:.2f}", *deploy_args],
        timeout_s=600,
    )
    if not truth.exists():
        raise RuntimeError(f"mock-rig {seed} wrote no trunk state")
    t = json.loads(truth.read_text())
    v = s.get("goal_verdict") or {}
    est = s["base_estimate"]["position"]
    # the trunk when deploy ended and the servos let go (it slumps after that)
    true = t.get("base_position_at_release", t["base_position"])
    quat = t.get("base_quat_at_release", t["base_quat"])
    goal = v.get("goal", [math.nan, math.nan])
    true_error = math.dist(true[:2], goal[:2])
    return {"success": rc == 0, "reason": s["reason"],
            "reached_estimated": s.get("reached"),
            "final_error_estimated_m": s.get("final_error_m"),
            "final_error_true_m": true_error, "reached_true": true_error < TOLERANCE_M,
            "drift_m": math.dist(est[:2], true[:2]), "drift_z_m": est[2] - true[2],
            "true_upright": _up_z(quat) > 0.5,
            "time_s": s["ticks"] * s["period_mean_s"], "ticks": s["ticks"],
            "overruns": s["overruns"], "period_mean_s": s["period_mean_s"],
            "step_limited": s["step_limited"], "fall_ticks": v.get("fall_ticks"),
            "first_fall_tick": v.get("first_fall_tick"),
            "fall_floor_geoms": v.get("fall_floor_geoms"),
            "obstacle_contact_ticks": v.get("obstacle_contact_ticks"), "wall_s": wall}


def _up_z(quat: list[float]) -> float:
    """World z of the base's up axis."""
    x, y = quat[1], quat[2]
    return 1.0 - 2.0 * (x * x + y * y)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--robot", choices=sorted(MAX_STEP), default="quadruped")
    ap.add_argument("--scenes", type=int, default=10)
    ap.add_argument("--first", type=int, default=1_000_000)
    ap.add_argument("--max-step", type=float, default=None,
                    help="deploy --max-step [rad per tick] (default: the robot's slowest "
                         "servo's no-load speed over one 20 ms tick, MAX_STEP)")
    ap.add_argument("--pose-source", choices=("none", "sim"), default="none",
                    help="sim: the rig sends the simulated base's true pose (10 Hz, 1 cm noise, "
                         "50 ms delay) and deploy fuses it (--pose-source udp://...)")
    ap.add_argument("--estimator", choices=("ekf", "odometry"), default=None,
                    help="deploy's base-state estimator (deploy --estimator; default: deploy's)")
    ap.add_argument("--json", type=Path, default=Path("bench_hil_legged.json"))
    args = ap.parse_args()
    max_step = MAX_STEP[args.robot] if args.max_step is None else args.max_step
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench_hil_legged_") as tmp:
        out = Path(tmp)
        for seed in range(args.first, args.first + args.scenes):
            r = _rollout(args.robot, seed, out)
            limit_s, walked_m = _time_limit(args.robot, seed)
            d = _deploy(args.robot, seed, out, max_step, limit_s, args.pose_source == "sim",
                        args.estimator)
            d["walked_m"] = walked_m
            rows.append({"seed": seed, "rollout": r, "deploy": d})
            print(f"seed {seed}: rollout {'ok  ' if r['success'] else 'FAIL'} "
                  f"{r['time_s']:5.2f} s | deploy {'ok  ' if d['success'] else 'FAIL'} "
                  f"{d['time_s']:5.2f} s, {d['reason']}, "
                  f"est {d['final_error_estimated_m'] * 100:5.1f} cm, true "
                  f"{d['final_error_true_m'] * 100:5.1f} cm, drift {d['drift_m'] * 100:5.1f} cm, "
                  f"{d['overruns']} overruns", flush=True)
    both = [x for x in rows if x["rollout"]["success"]]
    kept = sum(x["deploy"]["success"] for x in both)
    truly = sum(x["deploy"]["success"] and x["deploy"]["reached_true"] for x in both)
    drifts = sorted(x["deploy"]["drift_m"] for x in rows)
    fractions = sorted(x["deploy"]["drift_m"] / x["deploy"]["walked_m"] for x in rows)
    true_ok = sum(x["deploy"]["reached_true"] and x["deploy"]["true_upright"]
                  and not x["deploy"]["obstacle_contact_ticks"] for x in rows)  # fmt: skip
    result = {
        "robot": args.robot, "pose_source": args.pose_source, "scenes": len(rows),
        "estimator": args.estimator or _default_estimator(),
        "rollout_successes": len(both),
        "max_step_rad": max_step,
        "estimated_success": sum(x["deploy"]["success"] for x in rows),
        "true_success": true_ok,
        "drift_median_fraction": fractions[len(fractions) // 2],
        "deploy_successes_where_rollout_succeeds": kept,
        "deploy_truly_within_tolerance_where_rollout_succeeds": truly,
        "drift_m": {"median": drifts[len(drifts) // 2], "max": drifts[-1],
                    "mean": sum(drifts) / len(drifts)},
        "machine": hil_harness.machine(),
        "per_scene": rows,
    }
    args.json.write_text(json.dumps(result, indent=1))
    print(f"{args.robot}: deploy reached the goal (by its estimate) on {kept} of the {len(both)} "
          f"scenes where rollout succeeded, truly (rig truth) on {truly}; drift median "
          f"{result['drift_m']['median'] * 100:.1f} cm ({fractions[len(fractions) // 2]:.1%} "
          f"of the way), max {drifts[-1] * 100:.1f} cm; {args.json}")
    return 0


def _default_estimator() -> str:
    """The base-state estimator deploy uses unless told."""
    from sim.legged.ekf import DEFAULT_ESTIMATOR

    return DEFAULT_ESTIMATOR


def _time_limit(robot: str, seed: int) -> tuple[float, float]:
    """The legged task's time limit on scene ``seed`` [s] (it scales with the route), the
    stand-up included, and the route's length from the start [m]."""
    import numpy as np

    from sim.legged.stand_up import StandUp
    from sim.registry import task_for

    task = task_for(robot)
    cfg = task.rollout_config()
    scene = task.scene(seed)
    stage = task.stage(scene)
    stand = StandUp(np.zeros(1), cfg.control_period_s)  # deploy's first ticks: standing up
    limit = float(stage.time_limit_s(cfg.settings())) + stand.ticks * cfg.control_period_s
    return limit, float(stage.route.length(np.asarray(scene.start[:2])))


if __name__ == "__main__":
    raise SystemExit(main())
