"""PFNN versus expert on the same held-out scenes: success, time, error, clearance, collisions.

For any task (:mod:`sim.task`), scenes come from :meth:`sim.task.Task.scene` with seeds
``seed .. seed + episodes - 1``, ``seed >= EVAL_SEED_BASE`` (disjoint from every training seed),
starting at the home pose; ``robopfnn rollout --robot R --seed S`` replays scene S exactly (the
report prints the command for every failure). The PFNN model is loaded once before the first
scene, so a damaged file stops the evaluation with its own message. Both controllers get an
episode of at most ``max_time_s`` with tolerance ``tolerance_m``; success = reached without
obstacle contact or fall. Writes ``report.json`` (objects
``pfnn`` and ``expert``, each with ``success_rate``, aggregate figures and ``episodes``, the
per-episode results; the expert's also count its fallbacks), ``by_expert_fallback`` (the
PFNN's successes on the scenes where the expert fell back and on the others) and
``pfnn_failed_seeds`` and ``pfnn_failures`` (the failures by kind, :func:`failure_kinds`), plus
``report.md`` and ``report.png``.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from tqdm import tqdm

from robopfnn.errors import RobopfnnError
from robopfnn.models import default_model_path
from sim.config import EvalConfig
from sim.registry import task_for
from sim.rollout import run_episode

if TYPE_CHECKING:
    from sim.scene import Scene

log = logging.getLogger(__name__)

__all__ = ["EvalConfig", "evaluate", "failure_kinds", "fallback_breakdown", "markdown"]


def replay_command(
    robot: str,
    seed: int | str,
    model: Path | None,
    max_time_s: float | None,
    style: str | None = None,
) -> str:
    """The ``robopfnn rollout`` command that replays the PFNN's episode on scene ``seed`` (or
    on the scene file of that path) (``max_time_s``: the evaluation's own time limit, None for
    the task's; ``style``: the legged style, None for the default)."""
    where = f"--scene {seed}" if isinstance(seed, str) else f"--seed {seed}"
    cmd = f"robopfnn rollout --robot {robot} {where}"
    if style is not None:
        cmd += f" --style {style}"
    if max_time_s is not None:
        cmd += f" --max-time {max_time_s:g}"
    return cmd + (f" --model {model}" if model is not None else "")


def _failed(seed: int | None, max_time: float, reason: str) -> dict[str, Any]:
    return {
        "reached": False,
        "success": False,
        "time_s": max_time,
        "final_error_m": float("nan"),
        "min_error_m": float("nan"),
        "min_clearance_m": float("nan"),
        "collisions": 0,
        "floor_contacts": 0,
        "self_contacts": 0,
        "fell": False,
        "falls": 0,
        "steps": 0,
        "seed": seed,
        "error": reason,
    }


def aggregate(episodes: list[dict[str, Any]]) -> dict[str, Any]:
    """Aggregate figures of per-episode summaries."""
    ok = [e for e in episodes if e["success"]]

    def stat(key: str, rows: list[dict[str, Any]]) -> float | None:
        vals = [e[key] for e in rows if np.isfinite(e[key])]
        return round(float(np.mean(vals)), 5) if vals else None

    return {
        "success_rate": len(ok) / len(episodes),
        "reached_rate": sum(e["reached"] for e in episodes) / len(episodes),
        "n": len(episodes),
        "mean_time_to_goal_s": stat("time_s", ok),
        "median_time_to_goal_s": round(float(np.median([e["time_s"] for e in ok])), 4)
        if ok
        else None,
        "mean_final_error_m": stat("final_error_m", episodes),
        "mean_min_clearance_m": stat("min_clearance_m", episodes),
        "episodes_with_collision": sum(e["collisions"] > 0 for e in episodes),
        "episodes_with_fall": sum(bool(e.get("fell")) for e in episodes),
        "episodes": episodes,
    }


def fallback_breakdown(pfnn: list[dict[str, Any]], expert: list[dict[str, Any]]) -> dict[str, int]:
    """PFNN successes split by whether the expert needed a fallback (planner, via points) on
    the scene: where it did, its path is one that a state-feedback copy can hardly follow, so
    the two parts say where the PFNN's remaining failures come from."""
    hard = {e["seed"] for e in expert if e.get("fallbacks", 0) > 0}
    with_fb = [e for e in pfnn if e["seed"] in hard]
    without = [e for e in pfnn if e["seed"] not in hard]
    return {
        "scenes_with_fallback": len(with_fb),
        "pfnn_success_with_fallback": sum(e["success"] for e in with_fb),
        "scenes_without_fallback": len(without),
        "pfnn_success_without_fallback": sum(e["success"] for e in without),
    }


NEAR_MISS_M = 0.05
"""A failure without contact whose end effector came this close to the goal is a near miss."""


def failure_kinds(episodes: list[dict[str, Any]], near_m: float = NEAR_MISS_M) -> dict[str, int]:
    """Failed episodes by kind: ``contact`` (touched an obstacle, reached or not),
    ``fall`` (the robot fell, legged tasks; before any other kind), ``near_miss`` (no
    contact, came within ``near_m`` of the goal but not within tolerance: a stall in the
    final approach), ``far`` (no contact, never that close) and ``error`` (the
    controller could not run)."""
    kinds = {"fall": 0, "contact": 0, "near_miss": 0, "far": 0, "error": 0}
    for e in episodes:
        if e["success"]:
            continue
        if "error" in e:
            kinds["error"] += 1
        elif e.get("fell"):
            kinds["fall"] += 1
        elif e["collisions"] > 0:
            kinds["contact"] += 1
        elif e.get("min_error_m", np.inf) < near_m:
            kinds["near_miss"] += 1
        else:
            kinds["far"] += 1
    return kinds


def evaluate(
    cfg: EvalConfig,
    out_dir: str | Path,
    model_path: Path | None = None,
    scenes: Sequence[tuple[str, Scene]] | None = None,
) -> dict[str, Any]:
    """Run both controllers on the same scenes; write and return the report.

    ``scenes``: the user's own evaluation set, ``(name, scene)`` each (scene files, named by
    their paths), instead of the held-out seeds of ``cfg``.
    """
    task = task_for(cfg.robot)
    cfg = task.resolve(cfg)
    rcfg = cfg.rollout(task)
    items: list[tuple[int | str, Scene | None]] = (
        [(name, sc) for name, sc in scenes]
        if scenes is not None
        else [(seed, None) for seed in range(cfg.seed, cfg.seed + cfg.episodes)]
    )
    if not items:
        raise RobopfnnError("evaluate: no scenes to evaluate on")
    # a legged style (evaluate --style) sets the expert's gait and the route's limits
    first = scenes[0][1] if scenes else task.scene(cfg.seed)
    task.stage(first, style=cfg.style).pfnn(model_path, cfg.mode)  # a bad file stops here
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    pf: list[dict[str, Any]] = []
    ex: list[dict[str, Any]] = []
    for key, given in tqdm(items, desc="evaluate", unit="scene"):
        scene = given if given is not None else task.scene(int(key))
        _both(task, scene, key, cfg, rcfg, model_path, pf, ex)
    report = _report(cfg, rcfg, model_path, pf, ex)
    (out / "report.json").write_text(json.dumps(report, indent=1))
    (out / "report.md").write_text(markdown(report))
    plot(report, out / "report.png")
    return report


def _both(task: Any, scene: Scene, key: int | str, cfg: EvalConfig, rcfg: Any,
          model_path: Path | None, pf: list[dict[str, Any]], ex: list[dict[str, Any]]) -> None:
    """The expert's and the PFNN's episode on ``scene`` (``key``: its seed or file), appended
    to ``ex`` and ``pf``."""
    stage = task.stage(scene, style=cfg.style)
    for name, rows in (("expert", ex), ("pfnn", pf)):
        try:
            pol: Any = (
                stage.expert(rcfg.settings())
                if name == "expert"
                else stage.pfnn(model_path, cfg.mode)
            )
            row = run_episode(scene, pol, rcfg, stage=stage).summary()
            if name == "expert":
                row["fallbacks"] = int(pol.fallbacks)
        except RobopfnnError as exc:
            log.warning("%s failed on %s: %s", name, key, exc)
            row = _failed(scene.seed, rcfg.max_time_s, str(exc))
        if isinstance(key, str):
            row["scene"] = key
        rows.append(row)


def _report(cfg: EvalConfig, rcfg: Any, model_path: Path | None, pf: list[dict[str, Any]],
            ex: list[dict[str, Any]]) -> dict[str, Any]:
    report: dict[str, Any] = {
        "config": {
            **asdict(cfg),
            "max_time_s": rcfg.max_time_s,
            "tolerance_m": rcfg.tolerance_m,
            "control_period_s": rcfg.control_period_s,
        },
        "model": str(model_path or default_model_path(cfg.robot)),
        "pfnn": aggregate(pf),
        "expert": aggregate(ex),
    }
    e_rate = report["expert"]["success_rate"]
    report["pfnn_vs_expert"] = report["pfnn"]["success_rate"] / e_rate if e_rate else None
    report["by_expert_fallback"] = fallback_breakdown(pf, ex)
    failed = [e.get("scene", e["seed"]) for e in pf if not e["success"]]
    report["pfnn_failed_seeds"] = [f for f in failed if not isinstance(f, str)]
    if any("scene" in e for e in pf):
        report["scene_files"] = [e["scene"] for e in pf]
        report["pfnn_failed_scenes"] = [f for f in failed if isinstance(f, str)]
    report["replay"] = {
        str(f): replay_command(cfg.robot, f, model_path, cfg.max_time_s, cfg.style)
        for f in failed
    }
    report["pfnn_failures"] = failure_kinds(pf)
    return report


def _fmt(v: Any, scale: float = 1.0, unit: str = "") -> str:
    return "-" if v is None else f"{v * scale:.3g}{unit}"


def markdown(report: dict[str, Any]) -> str:
    """The report as a Markdown table."""
    p, e = report["pfnn"], report["expert"]
    c = report["config"]
    rows = [
        ("success rate", _fmt(p["success_rate"], 100, " %"), _fmt(e["success_rate"], 100, " %")),
        (
            "reached (any contact)",
            _fmt(p["reached_rate"], 100, " %"),
            _fmt(e["reached_rate"], 100, " %"),
        ),
        (
            "mean time to goal (successes)",
            _fmt(p["mean_time_to_goal_s"], 1, " s"),
            _fmt(e["mean_time_to_goal_s"], 1, " s"),
        ),
        (
            "mean final error",
            _fmt(p["mean_final_error_m"], 100, " cm"),
            _fmt(e["mean_final_error_m"], 100, " cm"),
        ),
        (
            "mean min clearance",
            _fmt(p["mean_min_clearance_m"], 100, " cm"),
            _fmt(e["mean_min_clearance_m"], 100, " cm"),
        ),
        (
            "episodes with obstacle contact",
            str(p["episodes_with_collision"]),
            str(e["episodes_with_collision"]),
        ),
    ]
    files = report.get("scene_files")
    which = (
        f"{len(files)} scene files" if files
        else f"{c['episodes']} held-out scenes, seeds {c['seed']}..{c['seed'] + c['episodes'] - 1}"
    )  # fmt: skip
    lines = [
        f"# {c['robot'].capitalize()} evaluation: PFNN vs expert ({which})",
        "",
        f"Success = within {c['tolerance_m'] * 100:.0f} cm of the goal within "
        f"{c['max_time_s']:.0f} s with no obstacle contact and no fall. Model: {report['model']}.",
        "",
        "| | PFNN | expert |",
        "|---|---|---|",
        *[f"| {a} | {b} | {d} |" for a, b, d in rows],
        "",
        f"PFNN success relative to the expert: {_fmt(report['pfnn_vs_expert'], 100, ' %')}",
        "",
    ]
    fb = report.get("by_expert_fallback")
    if fb:
        lines += [
            f"The expert needed its fallback (planner or via points) on "
            f"{fb['scenes_with_fallback']} scenes; the PFNN solved "
            f"{fb['pfnn_success_with_fallback']} of those and "
            f"{fb['pfnn_success_without_fallback']} of the other "
            f"{fb['scenes_without_fallback']}.",
            "",
        ]
    failed = report.get("pfnn_failed_seeds")
    if failed:
        lines += [f"PFNN failed on seeds: {', '.join(str(s) for s in failed)}.", ""]
    failed_files = report.get("pfnn_failed_scenes")
    if failed_files:
        lines += [f"PFNN failed on: {', '.join(failed_files)}.", ""]
    if failed or failed_files:
        replay = report.get("replay") or {}
        if replay:
            lines += ["Replay a failure:", "", *[f"    {c}" for c in replay.values()], ""]
    kinds = report.get("pfnn_failures")
    if kinds and (failed or failed_files):
        lines += [
            f"PFNN failures by kind: {kinds.get('fall', 0)} fell, "
            f"{kinds['contact']} touched an obstacle, "
            f"{kinds['near_miss']} stalled within {NEAR_MISS_M * 100:.0f} cm of the goal without "
            f"contact, {kinds['far']} stayed farther away, {kinds['error']} could not run.",
            "",
        ]
    return "\n".join(lines)


def plot(report: dict[str, Any], path: Path) -> None:
    """Side-by-side bars and time-to-goal histograms."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6))
    names = ["pfnn", "expert"]
    axes[0].bar(names, [report[n]["success_rate"] * 100 for n in names], color=["C0", "C1"])
    axes[0].set_ylabel("success [%]")
    axes[0].set_ylim(0, 100)
    for i, n in enumerate(names):
        t = [e["time_s"] for e in report[n]["episodes"] if e["success"]]
        axes[1].hist(t, bins=20, alpha=0.6, color=f"C{i}", label=n)
        c = [
            e["min_clearance_m"] * 100
            for e in report[n]["episodes"]
            if np.isfinite(e["min_clearance_m"])
        ]
        axes[2].hist(c, bins=20, alpha=0.6, color=f"C{i}", label=n)
    axes[1].set_xlabel("time to goal [s]")
    axes[2].set_xlabel("min clearance [cm]")
    axes[1].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
