"""A mocap character (a PFNN trained on mocap) judged against its own mocap, steered by held-out
random command timelines (:mod:`robopfnn.motion.character_run`).

Reports, over ``--timelines`` seeded timelines of ``--seconds`` each (seeds from ``--seed``;
the character's own command ranges, so inside the data's speeds):

- foot sliding on predicted-contact frames (median of the runs' medians) beside the mocap's
  own on its contact frames, and their ratio (target <= 1.5), of the pose shown (the foot IK
  holds a stance foot where it landed, so this is small by construction) and of the network's
  own joints (what it learnt);
- bone-length error (largest over all runs), speed and turn-rate error against the command
  (median of the runs' medians), runs flagged diverged;
- per style (every gait or style name the model takes): one timeline held in that style,
  whether it diverged and its speed error; and one timeline switching style every 3 s;
- a long run (``--minutes``) of random commands: diverged or not, the furthest a joint went
  beyond the mocap's range;
- the viewer loop's cost per frame on one core (the network step and the skeleton's pose, no
  drawing) against the frame period: the headroom over real time (target >= 3).

    python bench/bench_characters.py --character human --model human [--timelines 20]
        [--seed 70000] [--seconds 20] [--minutes 10] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one core, as the target says

import numpy as np
from hil_harness import cpu_model  # beside this script

from robopfnn.command.command import Command
from robopfnn.command.sources import TimelineSource, random_timeline
from robopfnn.motion.character import Character
from robopfnn.motion.character_run import judge_run, run_character
from robopfnn.motion.character_spec import character_spec
from robopfnn.pfnn.modelfile import load_model


def _model_path(text: str) -> Path:
    from robopfnn.models import default_model_path, shipped_robots

    return default_model_path(text) if text in shipped_robots() else Path(text)


def _median(values: list[float | None]) -> float | None:
    v = [x for x in values if x is not None]
    return round(float(np.median(v)), 4) if v else None


def timelines(model: Any, spec: Any, seeds: range, seconds: float) -> dict[str, Any]:
    runs = []
    for s in seeds:
        src = random_timeline(spec.ranges, np.random.default_rng(s), seconds)
        runs.append(judge_run(run_character(Character(model, spec=spec), src, seconds), spec))
    slide = _median([r["foot_sliding_median_m_per_frame"] for r in runs])
    net = _median([r["foot_sliding_network_median_m_per_frame"] for r in runs])
    mocap = spec.mocap_sliding_m
    bones = [r["bone_length_error_max_m"] for r in runs if r["bone_length_error_max_m"]]
    return {
        "timelines": len(runs),
        "foot_sliding_median_m_per_frame": slide,
        "mocap_foot_sliding_median_m_per_frame": mocap,
        "sliding_ratio": round(slide / mocap, 2) if slide is not None and mocap else None,
        "foot_sliding_network_median_m_per_frame": net,
        "network_sliding_ratio": round(net / mocap, 2) if net is not None and mocap else None,
        "bone_length_error_max_m": round(max(bones), 4) if bones else None,
        "speed_error_median_mps": _median([r["speed_error_median_mps"] for r in runs]),
        "yaw_rate_error_median_radps": _median([r["yaw_rate_error_median_radps"] for r in runs]),
        "diverged": sum(bool(r["diverged"]) for r in runs),
        "floating_share_max": round(max(r["floating_share"] for r in runs), 4),
    }


def styles(model: Any, spec: Any, seed: int, seconds: float) -> dict[str, Any]:
    """One timeline per style name, and one switching style every 3 s."""
    out: dict[str, Any] = {}
    for name in spec.ranges.styles:
        src = random_timeline(spec.ranges, np.random.default_rng(seed), seconds, style=name)
        r = judge_run(run_character(Character(model, spec=spec), src, seconds), spec)
        out[name] = {"diverged": r["diverged"], "speed_error_median_mps":
                     r["speed_error_median_mps"]}  # fmt: skip
    rng = np.random.default_rng(seed + 1)
    names = list(spec.ranges.styles)
    entries = [(t, Command(float(rng.uniform(0.2, 1.0)) * spec.ranges.max_vx, 0.0,
                           float(rng.uniform(-0.5, 0.5)) * spec.ranges.max_yaw_rate,
                           names[int(rng.integers(len(names)))]))
               for t in np.arange(0.5, seconds, 3.0)]  # fmt: skip
    r = judge_run(run_character(Character(model, spec=spec),
                                TimelineSource(entries, seconds), seconds), spec)  # fmt: skip
    out["switching_every_3s"] = {"diverged": r["diverged"],
                                 "speed_error_median_mps": r["speed_error_median_mps"]}  # fmt: skip
    return out


def long_run(model: Any, spec: Any, seed: int, minutes: float) -> dict[str, Any]:
    seconds = 60.0 * minutes
    src = random_timeline(spec.ranges, np.random.default_rng(seed), seconds)
    t0 = time.perf_counter()
    r = judge_run(run_character(Character(model, spec=spec), src, seconds), spec)
    return {"minutes": minutes, "diverged": r["diverged"],
            "joint_beyond_range_max_m": r["joint_beyond_range_max_m"],
            "frames_out_of_range": r["frames_out_of_range"],
            "floating_share": round(r["floating_share"], 4),
            "speed_error_median_mps": r["speed_error_median_mps"],
            "wall_s": round(time.perf_counter() - t0, 1)}  # fmt: skip


def headroom(model: Any, spec: Any, frames: int = 900) -> dict[str, Any]:
    """Frames a second of the viewer loop's work (step + pose) over the frame rate."""
    from sim.character.skeleton import SkeletonScene

    scene = SkeletonScene(spec)
    ch = Character(model, spec=spec)
    cmd = Command(0.6 * spec.ranges.max_vx, 0.0, 0.3 * spec.ranges.max_yaw_rate)
    for _ in range(30):
        ch.step(cmd)
    t0 = time.perf_counter()
    for _ in range(frames):
        ch.step(cmd)
        scene.show(ch)
    per = (time.perf_counter() - t0) / frames
    return {"ms_per_frame": round(1e3 * per, 3), "fps": spec.fps, "mode": ch.cfg.mode,
            "headroom_x_real_time": round(1.0 / (per * spec.fps), 1)}  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--character", choices=("human", "dog"), required=True)
    ap.add_argument("--model", required=True, help="model file, or a shipped model's name")
    ap.add_argument("--timelines", type=int, default=20)
    ap.add_argument("--seed", type=int, default=70_000, help="first held-out timeline seed")
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    path = _model_path(args.model)
    model = load_model(path)
    spec = character_spec(model, args.character)
    out: dict[str, Any] = {"cpu": cpu_model(), "numpy": np.__version__, "model": str(path),
                           "character": args.character}  # fmt: skip
    t0 = time.perf_counter()
    out["commands"] = timelines(model, spec, range(args.seed, args.seed + args.timelines),
                                args.seconds)  # fmt: skip
    print("commands", json.dumps(out["commands"]), flush=True)
    out["styles"] = styles(model, spec, args.seed + 10_000, args.seconds)
    print("styles", json.dumps(out["styles"]), flush=True)
    if args.minutes > 0:
        out["long_run"] = long_run(model, spec, args.seed + 20_000, args.minutes)
        print("long_run", json.dumps(out["long_run"]), flush=True)
    out["viewer_loop"] = headroom(model, spec)
    print("viewer_loop", json.dumps(out["viewer_loop"]), flush=True)
    out["wall_s"] = round(time.perf_counter() - t0, 1)
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
