"""Robustness of a legged robot's PFNN and expert, per condition, on the same held-out scenes.

Conditions (issue targets): servo P gain x0.8 and x1.2 (the position actuators' gain and bias),
floor friction 0.6 and 1.2 (sliding coefficient of the floor and of the robot's geoms, since
MuJoCo uses the larger of a pair), action latency 10 and 20 ms (the previous targets held for
that long into each control period), trunk mass +20 % (inertia scaled with it), and gentle
terrain (the scenes' height-field option: sums of sine waves of 0.8-2.5 m wavelength, 1 and 2 cm
high; flat-floor training data). Each condition changes a freshly compiled scene before the
episode; episodes run the task's own loop (observation, policy, judge) stepped here so that
latency can fall inside a control period. Prints one JSON object: per condition and controller,
success rate (reached without obstacle contact or fall), falls and mean time to goal.

    OMP_NUM_THREADS=1 python bench/bench_legged_robustness.py [--robot quadruped]
        [--episodes 20] [--model M] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

os.environ.setdefault("OMP_NUM_THREADS", "1")

import mujoco
import numpy as np

from sim.env import Env, EnvConfig
from sim.legged.dynamics import DynamicsChange
from sim.legged.task import LeggedWalkTask

CONDITIONS: dict[str, tuple[DynamicsChange | None, float, float]] = {
    "nominal": (None, 0.0, 0.0),
    "p_gain_x0.8": (DynamicsChange(p_gain=0.8), 0.0, 0.0),
    "p_gain_x1.2": (DynamicsChange(p_gain=1.2), 0.0, 0.0),
    "friction_0.6": (DynamicsChange(friction=0.6), 0.0, 0.0),
    "friction_1.2": (DynamicsChange(friction=1.2), 0.0, 0.0),
    "latency_10ms": (None, 0.010, 0.0),
    "latency_20ms": (None, 0.020, 0.0),
    "trunk_mass_+20%": (DynamicsChange(trunk_mass=1.2), 0.0, 0.0),
    "terrain_1cm": (None, 0.0, 0.01),
    "terrain_2cm": (None, 0.0, 0.02),
}
"""Condition -> (model change, action latency [s], terrain amplitude [m])."""


def episode(task: Any, seed: int, controller: str, model_path: Path | None,
            change: DynamicsChange | None, latency_s: float) -> dict[str, Any]:
    cfg = task.rollout_config()
    scene = task.scene(seed)
    stage = task.stage(scene)
    if change is not None:
        change.apply(stage.model, stage.spec.base_body)
    env = Env(stage.model, EnvConfig(control_period_s=cfg.control_period_s))
    policy = stage.expert(cfg.settings()) if controller == "expert" else stage.pfnn(model_path)
    env.reset(np.asarray(scene.q_start))
    stage.begin(cfg.settings())
    obs = stage.observe(env.data)
    policy.reset(obs)
    lag = round(latency_s / stage.model.opt.timestep)
    prev = np.array(env.data.ctrl)
    n = round(stage.time_limit_s(cfg.settings()) / cfg.control_period_s)
    reached, fell, touched, t_goal = False, False, False, None
    for _ in range(n):
        q = np.asarray(policy.act(obs))
        for k in range(env.n_substeps):
            env.data.ctrl[:] = prev if k < lag else q
            mujoco.mj_step(stage.model, env.data)
        prev = q
        obs = stage.observe(env.data)
        v = stage.judge(env.data, obs)
        touched = touched or v.obstacle_contact
        if v.fell:
            fell = True
            break
        if v.error_m < cfg.tolerance_m:
            reached, t_goal = True, float(env.data.time)
            break
    return {"seed": seed, "success": reached and not touched, "reached": reached, "fell": fell,
            "time_s": t_goal}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--robot", default="quadruped")
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--seed", type=int, default=1_000_000)
    ap.add_argument("--model", type=Path)
    ap.add_argument("--json", type=Path)
    ap.add_argument("--only", nargs="+", choices=sorted(CONDITIONS), help="run these conditions")
    args = ap.parse_args()
    out: dict[str, Any] = {"robot": args.robot, "episodes": args.episodes, "seed": args.seed}
    t0 = time.time()
    for name, (change, latency, terrain) in CONDITIONS.items():
        if args.only and name not in args.only:
            continue
        scenes = LeggedWalkTask(args.robot).scene_config  # the walker's own, with the terrain
        task = LeggedWalkTask(args.robot, replace(scenes, terrain_amplitude_m=terrain))
        row: dict[str, Any] = {}
        for controller in ("pfnn", "expert"):
            eps = [
                episode(task, s, controller, args.model, change, latency)
                for s in range(args.seed, args.seed + args.episodes)
            ]
            times = [e["time_s"] for e in eps if e["success"]]
            row[controller] = {
                "success_rate": sum(e["success"] for e in eps) / len(eps),
                "falls": sum(e["fell"] for e in eps),
                "mean_time_to_goal_s": round(float(np.mean(times)), 2) if times else None,
                "failed_seeds": [e["seed"] for e in eps if not e["success"]],
            }
        out[name] = row
        print(name, json.dumps(row), flush=True)
    out.update(
        elapsed_s=round(time.time() - t0, 1),
        python=platform.python_version(),
        mujoco=mujoco.__version__,
        machine=platform.processor() or platform.machine(),
    )
    text = json.dumps(out, indent=1)
    if args.json:
        args.json.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
