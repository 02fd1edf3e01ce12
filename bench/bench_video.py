"""Rollout videos: what a video adds to ``robopfnn rollout`` (the shipped PFNN, offscreen GL).

Runs the episode of ``robopfnn rollout --robot R --seed S`` once per case, each case in a
fresh process (so each has its own peak memory and its own GL context):

* ``none``: no video;
* ``before``: the recorder as it was: the model's own effects (shadow map, floor reflection,
  multisampling), every frame kept in memory, then encoded with libx264 at CRF 15 (imageio
  ``quality=7``), preset medium;
* ``streamed``: :class:`sim.render.VideoRecorder` with its defaults: no shadows, reflection or
  multisampling, each frame streamed into libx264 (CRF 23, preset veryfast) as it is rendered;
* ``kept``: the new effects, the frames kept and encoded as before (splits the gain between
  the renderer's effects and the encoder; not run unless named in ``--cases``);
* ``effects`` (not run unless named): where a frame's time goes. At the episode's first frame
  it times ``--frames`` frames of the recorder (scene update, overlay, render, read back) per
  set of renderer effects; then it keeps the episode's frames (new effects) and times the
  libx264 settings on them (encoding only).

``command s`` is the wall time of the case's whole process, what a user of ``robopfnn rollout``
waits (imports, compiling the scene and the numba kernels included); ``episode s`` the part from
the episode's start to the finished file; ``ms/frame`` what a frame adds to the episode over
``none``; ``peak MB`` the process's peak resident memory. Prints a Markdown table and a JSON
line.

    MUJOCO_GL=egl python bench/bench_video.py [--robot biped] [--seed 1000004]
        [--cases none,before,streamed[,kept][,effects]] [--frames 20]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("OMP_NUM_THREADS", "1")

from hil_harness import cpu_model  # beside this script

from sim.render import VideoQuality

QUALITY = {
    "none": None,
    "before": VideoQuality(
        shadows=True, reflections=True, multisamples=None, crf=15, preset="medium"
    ),
    "streamed": VideoQuality(),
    "kept": VideoQuality(crf=15, preset="medium"),
}
CASES = (*QUALITY, "effects")
EFFECTS = {
    "the model's own (shadows, reflection, MSAA)": QUALITY["before"],
    "no shadows": VideoQuality(shadows=False, reflections=True, multisamples=None),
    "no reflection": VideoQuality(shadows=True, reflections=False, multisamples=None),
    "no MSAA": VideoQuality(shadows=True, reflections=True, multisamples=0),
    "no shadows, no reflection": VideoQuality(multisamples=None),
    "none of the three (default)": VideoQuality(),
}
ENCODERS = {
    "CRF 15, medium (before)": VideoQuality(crf=15, preset="medium"),
    "CRF 23, veryfast (default)": VideoQuality(),
    "CRF 23, superfast": VideoQuality(preset="superfast"),
    "CRF 23, ultrafast": VideoQuality(preset="ultrafast"),
}


def run_case(case: str, robot: str, seed: int, out: Path) -> dict[str, Any]:
    """One rollout with the case's recorder; times the episode and the video."""
    from robopfnn.cli._scene import resolve_scene
    from sim.render import stage_recorder
    from sim.rollout import run_episode

    task, scene, _ = resolve_scene(robot, None, None, None, seed)
    cfg = task.rollout_config()
    stage = task.stage(scene)
    policy: Any = stage.pfnn(None, "cubic")
    path = out / f"{case}.mp4"
    rec = None
    if case != "none":
        limit_s = stage.time_limit_s(cfg.settings())
        rec = stage_recorder(stage, policy, cfg.control_period_s, limit_s,
                             path if case == "streamed" else None, QUALITY[case],
                             progress=False)  # fmt: skip
    t0 = time.perf_counter()
    res = run_episode(scene, policy, cfg, stage=stage, on_frame=rec)
    if rec is not None:
        rec.save(path)
        rec.close()
    wall = time.perf_counter() - t0
    return {
        "case": case,
        "episode_s": round(wall, 2),
        "steps": res.steps,
        "frames": rec.rendered if rec is not None else 0,
        "peak_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024),
        "file_mb": round(path.stat().st_size / 1e6, 2) if rec is not None else None,
    }


def run_effects(robot: str, seed: int, frames: int, out: Path) -> dict[str, Any]:
    """Milliseconds a frame per set of renderer effects, and per encoder setting."""
    from robopfnn.cli._scene import resolve_scene
    from sim.render import open_video, stage_recorder
    from sim.rollout import run_episode

    task, scene, _ = resolve_scene(robot, None, None, None, seed)
    cfg = task.rollout_config()
    stage = task.stage(scene)
    policy: Any = stage.pfnn(None, "cubic")
    limit_s = stage.time_limit_s(cfg.settings())
    render_ms: dict[str, float] = {}
    kept = stage_recorder(stage, policy, cfg.control_period_s, limit_s, progress=False)

    def hook(model: Any, data: Any) -> None:
        if not render_ms:
            for name, quality in EFFECTS.items():
                rec = stage_recorder(stage, policy, cfg.control_period_s, limit_s,
                                     quality=quality, progress=False)  # fmt: skip
                rec.every = 1
                rec(model, data)  # opens the renderer
                t0 = time.perf_counter()
                for _ in range(frames):
                    rec(model, data)
                render_ms[name] = round(1000 * (time.perf_counter() - t0) / frames, 1)
                rec.close()
        kept(model, data)

    run_episode(scene, policy, cfg, stage=stage, on_frame=hook)
    encode: dict[str, dict[str, float]] = {}
    for name, quality in ENCODERS.items():
        path = out / "encoder.mp4"
        t0 = time.perf_counter()
        with open_video(path, kept.fps, quality) as writer:
            for f in kept.frames:
                writer.append_data(f)
        ms = 1000 * (time.perf_counter() - t0) / len(kept.frames)
        encode[name] = {"ms": round(ms, 1), "file_mb": round(path.stat().st_size / 1e6, 2)}
    kept.close()
    return {"case": "effects", "frames_timed": frames, "frames_encoded": len(kept.frames),
            "render_ms": render_ms, "encode": encode}  # fmt: skip


def _child(case: str, args: argparse.Namespace, out: Path) -> dict[str, Any]:
    cmd = [sys.executable, __file__, "--case", case, "--robot", args.robot,
           "--seed", str(args.seed), "--out", str(out), "--frames", str(args.frames)]  # fmt: skip
    t0 = time.perf_counter()
    done = subprocess.run(cmd, check=True, capture_output=True, text=True)
    row = dict(json.loads(done.stdout.strip().splitlines()[-1]))
    return {"case": case, "command_s": round(time.perf_counter() - t0, 2), **row}


def report(rows: list[dict[str, Any]], env: dict[str, Any]) -> None:
    """The Markdown tables of this one run, then a JSON line."""
    none = next((r for r in rows if r["case"] == "none"), None)
    print(f"# {json.dumps(env)}")
    for r in rows:
        if r["case"] == "effects":
            _report_effects(r)
    rows_ = [r for r in rows if r["case"] != "effects"]
    if rows_:
        _report_cases(rows_, none)
    print(json.dumps({**env, "rows": rows}))


def _report_effects(r: dict[str, Any]) -> None:
    print(f"| renderer effects ({r['frames_timed']} frames) | ms/frame |\n|---|---|")
    for name, ms in r["render_ms"].items():
        print(f"| {name} | {ms} |")
    print(f"\n| libx264 ({r['frames_encoded']} frames) | ms/frame | file MB |\n|---|---|---|")
    for name, e in r["encode"].items():
        print(f"| {name} | {e['ms']} | {e['file_mb']} |")
    print()


def _report_cases(rows: list[dict[str, Any]], none: dict[str, Any] | None) -> None:
    print("| case | command s | x no video | episode s | frames | ms/frame added | peak MB "
          "| file MB |")  # fmt: skip
    print("|---" * 8 + "|")
    for r in rows:
        ratio = f"{r['command_s'] / none['command_s']:.1f}x" if none else "-"
        per = "-"
        if none and r["frames"]:
            per = f"{1000 * (r['episode_s'] - none['episode_s']) / r['frames']:.0f}"
        size = "-" if r["file_mb"] is None else r["file_mb"]
        print(f"| {r['case']} | {r['command_s']:.1f} | {ratio} | {r['episode_s']:.1f} "
              f"| {r['frames']} | {per} | {r['peak_mb']} | {size} |")  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", default="biped")
    ap.add_argument("--seed", type=int, default=1_000_004)
    ap.add_argument("--cases", default="none,before,streamed",
                    help=f"comma-separated, of {', '.join(CASES)}")  # fmt: skip
    ap.add_argument("--case", choices=CASES, help=argparse.SUPPRESS)  # one case, in a child
    ap.add_argument("--frames", type=int, default=20, help="frames a renderer setting [20]")
    ap.add_argument("--out", type=Path, help="keep the videos here [a temporary folder]")
    args = ap.parse_args()
    if args.case == "effects":
        print(json.dumps(run_effects(args.robot, args.seed, args.frames, args.out)))
        return
    if args.case is not None:
        print(json.dumps(run_case(args.case, args.robot, args.seed, args.out)))
        return
    import mujoco

    cases = [c for c in args.cases.split(",") if c]
    if unknown := set(cases) - set(CASES):
        ap.error(f"unknown cases {sorted(unknown)}; known: {', '.join(CASES)}")
    env = {"machine": cpu_model(), "cpus": os.cpu_count(), "mujoco": mujoco.__version__,
           "python": platform.python_version(), "robot": args.robot, "seed": args.seed,
           "mujoco_gl": os.environ["MUJOCO_GL"],
           "load_avg_1min_before": round(os.getloadavg()[0], 2)}  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        out = args.out or Path(tmp)
        out.mkdir(parents=True, exist_ok=True)
        rows = [_child(c, args, out) for c in cases]
    env["load_avg_1min_after"] = round(os.getloadavg()[0], 2)
    report(rows, env)


if __name__ == "__main__":
    main()
