"""Command following on the physics rig against the rollout's, on the same timelines.

For each held-out random timeline (seeds from ``--seed``, ``--seconds`` long, the floor of
``Task.command_scene``), the shipped PFNN (or ``--model``) is run twice:

- **rollout**: :func:`sim.steer.run_commands`, the simulation alone (what ``play --headless``
  and ``evaluate --task command`` run);
- **deploy**: as ``deploy --commands`` streams it — a physics rig of the same floor
  (:func:`sim.physics_rig.physics_plant` behind an in-process mock rig with the OpenCR's IMU),
  dynamixel-sdk over its pseudo-terminal, the streaming loop at the model's rate with a step
  limit (default: the servos' no-load speed per tick, as ``bench_hil_legged.py``) and deploy's
  delay prediction, the stand-up, then :class:`sim.deploy.CommandedTargetSource`
  with the 0.3 s watchdog, the base state by ``--estimator`` (deploy's default: the Kalman
  filter of the IMU and the leg kinematics). The simulated trunk's
  true pose is logged every tick after the stand-up.

Both are judged by :func:`sim.steer.command_errors` (gait-cycle windows, 1 s after each change
left out). Reports per timeline and the medians; the target is a deploy error within 1.5x of
the rollout's, with no fall. The rig runs in real time: ``--episodes`` x (``--seconds`` + 2 s).

    python bench/bench_deploy_commands.py [--robot quadruped] [--episodes 5] [--seconds 20]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import tempfile
from pathlib import Path
from typing import Any

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
from bench_hil_legged import MAX_STEP  # beside this script: the servos' no-load speed per tick

import models_xml
from hardware.bus import Bus
from hardware.mock_rig import MockRig, MockRigConfig
from hardware.mock_rig.opencr import VirtualOpenCR
from hardware.opencr import OpenCRImu
from hardware.port import open_port
from hardware.servo_map import load_servo_map
from hardware.stream import StreamConfig, Streamer
from robopfnn.command.sources import random_timeline
from robopfnn.command.watchdog import CommandWatchdog
from sim.deploy import CommandedTargetSource, PFNNTargetSource
from sim.legged.ekf import DEFAULT_ESTIMATOR, ESTIMATORS, rig_base_state
from sim.legged.stand_up import StandUp
from sim.physics_rig import physics_plant
from sim.registry import task_for
from sim.steer import SteerRun, command_errors, run_commands


def _yaw(quat: np.ndarray) -> float:
    w, x, y, z = (float(v) for v in quat)
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def _rollout(task: Any, seed: int, seconds: float, model: Path | None) -> dict[str, Any]:
    stage: Any = task.stage(task.command_scene(seed))
    settings = task.rollout_config().settings()
    src = random_timeline(stage.command_ranges(), np.random.default_rng(seed), seconds)
    run = run_commands(stage, stage.pfnn(model), src, settings, seconds)
    return {**command_errors(run, stage.period_s()), "fell": bool(run.fell.any())}


def _deploy(
    task: Any, seed: int, seconds: float, model: Path | None, max_step: float, estimator: str
) -> dict[str, Any]:
    scene = task.command_scene(seed)
    stage: Any = task.stage(scene)
    dt = task.rollout_config().control_period_s
    plant = physics_plant(scene)
    servo_map = load_servo_map(models_xml.servos_toml(task.robot))
    rig = MockRig.from_servo_map(servo_map, MockRigConfig(baudrate=servo_map.baudrate),
                                 plant=plant, devices=[VirtualOpenCR(source=plant.imu)])
    rig.start()
    policy = stage.pfnn(model)
    base = rig_base_state(stage, policy, estimator)
    stand = StandUp(np.asarray(scene.q_start), dt)
    timeline = random_timeline(stage.command_ranges(), np.random.default_rng(seed), seconds)
    inner = PFNNTargetSource(stage, policy, base_state=base, stand_up=stand)
    source = CommandedTargetSource(inner, timeline, CommandWatchdog(), dt)
    rows: list[tuple[float, ...]] = []

    def traced(q: np.ndarray, dq: np.ndarray) -> np.ndarray | None:
        if stand.done:
            pos, quat = plant.base_pose()
            t = source.ticks * dt
            cmd = timeline.poll(t)
            assert cmd is not None  # a timeline always speaks
            rows.append((t, *cmd.velocity, pos[0], pos[1], _yaw(quat), pos[2]))
        return source(q, dq)

    bus = Bus(open_port(rig.port_path, servo_map.baudrate, 20.0), servo_map)
    try:
        bus.verify()
        base.imu = OpenCRImu(bus)
        limits = bus.configure()
        cfg = StreamConfig(rate_hz=1.0 / dt, max_step_rad=max_step,
                           max_ticks=stand.ticks + round(seconds / dt) + 5,
                           predict_delay=True)  # fmt: skip
        with tempfile.TemporaryDirectory() as tmp:
            result = Streamer(bus, cfg, Path(tmp) / "log.csv", limits).run(traced)
    finally:
        bus.close()
        rig.close()
    a = np.asarray(rows[1:], dtype=float)  # the pose after each streamed tick
    pose = a[:, 4:7].copy()
    pose[:, 2] = np.unwrap(pose[:, 2])
    fell = a[:, 7] < 0.5 * stage.standing_z
    changes = [float(t) for t, _ in source.command_log]
    e = np.zeros(len(a))
    run = SteerRun(dt, a[:, 0], a[:, 1:4], pose, e * np.nan, e.astype(bool), fell, changes)
    return {**command_errors(run, stage.period_s()), "fell": bool(fell.any()),
            "reason": result.reason.value, "overruns": result.overruns,
            "step_limited": result.step_limited,
            "watchdog_trips": source.watchdog.trips}  # fmt: skip


def _median(vals: list[float | None]) -> float | None:
    got = [v for v in vals if v is not None]
    return float(np.median(got)) if got else None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--robot", default="quadruped")
    ap.add_argument("--episodes", type=int, default=5)
    ap.add_argument("--seed", type=int, default=1_000_000)
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--model", type=Path)
    ap.add_argument("--max-step", type=float, default=None,
                    help="the stream's step limit per tick [rad] (deploy --max-step; default: "
                         "the robot's slowest servo's no-load speed, as bench_hil_legged.py)")
    ap.add_argument("--estimator", choices=sorted(ESTIMATORS), default=DEFAULT_ESTIMATOR,
                    help="the base-state estimator (deploy --estimator) [%(default)s]")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    import mujoco

    task = task_for(args.robot)
    if args.max_step is None:
        args.max_step = MAX_STEP[args.robot]
    eps: list[dict[str, Any]] = []
    for seed in range(args.seed, args.seed + args.episodes):
        r = _rollout(task, seed, args.seconds, args.model)
        d = _deploy(task, seed, args.seconds, args.model, args.max_step, args.estimator)
        eps.append({"seed": seed, "rollout": r, "deploy": d})
        print(seed, json.dumps({"rollout": r, "deploy": d}), flush=True)
    out: dict[str, Any] = {"robot": args.robot, "seconds": args.seconds, "episodes": eps,
                           "max_step_rad": args.max_step, "estimator": args.estimator,
                           "mujoco": mujoco.__version__}  # fmt: skip
    for who in ("rollout", "deploy"):
        out[who] = {
            "velocity_error_median_mps": _median([e[who]["velocity_error_mps"] for e in eps]),
            "yaw_rate_error_median_radps": _median([e[who]["yaw_rate_error_radps"] for e in eps]),
            "falls": sum(e[who]["fell"] for e in eps),
        }
    r, d = out["rollout"], out["deploy"]
    out["ratio_velocity"] = d["velocity_error_median_mps"] / r["velocity_error_median_mps"]
    out["ratio_yaw_rate"] = d["yaw_rate_error_median_radps"] / r["yaw_rate_error_median_radps"]
    print(json.dumps({k: v for k, v in out.items() if k != "episodes"}, indent=1))
    if args.json:
        args.json.write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
