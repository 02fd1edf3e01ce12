"""Rollout speed of the PFNN arm controller on one core, and the cost per control step.

Runs the shipped (or given) PFNN model on held-out scenes and times, per control step, the
physics (``Env.step``: ``n_substeps`` MuJoCo steps), the features (``observe``: kinematics
already done by the step, obstacle distances with ``mj_geomDistance``, goal offset) and the
PFNN (input vector + network + targets), and within the PFNN figure the guide (the
desired future trajectory of a model trained with the obstacle-aware ``sim.guide`` route;
the field itself is built once per scene, counted in the scene setup). Reports simulated
seconds per wall second.

    OMP_NUM_THREADS=1 python bench/bench_rollout.py [--model M] [--episodes 20]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np

from sim import arm_features as feats
from sim.env import Env, EnvConfig
from sim.pfnn_policy import load_arm_controller
from sim.rollout import observe
from sim.scenes import compile_scene, scene_from_seed


def run(model_path: Path | None, episodes: int, seed: int, mode: str) -> dict[str, float]:
    t_phys = t_feat = t_pfnn = 0.0
    t_guide = [0.0]
    steps = 0
    sim_time = 0.0
    wall0 = time.perf_counter()
    for s in range(seed, seed + episodes):
        scene = scene_from_seed("arm", s)
        model = compile_scene(scene)
        env = Env(model, EnvConfig(control_period_s=0.04))
        spec = feats.arm_feature_spec(model, 0.25)
        ctrl = load_arm_controller(model, model_path, mode=mode)
        inner = ctrl.builder.future_fn
        jac = ctrl.link_jacobian  # distance gradients, where the model takes them

        def timed(*args: object, inner: object = inner) -> np.ndarray:
            a = time.perf_counter()
            out = inner(*args)  # type: ignore[operator]
            t_guide[0] += time.perf_counter() - a
            return np.asarray(out)

        ctrl.builder.future_fn = timed
        env.reset(np.asarray(scene.q_start))
        ctrl.reset()
        goal = np.asarray(scene.goal)
        t_ep0 = time.perf_counter()
        obs = observe(env, spec, jac)
        for _ in range(250):
            a = time.perf_counter()
            q_t = ctrl.step(obs)
            b = time.perf_counter()
            env.step(q_t)
            c = time.perf_counter()
            obs = observe(env, spec, jac)
            d = time.perf_counter()
            t_pfnn += b - a
            t_phys += c - b
            t_feat += d - c
            steps += 1
            if np.linalg.norm(env.data.site_xpos[spec.ee_site] - goal) < 0.02:
                break
        sim_time += env.data.time
        del t_ep0
    wall = time.perf_counter() - wall0
    loop = t_phys + t_feat + t_pfnn
    return {
        "episodes": episodes,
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
    ap.add_argument("--model", type=Path)
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--seed", type=int, default=1_000_000)
    ap.add_argument("--mode", default="cubic")
    args = ap.parse_args()
    import mujoco

    res: dict[str, object] = dict(run(args.model, args.episodes, args.seed, args.mode))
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
