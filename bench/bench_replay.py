"""Replay benchmark: retarget the issue's clips and print their metrics and speed.

Needs ../shared/mocap. Arm: Bandai bye, byebye, guide (normal style); biped: Bandai walk and
bow (normal style), the bow also in dynamic mode on a free and a supported base; quadruped:
a dog walk and a dog trot stretch, also in dynamic mode (free base). One process, one core
(``OMP_NUM_THREADS=1``), kinematic metrics unless ``mode`` says dynamic. ``x_realtime`` is
clip seconds over retargeting CPU seconds (labelling excluded), best of ``--repeat`` runs;
``x_realtime_cold`` the same over as many runs that each first empty the cache of collision
pairs, so that they also select the robot's pairs (what a fresh process pays), alternated with
the others so that both see the same load on a shared machine.

    python bench/bench_replay.py [--repeat 3]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

from hil_harness import cpu_model  # beside this script

from robopfnn.cli.replay import crop, joint_speeds
from robopfnn.motion.labelling import label_file
from sim.replay import collision
from sim.replay.maps import load_map, replay_model, shipped_map_path
from sim.replay.metrics import kinematic_metrics
from sim.replay.pipeline import retarget_clip
from sim.replay.playback import Base, dynamic_metrics

MOCAP = Path(__file__).resolve().parents[2] / "shared" / "mocap"
BANDAI = "bandai1/data/dataset-1_{}_normal_001.bvh"
CASES: list[tuple[str, str, str, float, float | None, tuple[Base, ...]]] = [
    # robot, skeleton, clip, start, end, dynamic bases
    ("arm", "bandai", BANDAI.format("bye"), 0.0, None, ()),
    ("arm", "bandai", BANDAI.format("byebye"), 0.0, None, ()),
    ("arm", "bandai", BANDAI.format("guide"), 0.0, None, ()),
    ("biped", "bandai", BANDAI.format("walk"), 0.0, None, ()),
    ("biped", "bandai", BANDAI.format("bow"), 0.0, None, ("free", "supported")),
    ("quadruped", "dog", "dog/D1_007_KAN01_001.bvh", 1.0, 5.0, ("free",)),  # walk
    ("quadruped", "dog", "dog/D1_009_KAN01_002.bvh", 4.1, 7.1, ("free",)),  # trot
]
KEYS = ("tracking_error_median_m", "tracking_error_max_m", "joint_limit_violations",
        "self_collisions", "time_stretch", "foot_sliding_max_m_per_frame",
        "foot_sliding_median_m_per_frame", "foot_penetration_max_m", "ik_steps",
        "pin_releases", "qp_failures")  # fmt: skip
DYNAMIC_KEYS = ("base", "upright", "base_tilt_max_deg", "base_tilt_from_reference_max_deg",
                "dynamic_tracking_error_median_m", "dynamic_tracking_error_max_m",
                "dynamic_tracking_error_base_frame_median_m",
                "dynamic_tracking_error_base_frame_max_m",
                "dynamic_joint_error_median_rad")  # fmt: skip


def _round(v: object) -> object:
    return round(v, 4) if isinstance(v, float) else v


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="timing runs per clip")
    args = parser.parse_args()
    print(json.dumps({"machine": cpu_model(), "cpus": os.cpu_count(),
                      "load_avg_1min": round(os.getloadavg()[0], 2),
                      "omp_threads": os.environ.get("OMP_NUM_THREADS"),
                      "python": platform.python_version()}), flush=True)  # fmt: skip
    for robot, skeleton, rel, start, end, bases in CASES:
        clip = crop(label_file(MOCAP / rel), start, end)
        rmap = load_map(shipped_map_path(robot, skeleton))
        model = replay_model(robot, rmap)
        took: dict[bool, list[float]] = {True: [], False: []}
        for _ in range(max(1, args.repeat)):
            for cold in (True, False):
                if cold:
                    collision._REACHABLE.clear()  # this run pays for the pair selection
                t0 = time.process_time()
                rc = retarget_clip(clip, robot, model, rmap, joint_speeds(robot))
                took[cold].append(time.process_time() - t0)
        m = kinematic_metrics(rc)
        row = {"robot": robot, "clip": Path(rel).name, "seconds": round(clip.duration_s, 2),
               "x_realtime": round(clip.duration_s / min(took[False]), 1),
               "x_realtime_cold": round(clip.duration_s / min(took[True]), 1),
               "mode": "kinematic"}  # fmt: skip
        row.update({k: _round(m[k]) for k in KEYS if k in m})
        print(json.dumps(row), flush=True)
        for base in bases:
            d = dynamic_metrics(rc, base=base)
            dyn: dict[str, object] = {"robot": robot, "clip": Path(rel).name, "mode": "dynamic"}
            dyn.update({k: _round(d[k]) for k in DYNAMIC_KEYS if k in d})
            print(json.dumps(dyn), flush=True)
    print(json.dumps({"load_avg_1min": round(os.getloadavg()[0], 2)}), flush=True)


if __name__ == "__main__":
    main()
