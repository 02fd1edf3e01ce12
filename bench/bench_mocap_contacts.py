"""Foot contacts as the labeller finds them on real mocap: stance and double support per
dataset and content (human walks), duty factor per gait label (dog), and the dog's footfall
gaits (:mod:`robopfnn.motion.footfalls`): frames, duty factor, median speed, strides and how
far their touchdown lags lie from the gait's template.

Human walking has a foot down about 60 % of the time and both feet about 20 % (heel strike to
toe-off); a dog's duty factor is about 0.6-0.75 at a walk and 0.5 at a trot.

    python bench/bench_mocap_contacts.py [--mocap ../shared/mocap] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import re
import time
from pathlib import Path
from typing import Any

import numpy as np
from hil_harness import cpu_model  # beside this script

from robopfnn.motion.labelling import label_file

SETS = {
    "bandai1": ("bandai1/data", "dataset-1_walk*.bvh"),
    "bandai2": ("bandai2/data", "dataset-2_walk*.bvh"),
    "dog": ("dog", "*.bvh"),
}


def _human(files: list[Path]) -> dict[str, Any]:
    """Stance share (mean over feet and frames) and double-support share, per content."""
    acc: dict[str, list[float]] = {}
    for f in files:
        c = label_file(f).contacts
        m = re.match(r"dataset-\d_([a-z-]+)_", f.name)
        for key in ("all", m[1] if m else "other"):
            a = acc.setdefault(key, [0.0, 0.0, 0.0])
            a[0] += len(c)
            a[1] += float(c.mean(axis=1).sum())
            a[2] += float(c.all(axis=1).sum())
    return {k: {"frames": int(a[0]), "stance": round(a[1] / a[0], 3),
                "double_support": round(a[2] / a[0], 3)} for k, a in acc.items()}  # fmt: skip


def _dog(files: list[Path], kind: str = "gait") -> dict[str, Any]:
    """Duty factor (the share of frames a paw is down, over the four) per label of ``kind``."""
    acc: dict[str, list[float]] = {}
    for f in files:
        clip = label_file(f)
        gait, names = clip.labels[kind], clip.label_names[kind]
        for gi, name in enumerate(names):
            on = gait == gi
            if on.any():
                a = acc.setdefault(name, [0.0, 0.0])
                a[0] += int(on.sum())
                a[1] += float(clip.contacts[on].mean(axis=1).sum())
    return {k: {"frames": int(a[0]), "duty": round(a[1] / a[0], 3)} for k, a in acc.items()}


def _footfalls(files: list[Path]) -> dict[str, Any]:
    """Per footfall gait: frames, duty, median speed, strides, template distance (median, p90),
    and the share of moving frames (speed >= 0.25 m/s) inside a classified stride."""
    from robopfnn.motion.clip import UP_AXIS
    from robopfnn.motion.footfalls import footfall_gait

    out = _dog(files, "footfall")
    speeds: dict[str, list[np.ndarray]] = {}
    dist: dict[str, list[float]] = {}
    moving = covered = 0
    for f in files:
        clip = label_file(f)
        hips = clip.positions[:, clip.joint_names.index(clip.meta["root_joint"]), UP_AXIS]
        ids, names, found = footfall_gait(clip.contacts, clip.speed(), hips, clip.fps)
        inside = np.zeros(len(ids), bool)
        for s in found:
            dist.setdefault(s.gait, []).append(s.template_distance)
            inside[s.start : s.stop] = True
        fast = clip.speed() >= 0.25
        moving += int(fast.sum())
        covered += int((fast & inside).sum())
        for i, n in enumerate(names):
            speeds.setdefault(n, []).append(clip.speed()[ids == i])
    for n, entry in out.items():
        entry["speed_median_mps"] = round(float(np.median(np.concatenate(speeds[n]))), 3)
        d = dist.get(n, [])
        entry["strides"] = len(d)
        if d:
            entry["template_distance_median"] = round(float(np.median(d)), 3)
            entry["template_distance_p90"] = round(float(np.percentile(d, 90)), 3)
    return {"gaits": out, "moving_frames_in_strides": round(covered / max(moving, 1), 3)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--mocap", type=Path, default=Path(__file__).parents[2] / "shared/mocap")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    out: dict[str, Any] = {"cpu": cpu_model(), "numpy": np.__version__}
    for name, (sub, pattern) in SETS.items():
        files = sorted((args.mocap / sub).glob(pattern))
        if not files:
            raise SystemExit(f"no {pattern} under {args.mocap / sub}")
        t0 = time.perf_counter()
        out[name] = _dog(files) if name == "dog" else _human(files)
        if name == "dog":
            out["dog_footfalls"] = _footfalls(files)
            print("dog_footfalls", json.dumps(out["dog_footfalls"]), flush=True)
        out[name + "_wall_s"] = round(time.perf_counter() - t0, 1)
        print(name, json.dumps(out[name]), flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
