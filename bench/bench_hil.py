"""Hardware in the loop against the physics rig: does deploy do what rollout does?

For each held-out scene seed S (from 1,000,000, the evaluation range) this runs, as a user
would, each command in its own process:

1. ``robopfnn rollout --seed S --json R.json``: the PFNN in simulated physics;
2. ``robopfnn mock-rig --robot arm --physics --scene-seed S``: virtual servos moving a MuJoCo
   simulation of the same scene, in real time, behind a pty;
3. ``robopfnn deploy --robot arm --port PTY --scene-seed S --max-seconds T``: the real deploy
   path (dynamixel-sdk over the pty, the streaming loop and its safety) with the PFNN fed the
   measured servo state; T is the rollout's time limit.

It reports per scene both outcomes (success, time, final error, clearance) and the rate the
issue asks for: deploy successes among the scenes where rollout succeeds. The result goes to
``--json`` (default bench_hil.json) with the machine it ran on.

Usage: python bench/bench_hil.py [--scenes 20] [--first 1000000] [--json PATH]
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path
from typing import Any

import hil_harness  # beside this script

TIME_LIMIT_S = 10.0
"""The arm task's episode time limit (``RolloutConfig.max_time_s``), given to deploy too."""


def _rollout(seed: int, out: Path) -> dict[str, Any]:
    r = hil_harness.rollout("arm", seed, out)
    return {"success": bool(r["success"]), "reached": bool(r["reached"]),
            "time_s": r["time_s"], "final_error_m": r["final_error_m"],
            "min_clearance_m": r["min_clearance_m"], "collisions": r["collisions"]}


def _deploy(seed: int, out: Path) -> dict[str, Any]:
    s, rc, wall = hil_harness.deploy_on_rig(
        "arm", seed, out, [], ["--max-seconds", str(TIME_LIMIT_S)], timeout_s=300
    )
    v = s.get("goal_verdict") or {}
    return {"success": rc == 0, "reason": s["reason"], "reached": s.get("reached"),
            "final_error_m": s.get("final_error_m"), "time_s": s["ticks"] * s["period_mean_s"],
            "min_clearance_m": v.get("min_clearance_m"),
            "obstacle_contact_ticks": v.get("obstacle_contact_ticks"), "ticks": s["ticks"],
            "overruns": s["overruns"], "period_mean_s": s["period_mean_s"],
            "period_std_s": s["period_std_s"], "wall_s": wall}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenes", type=int, default=20)
    ap.add_argument("--first", type=int, default=1_000_000)
    ap.add_argument("--json", type=Path, default=Path("bench_hil.json"))
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench_hil_") as tmp:
        out = Path(tmp)
        for seed in range(args.first, args.first + args.scenes):
            r = _rollout(seed, out)
            d = _deploy(seed, out)
            rows.append({"seed": seed, "rollout": r, "deploy": d})
            err = d["final_error_m"]
            print(f"seed {seed}: rollout {'ok  ' if r['success'] else 'FAIL'} "
                  f"{r['time_s']:5.2f} s {r['final_error_m'] * 100:5.1f} cm | deploy "
                  f"{'ok  ' if d['success'] else 'FAIL'} {d['time_s']:5.2f} s "
                  f"{(err or float('nan')) * 100:5.1f} cm, {d['reason']}, "
                  f"{d['obstacle_contact_ticks']} contact ticks, {d['overruns']} overruns",
                  flush=True)
    both = [x for x in rows if x["rollout"]["success"]]
    kept = sum(x["deploy"]["success"] for x in both)
    result = {
        "scenes": len(rows), "rollout_successes": len(both),
        "deploy_successes_where_rollout_succeeds": kept,
        "rate": kept / len(both) if both else None,
        "deploy_successes": sum(x["deploy"]["success"] for x in rows),
        "machine": hil_harness.machine(),
        "per_scene": rows,
    }
    args.json.write_text(json.dumps(result, indent=1))
    print(f"deploy succeeded on {kept} of the {len(both)} scenes where rollout succeeded "
          f"({result['deploy_successes']} of {len(rows)} in all); {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
