"""Benchmark of the quadruped expert on flat ground: falls, achieved speed, heading error.

For each commanded forward speed (0.05..0.25 m/s, no turn) and each commanded turn rate
(-1..1 rad/s, in place and at 0.1 m/s) the expert walks the quadruped for ``--seconds`` (60 by
default) of simulated physics from ``home``; the figures of each run are those of
``expert_walk.walk`` (beside this script). ``fell``: trunk up-axis z < 0.5, trunk below 40 %
of its standing height, or a trunk or thigh geom on the floor (the quadruped task's fall rule).

Run: ``python bench/bench_quadruped_expert.py [--seconds 60] [--period 0.01] [--gait trot]
[--json out.json]``; ``--set name=value`` overrides a field of QuadrupedExpertConfig.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import platform
from typing import Any

import expert_walk  # beside this script
import mujoco

from sim.legged.leg_ik import LEGS
from sim.legged.quadruped_expert import QuadrupedExpert, QuadrupedExpertConfig

SPEEDS = (0.05, 0.10, 0.15, 0.20, 0.25)
TURNS = [(v, w) for v in (0.0, 0.1) for w in (-1.0, -0.5, 0.5, 1.0)]


def _fall_check(model: mujoco.MjModel, standing_height: float) -> expert_walk.FallCheck:
    bodies = {model.body("trunk").id} | {model.body(f"{leg}_thigh").id for leg in LEGS}
    bad = {g for g in range(model.ngeom) if int(model.geom_bodyid[g]) in bodies}
    return expert_walk.FallCheck(model, "trunk", bad, 0.5, standing_height)


def run(vx: float, wz: float, seconds: float, period: float,
        cfg: QuadrupedExpertConfig) -> dict[str, Any]:
    """One walk on flat ground (``expert_walk.walk``)."""
    return expert_walk.walk(
        "quadruped", "trunk", lambda m: QuadrupedExpert(m, cfg, period), _fall_check,
        [f"{leg}_foot" for leg in LEGS], vx, wz, seconds, period,
    )  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--period", type=float, default=0.01, help="control period [s]")
    ap.add_argument("--gait", default="trot")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE")
    ap.add_argument("--cases", default="all", help="'all', 'speeds', 'turns' or 'vx,wz;vx,wz'")
    ap.add_argument("--json", help="write the results here")
    args = ap.parse_args()
    cfg = expert_walk.override(QuadrupedExpertConfig(gait=args.gait), args.set)
    results = []
    for vx, wz in expert_walk.cases(args.cases, SPEEDS, TURNS):
        r = run(vx, wz, args.seconds, args.period, cfg)
        print(json.dumps(r), flush=True)
        results.append(r)
    summary = expert_walk.summary(results)
    print(json.dumps(summary))
    if args.json:
        with open(args.json, "w", encoding="utf-8") as f:
            machine = platform.processor() or platform.machine()
            json.dump({"config": dataclasses.asdict(cfg), "period_s": args.period,
                       "seconds": args.seconds, "machine": machine,
                       "summary": summary, "runs": results}, f, indent=1)


if __name__ == "__main__":
    main()
