"""The shipped PFNNs on goals a user gives: success on scenes they never saw, against the expert.

For each robot, draws ``--scenes`` user goals from its own stream (seeds from 3,000,000: outside
every training, validation and evaluation range), each as a user would give it: the arm's goal
uniform over its workspace (a cylinder shell round the base: radius 0.12-0.32 m, height
0.06-0.35 m, the ranges of the arm's own scene draw), a legged robot's goal uniform over
directions at 1.5-4 m from the start. Obstacles (arm 3-6, legged 3-5) are drawn round the given
start and goal by the CLI's own path (``Task.scene_for_goal``, as ``rollout --goal G
--obstacles K --seed S``). A goal the task refuses (out of reach, no route) is counted and
replaced by the next seed's draw (:meth:`sim.task.Task.user_goal_scene`). Then the PFNN and
the expert drive each scene in physics; reports success rates, the PFNN's share of the
expert's, and the refusals, as JSON.

    python bench/bench_user_goals.py [--robots arm,quadruped,biped] [--scenes 30]
        [--first 3000000] [--json out.json]

``--first`` moves the stream (validation of a model in the making: seeds of its own, e.g.
4,000,000; the held-out seeds from 3,000,000 decide).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from typing import Any

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
from hil_harness import cpu_model  # beside this script

from robopfnn.errors import ConfigError
from sim.registry import task_for
from sim.rollout import run_episode

SEED_BASE = 3_000_000


def _scenes(
    robot: str, n: int, first: int
) -> tuple[list[tuple[int, str, Any]], list[dict[str, Any]]]:
    """``n`` accepted user scenes ``(seed, goal, scene)`` from seed ``first`` on (one draw per
    seed, :meth:`sim.task.Task.user_goal_scene`) and the refused seeds."""
    task = task_for(robot)
    scenes, refused = [], []
    seed = first
    while len(scenes) < n:
        try:
            scene = task.user_goal_scene(seed, attempts=1)
            scenes.append((seed, ",".join(f"{v:.4f}" for v in scene.goal), scene))
        except ConfigError as exc:
            refused.append({"seed": seed, "why": str(exc)})
        seed += 1
    return scenes, refused


def bench_robot(robot: str, n: int, first: int = SEED_BASE) -> dict[str, Any]:
    task = task_for(robot)
    cfg = task.rollout_config()
    t0 = time.perf_counter()
    scenes, refused = _scenes(robot, n, first)
    rows = []
    for seed, goal, scene in scenes:
        stage = task.stage(scene)
        row: dict[str, Any] = {"seed": seed, "goal": goal, "obstacles": len(scene.obstacles)}
        for who in ("pfnn", "expert"):
            pol = stage.pfnn() if who == "pfnn" else stage.expert(cfg.settings())
            s = run_episode(scene, pol, cfg, stage=stage).summary()
            row[who] = {k: s[k] for k in ("success", "time_s", "final_error_m", "collisions")}
            row[who]["fell"] = bool(s.get("fell", False))
        rows.append(row)
        print(f"{robot} seed {seed} goal {goal}: pfnn {row['pfnn']['success']}, "
              f"expert {row['expert']['success']}", flush=True)  # fmt: skip
    p = sum(r["pfnn"]["success"] for r in rows) / n
    e = sum(r["expert"]["success"] for r in rows) / n
    return {
        "robot": robot,
        "scenes": n,
        "pfnn_success": p,
        "expert_success": e,
        "pfnn_vs_expert": p / e if e else None,
        "pfnn_failed": [(r["seed"], r["goal"]) for r in rows if not r["pfnn"]["success"]],
        "refused_draws": len(refused),
        "refused": refused,
        "rows": rows,
        "wall_s": round(time.perf_counter() - t0, 1),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--robots", default="arm,quadruped,biped")
    ap.add_argument("--scenes", type=int, default=30)
    ap.add_argument(
        "--first",
        type=int,
        default=SEED_BASE,
        help="first seed (default: the held-out user-goal seeds)",
    )
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    import mujoco

    machine = {
        "cpu": cpu_model(),
        "python": platform.python_version(),
        "mujoco": mujoco.__version__,
        "numpy": np.__version__,
    }
    out = {
        "machine": machine,
        "robots": [bench_robot(r, args.scenes, args.first) for r in args.robots.split(",")],
    }
    for r in out["robots"]:
        print(f"{r['robot']}: PFNN {r['pfnn_success'] * 100:.0f} %, expert "
              f"{r['expert_success'] * 100:.0f} % of {r['scenes']} user-goal scenes "
              f"({r['refused_draws']} draws refused), {r['wall_s']} s")  # fmt: skip
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
