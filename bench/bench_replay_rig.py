"""Mocap replay on the physics rig: each clip streamed as a user streams it, ``robopfnn
replay CLIP --robot R --port PTY`` against ``robopfnn mock-rig --robot R --physics`` (each
command in its own process), the rig's simulated trunk judged when the servos let go.

Needs ../shared/mocap. Biped: Bandai takes of the upper-body contents (normal style);
quadruped: the dog's standing stretches of ``bench_replay_balance.py``. Per clip: the stream's
stop reason and ticks, and ``upright`` (the trunk's up axis within 60 deg of vertical when
deploy's servos let go: a robot that fell stays down). The robot stands at home when the rig
starts, its servos limp until deploy switches them on (it may sag first); replay leads in
from home to the clip's first pose at the servos' speeds.

    python bench/bench_replay_rig.py [--robot biped|quadruped] [--rate HZ] [--json F]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Any

from hil_harness import CLI, machine  # beside this script

MOCAP = Path(__file__).resolve().parents[2] / "shared" / "mocap"
BIPED = [(f"bandai1/data/dataset-1_{c}_normal_001.bvh", None, None)
         for c in ("bye", "byebye", "guide", "respond", "call")]  # fmt: skip
QUADRUPED = [("dog/D1_003_KAN01_001.bvh", 2.0, 6.0), ("dog/D1_006_KAN01_001.bvh", 2.0, 6.0),
             ("dog/D1_001_KAN01_001.bvh", 14.0, 18.0)]  # fmt: skip
UPRIGHT_Z = math.cos(math.radians(60))
"""The least world z of the trunk's up axis that counts as upright."""


def up_z(quat: list[float]) -> float:
    """World z of the up axis of the body with orientation ``quat`` (w, x, y, z)."""
    _, x, y, _ = quat
    return 1.0 - 2.0 * (x * x + y * y)


def replay_on_rig(robot: str, clip: Path, start: float | None, end: float | None,
                  out: Path, replay_args: tuple[str, ...] = ()) -> dict[str, Any]:  # fmt: skip
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    truth = out / f"{clip.stem}_truth.json"
    rig = subprocess.Popen([*CLI, "mock-rig", "--robot", robot, "--physics", "--state-out",
                            str(truth)], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                           text=True, env=env)  # fmt: skip
    try:
        assert rig.stdout is not None
        pty = rig.stdout.readline().strip()
        if not pty:
            raise RuntimeError("mock-rig printed no port")
        crop = [] if start is None else ["--start", f"{start:g}", "--end", f"{end:g}"]
        summary = out / f"{clip.stem}.json"
        t0 = time.monotonic()
        proc = subprocess.run([*CLI, "replay", str(clip), "--robot", robot, "--port", pty,
                               *crop, *replay_args, "--json", str(summary), "--log",
                               str(out / f"{clip.stem}.csv")],
                              capture_output=True, text=True, timeout=900, env=env)  # fmt: skip
        wall = time.monotonic() - t0
    finally:
        rig.terminate()
        rig.wait(timeout=30)
    if not summary.exists() or not truth.exists():
        raise RuntimeError(f"replay of {clip.name} wrote no summary: {proc.stderr[-800:]}")
    s = json.loads(summary.read_text())
    t = json.loads(truth.read_text())
    quat = t.get("base_quat_at_release", t["base_quat"])
    stream = s.get("stream", {})
    return {"clip": clip.stem, "start": start, "end": end, "exit_code": proc.returncode,
            "reason": stream.get("reason"), "ticks": stream.get("ticks"),
            "ticks_commanded": stream.get("ticks_commanded"),
            "time_stretch": s.get("time_stretch"), "upright": up_z(quat) > UPRIGHT_Z,
            "up_z": round(up_z(quat), 3), "wall_s": round(wall, 1)}  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", choices=("biped", "quadruped"), default="biped")
    ap.add_argument("--rate", type=float, default=None,
                    help="replay's streaming rate [Hz] (replay --rate; default: replay's)")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    extra = () if args.rate is None else ("--rate", f"{args.rate:g}")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for rel, start, end in BIPED if args.robot == "biped" else QUADRUPED:
            r = replay_on_rig(args.robot, MOCAP / rel, start, end, Path(tmp), extra)
            rows.append(r)
            print(json.dumps(r), flush=True)
    out = {"robot": args.robot, "rate_hz": args.rate, "clips": rows,
           "upright": sum(r["upright"] for r in rows), "machine": machine()}  # fmt: skip
    print(json.dumps({k: v for k, v in out.items() if k != "clips"}))
    if args.json:
        args.json.write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
