"""Benchmark of the biped expert on flat ground: falls, achieved speed, heading error, pushes.

For each commanded forward speed (0.04..0.12 m/s, no turn) and each commanded turn rate
(+-0.15 and +-0.3 rad/s at 0.1 m/s, +-0.3 rad/s in place) the expert walks the biped for
``--seconds`` (60 by default) of simulated physics from ``home``; the figures of each run are
those of ``expert_walk.walk`` (beside this script). ``fell``: torso up-axis z < 0.85, torso
below 40 % of its standing height, or any geom but the two feet on the floor (the biped
task's fall rule).

``--pushes`` adds a push sweep instead: walking at 0.1 m/s, the torso gets a horizontal impulse
(forward, back, left, right; 0.3..0.8 N s) at one of four times a quarter step apart, and the
run counts as survived if it has not fallen 3 s later.

Run: ``python bench/bench_biped_expert.py [--seconds 60] [--period 0.008] [--pushes]
[--json out.json]``; ``--set name=value`` overrides a field of BipedExpertConfig.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import platform
from typing import Any

import expert_walk  # beside this script
import mujoco
import numpy as np

from sim.legged.biped_expert import BipedExpert, BipedExpertConfig
from sim.legged.biped_ik import SIDES

SPEEDS = (0.04, 0.08, 0.10, 0.12)
TURNS = ((0.1, -0.3), (0.1, -0.15), (0.1, 0.15), (0.1, 0.3), (0.0, -0.3), (0.0, 0.3))
PUSHES = (0.3, 0.45, 0.6, 0.8)
PUSH_DIRS = {"forward": (1.0, 0.0), "back": (-1.0, 0.0), "left": (0.0, 1.0),
             "right": (0.0, -1.0)}
FEET = [f"{s}_foot" for s in SIDES]


def _fall_check(model: mujoco.MjModel, standing_height: float) -> expert_walk.FallCheck:
    feet = {model.geom(f).id for f in FEET}
    bad = {g for g in range(model.ngeom) if model.geom_bodyid[g] != 0 and g not in feet}
    return expert_walk.FallCheck(model, "torso", bad, 0.85, standing_height)


def run(vx: float, wz: float, seconds: float, period: float, cfg: BipedExpertConfig,
        push: tuple[float, np.ndarray] | None = None) -> dict[str, Any]:
    """One walk on flat ground (``expert_walk.walk``); ``push`` = (time [s], impulse (2,)
    [N s]) on the torso."""
    return expert_walk.walk(
        "biped", "torso", lambda m: BipedExpert(m, cfg, period), _fall_check, FEET,
        vx, wz, seconds, period, push,
    )  # fmt: skip


def push_sweep(period: float, cfg: BipedExpertConfig) -> dict[str, Any]:
    """Survived pushes out of four push times, per direction and impulse."""
    step = 0.5 * cfg.period_s
    times = [4.0 + i * 0.25 * step for i in range(4)]
    out: dict[str, Any] = {}
    for name, (dx, dy) in PUSH_DIRS.items():
        row = {}
        for mag in PUSHES:
            ok = sum(not run(0.1, 0.0, t + 3.0, period, cfg,
                             (t, mag * np.array([dx, dy])))["fell"] for t in times)
            row[str(mag)] = f"{ok}/{len(times)}"
        out[name] = row
        print(json.dumps({name: row}), flush=True)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--period", type=float, default=0.008, help="control period [s]")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE")
    ap.add_argument("--cases", default="all", help="'all', 'speeds', 'turns' or 'vx,wz;vx,wz'")
    ap.add_argument("--pushes", action="store_true", help="run the push sweep instead")
    ap.add_argument("--json", help="write the results here")
    args = ap.parse_args()
    cfg = expert_walk.override(BipedExpertConfig(), args.set)
    machine = platform.processor() or platform.machine()
    if args.pushes:
        result: dict[str, Any] = {"pushes": push_sweep(args.period, cfg)}
    else:
        runs = []
        for vx, wz in expert_walk.cases(args.cases, SPEEDS, TURNS):
            r = run(vx, wz, args.seconds, args.period, cfg)
            print(json.dumps(r), flush=True)
            runs.append(r)
        summary = expert_walk.summary(runs)
        print(json.dumps(summary))
        result = {"summary": summary, "runs": runs}
    if args.json:
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump({"config": dataclasses.asdict(cfg), "period_s": args.period,
                       "seconds": args.seconds, "machine": machine, **result}, f, indent=1)


if __name__ == "__main__":
    main()
