"""Rollout speed of a robot's PFNN controller on one core, and the cost per control step.

Runs the shipped (or given) PFNN model of ``--robot``'s task on held-out scenes and times, per
control step, the physics (``Env.step``: ``n_substeps`` MuJoCo steps), the features (the task's
``Stage.observe``: arm: obstacle distances with ``mj_geomDistance`` and the goal offset;
legged: pose history, route samples, height and fan rays, IMU) and the PFNN (its ``act``:
input vector, network, targets; for the arm also the guide's future trajectory, reported
apart). The judge's contact count is timed with the physics. Reports simulated seconds per
wall second of the loop and including scene setup (compiling the scene, the route or guide).

    OMP_NUM_THREADS=1 python bench/bench_rollout.py [--robot arm] [--model M] [--episodes 20]
        [--clock wall|cpu]

``--clock cpu`` times the loop by this thread's CPU time (``time.thread_time``) instead of the
wall clock: on a machine shared with other jobs it is what the loop costs one core, without the
time other processes hold the core (the wall figures are then pessimistic).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np

from sim.env import Env, EnvConfig
from sim.registry import task_for


def _time_guide(policy: Any, acc: list[float], clock: Callable[[], float]) -> None:
    """Wrap the arm controller's future-trajectory function to time it."""
    builder = getattr(getattr(policy, "controller", None), "builder", None)
    if builder is None:
        return
    inner = builder.future_fn

    def timed(*args: Any) -> np.ndarray:
        a = clock()
        out = inner(*args)
        acc[0] += clock() - a
        return np.asarray(out)

    builder.future_fn = timed


def run(
    robot: str, model_path: Path | None, episodes: int, seed: int, mode: str, clock: str = "wall"
) -> dict[str, Any]:
    now = time.thread_time if clock == "cpu" else time.perf_counter
    task = task_for(robot)
    cfg = task.rollout_config()
    t_phys = t_feat = t_pfnn = 0.0
    t_guide = [0.0]
    steps = 0
    sim_time = 0.0
    wall0 = now()
    for s in range(seed, seed + episodes):
        scene = task.scene(s)
        stage = task.stage(scene)
        env = Env(stage.model, EnvConfig(control_period_s=cfg.control_period_s))
        policy: Any = stage.pfnn(model_path, mode)  # type: ignore[arg-type]
        _time_guide(policy, t_guide, now)
        full = stage.needs_full(policy)
        env.reset(np.asarray(scene.q_start))
        stage.begin(cfg.settings())
        obs = stage.observe(env.data, full=full)
        policy.reset(obs)
        n = round(stage.time_limit_s(cfg.settings()) / cfg.control_period_s)
        for _ in range(n):
            a = now()
            q_t = policy.act(obs)
            b = now()
            env.step(q_t)
            c = now()
            obs = stage.observe(env.data, full=full)
            d = now()
            v = stage.judge(env.data, obs)
            e = now()
            t_pfnn += b - a
            t_phys += (c - b) + (e - d)
            t_feat += d - c
            steps += 1
            if v.error_m < cfg.stop_tolerance_m or v.fell:
                break
        sim_time += env.data.time
    wall = now() - wall0
    loop = t_phys + t_feat + t_pfnn
    return {
        "robot": robot,
        "episodes": episodes,
        "clock": clock,
        "control_period_s": cfg.control_period_s,
        "control_steps": steps,
        "sim_time_s": round(sim_time, 2),
        "loop_wall_s": round(loop, 3),
        "total_wall_s_incl_scene_setup": round(wall, 3),
        "realtime_factor_loop": round(sim_time / loop, 1),
        "realtime_factor_incl_setup": round(sim_time / wall, 1),
        "us_per_step_physics": round(1e6 * t_phys / steps, 1),
        "us_per_step_features": round(1e6 * t_feat / steps, 1),
        "us_per_step_pfnn": round(1e6 * t_pfnn / steps, 1),
        "us_per_step_guide_within_pfnn": round(1e6 * t_guide[0] / steps, 1),
        "us_per_step_total": round(1e6 * loop / steps, 1),
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--robot", default="arm")
    ap.add_argument("--model", type=Path)
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--seed", type=int, default=1_000_000)
    ap.add_argument("--mode", default="cubic")
    ap.add_argument("--clock", choices=("wall", "cpu"), default="wall",
                    help="time the loop by the wall clock or by this thread's CPU time")
    args = ap.parse_args()
    import mujoco

    res: dict[str, object] = dict(
        run(args.robot, args.model, args.episodes, args.seed, args.mode, args.clock)
    )
    res.update(
        mode=args.mode,
        python=platform.python_version(),
        numpy=np.__version__,
        mujoco=mujoco.__version__,
        omp_threads=os.environ.get("OMP_NUM_THREADS"),
    )
    print(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
