"""How fast the legged robots' feet slide while MuJoCo calls them in contact, per contact setting.

MuJoCo's contacts are soft: a contact below its friction limit may still slide, the more so with
pyramidal friction cones at the default ``impratio`` 1 (the ratio of frictional to normal
constraint impedance); Menagerie's legged models use elliptic cones and ``impratio`` 100 for it.
For each setting (cone, impratio) and robot this measures:

- **push**: the robot standing at its home pose under position control, its base pushed sideways
  by a constant force of ``--push-fraction`` of the friction limit (mu m g) for 2 s after 1 s of
  settling: the feet's slip speed in contact over the last second, and how far the base moved;
- **walk**: the expert walking ``--scenes`` held-out scenes: the slip speed of every foot in
  contact on every control step (median and 90th percentile), and the expert's and the shipped
  PFNN's success on those scenes (whether the walk still works on the changed physics);
- **cost**: wall time per physics step of the walking model.

The slip speed is the horizontal speed of the foot's material point at the contact (the foot
geom's linear velocity plus its angular velocity crossed with the lever to the contact point),
so a foot that rolls without sliding reads zero.

    python bench/bench_foot_creep.py [--robots quadruped,biped] [--scenes 5] [--json F]
"""

from __future__ import annotations

import argparse
import json
import os
import time
from dataclasses import dataclass
from typing import Any

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco
import numpy as np

from sim.registry import task_for
from sim.robot import load_model, robot_info
from sim.rollout import run_episode


@dataclass(frozen=True)
class Contact:
    """A contact setting: MuJoCo's friction cone and impratio."""

    name: str
    cone: int
    impratio: float

    def apply(self, model: mujoco.MjModel) -> None:
        model.opt.cone = self.cone
        model.opt.impratio = self.impratio


PYRAMIDAL, ELLIPTIC = int(mujoco.mjtCone.mjCONE_PYRAMIDAL), int(mujoco.mjtCone.mjCONE_ELLIPTIC)
SETTINGS = (
    Contact("pyramidal, impratio 1 (MuJoCo's default)", PYRAMIDAL, 1.0),
    Contact("pyramidal, impratio 100", PYRAMIDAL, 100.0),
    Contact("elliptic, impratio 1", ELLIPTIC, 1.0),
    Contact("elliptic, impratio 10", ELLIPTIC, 10.0),
    Contact("elliptic, impratio 100 (Menagerie's legged)", ELLIPTIC, 100.0),
)


def foot_slip(model: mujoco.MjModel, data: mujoco.MjData, feet: set[int]) -> list[float]:
    """Horizontal slip speeds [m/s] of the feet's contacts with anything that is not a robot
    foot, now."""
    out = []
    vel = np.zeros(6)
    for c in data.contact[: data.ncon]:
        if c.dist > 0:
            continue
        g = int(c.geom1) if int(c.geom1) in feet else int(c.geom2) if int(c.geom2) in feet else -1
        if g < 0:
            continue
        mujoco.mj_objectVelocity(model, data, mujoco.mjtObj.mjOBJ_GEOM, g, vel, 0)
        lever = np.asarray(c.pos) - data.geom_xpos[g]
        point = vel[3:] + np.cross(vel[:3], lever)
        out.append(float(np.hypot(point[0], point[1])))
    return out


def _feet(model: mujoco.MjModel, robot: str) -> set[int]:
    names = robot_info(robot).foot_geoms
    return {mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, n) for n in names}


def push(robot: str, contact: Contact, fraction: float) -> dict[str, float]:
    """The standing robot pushed sideways below its friction limit."""
    model = load_model(robot)
    contact.apply(model)
    data = mujoco.MjData(model)
    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "home")
    mujoco.mj_resetDataKeyframe(model, data, key)
    data.ctrl[:] = model.key_ctrl[key] if model.nkey else data.ctrl
    base = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, robot_info(robot).base_body)
    mass = float(mujoco.mj_getTotalmass(model))
    feet = _feet(model, robot)
    mu = float(max(model.geom_friction[g, 0] for g in feet))
    force = fraction * mu * mass * float(-model.opt.gravity[2])
    steps = round(1.0 / model.opt.timestep)
    mujoco.mj_step(model, data, steps)  # settle
    x0 = data.xpos[base].copy()
    data.xfrc_applied[base, 1] = force
    slip: list[float] = []
    for k in range(2 * steps):
        mujoco.mj_step(model, data)
        if k >= steps:
            slip += foot_slip(model, data, feet)
    drift = float(np.hypot(*(data.xpos[base][:2] - x0[:2])))
    return {
        "force_n": force,
        "slip_mean_cm_s": 100 * float(np.mean(slip)) if slip else float("nan"),
        "base_drift_cm": 100 * drift,
        "upright": bool(data.xmat[base][8] > 0.8),
    }


def _recorder(slip: list[float], feet: set[int]) -> Any:
    """A frame hook that adds the feet's slip speeds of each control step to ``slip``."""

    def frame(model: mujoco.MjModel, data: mujoco.MjData) -> None:
        slip.extend(foot_slip(model, data, feet))

    return frame


def walk(robot: str, contact: Contact, scenes: int) -> dict[str, Any]:
    """The expert on held-out scenes: slip of the feet in contact; expert and PFNN success."""
    task = task_for(robot)
    cfg = task.rollout_config()
    slip: list[float] = []
    wins = {"expert": 0, "pfnn": 0}
    step_s: list[float] = []
    for seed in range(1_000_000, 1_000_000 + scenes):
        scene = task.scene(seed)
        for who in ("expert", "pfnn"):
            stage = task.stage(scene)
            contact.apply(stage.model)
            pol = stage.expert(cfg.settings()) if who == "expert" else stage.pfnn()
            frame = _recorder(slip, _feet(stage.model, robot)) if who == "expert" else None
            t0 = time.perf_counter()
            res = run_episode(scene, pol, cfg, stage=stage, on_frame=frame)
            if who == "expert":
                n = res.steps * round(cfg.control_period_s / stage.model.opt.timestep)
                step_s.append((time.perf_counter() - t0) / max(n, 1))
            wins[who] += int(res.success)
    s = np.asarray(slip)
    return {
        "slip_median_cm_s": 100 * float(np.median(s)),
        "slip_p90_cm_s": 100 * float(np.percentile(s, 90)),
        "contacts": len(s),
        "expert_success": wins["expert"],
        "pfnn_success": wins["pfnn"],
        "scenes": scenes,
        "episode_us_per_physics_step": 1e6 * float(np.median(step_s)),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--robots", default="quadruped,biped")
    ap.add_argument("--scenes", type=int, default=5)
    ap.add_argument("--push-fraction", type=float, default=0.3)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    rows = []
    for robot in args.robots.split(","):
        for contact in SETTINGS:
            row = {"robot": robot, "setting": contact.name,
                   "push": push(robot, contact, args.push_fraction),
                   "walk": walk(robot, contact, args.scenes)}  # fmt: skip
            rows.append(row)
            p, w = row["push"], row["walk"]
            print(f"{robot:9s} {contact.name:45s} push: slip {p['slip_mean_cm_s']:6.2f} cm/s, "
                  f"base {p['base_drift_cm']:6.2f} cm | walk: slip median "
                  f"{w['slip_median_cm_s']:5.2f}, p90 {w['slip_p90_cm_s']:5.2f} cm/s, expert "
                  f"{w['expert_success']}/{w['scenes']}, pfnn {w['pfnn_success']}/{w['scenes']}, "
                  f"{w['episode_us_per_physics_step']:.0f} us/step", flush=True)  # fmt: skip
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"mujoco": mujoco.__version__, "rows": rows}, f, indent=1)


if __name__ == "__main__":
    main()
