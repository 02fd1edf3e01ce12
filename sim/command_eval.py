"""PFNN versus expert on held-out command timelines: how well each follows what it is asked.

For a task that takes commands (:attr:`sim.task.Task.takes_commands`), episode ``k`` walks the
open floor of :meth:`sim.task.Task.command_scene` (seed ``seed + k``) for ``seconds`` [s] on the
random timeline of that seed (:func:`robopfnn.command.sources.random_timeline`, over the stage's
:meth:`command_ranges`), once with each controller. Per episode (:func:`sim.steer.run_summary`)
the mean velocity error on the floor and the mean turn-rate error over the judged steps (whole
gait-cycle windows, 1 s after each change left out), a fall and its time, obstacle contacts.
``report.json`` holds, per controller (``pfnn``, ``expert``), ``velocity_error_median_mps``,
``yaw_rate_error_median_radps`` (medians over the episodes), ``fall_rate``, ``contact_rate``
and ``episodes``; ``ratios`` the PFNN's medians over the expert's. Also ``report.md`` and
``report.png`` (each episode's errors, both controllers).

``robopfnn play --robot R --seed S --seconds T`` replays an episode's timeline (seed ``S``
here is the timeline's and the floor's).
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from robopfnn.command.sources import random_timeline
from robopfnn.errors import ConfigError
from robopfnn.models import default_model_path
from sim.config import EvalConfig
from sim.registry import task_for
from sim.steer import run_commands, run_summary

log = logging.getLogger(__name__)


def command_episode(
    cfg: EvalConfig, seed: int, controller: str, model: Path | None
) -> dict[str, Any]:
    """One controller (``"pfnn"`` or ``"expert"``) on the timeline and floor of ``seed``."""
    task = task_for(cfg.robot)
    stage: Any = task.stage(task.command_scene(seed), style=cfg.style)
    settings = cfg.rollout(task).settings()
    policy = stage.expert(settings) if controller == "expert" else stage.pfnn(model, cfg.mode)
    style = stage.style.name if stage.style is not None else None
    source = random_timeline(
        stage.command_ranges(), np.random.default_rng(seed), cfg.seconds, style
    )
    run = run_commands(stage, policy, source, settings, cfg.seconds)
    return {"seed": seed, **run_summary(run, stage.period_s())}


def _median(values: list[float | None]) -> float | None:
    vals = [v for v in values if v is not None]
    return float(np.median(vals)) if vals else None


def aggregate(episodes: list[dict[str, Any]]) -> dict[str, Any]:
    """The medians and rates of a controller's episodes."""
    n = max(1, len(episodes))
    return {
        "velocity_error_median_mps": _median([e["velocity_error_mps"] for e in episodes]),
        "yaw_rate_error_median_radps": _median([e["yaw_rate_error_radps"] for e in episodes]),
        "fall_rate": sum(e["fell"] for e in episodes) / n,
        "contact_rate": sum(e["contact_steps"] > 0 for e in episodes) / n,
        "episodes": episodes,
    }


def evaluate_commands(cfg: EvalConfig, out_dir: Path, model: Path | None = None) -> dict[str, Any]:
    """Run both controllers on ``cfg.episodes`` held-out timelines; write and return the
    report (see the module docstring).

    Raises:
        ConfigError: the task takes no commands.
    """
    task = task_for(cfg.robot)
    if not task.takes_commands:
        raise ConfigError(f"the {cfg.robot}'s {task.name} task takes no velocity commands")
    task.stage(task.command_scene(cfg.seed), style=cfg.style).pfnn(model, cfg.mode)  # loads
    seeds = range(cfg.seed, cfg.seed + cfg.episodes)
    runs: dict[str, list[dict[str, Any]]] = {"pfnn": [], "expert": []}
    for seed in tqdm(seeds, desc="evaluate commands", unit="ep", leave=False):
        for who in runs:
            runs[who].append(command_episode(cfg, seed, who, model))
    report: dict[str, Any] = {
        "robot": cfg.robot,
        "task": "command",
        "seconds": cfg.seconds,
        "seeds": [cfg.seed, cfg.seed + cfg.episodes - 1],
        "model": str(model or default_model_path(cfg.robot)),
        "style": cfg.style,
        **{who: aggregate(eps) for who, eps in runs.items()},
    }
    report["ratios"] = _ratios(report)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "report.json").write_text(json.dumps(report, indent=1))
    (out_dir / "report.md").write_text(markdown(report))
    plot(report, out_dir / "report.png")
    return report


def _ratios(report: dict[str, Any]) -> dict[str, float | None]:
    out: dict[str, float | None] = {}
    for key in ("velocity_error_median_mps", "yaw_rate_error_median_radps"):
        p, e = report["pfnn"][key], report["expert"][key]
        out[key] = None if p is None or not e else p / e
    return out


def markdown(report: dict[str, Any]) -> str:
    """The report as a Markdown table."""
    lines = [
        f"# {report['robot']}: following {len(report['pfnn']['episodes'])} held-out command "
        f"timelines of {report['seconds']:g} s (seeds {report['seeds'][0]}..{report['seeds'][1]})",
        "",
        "| controller | velocity error median [m/s] | turn-rate error median [rad/s] "
        "| falls | obstacle contact |",
        "|---|---|---|---|---|",
    ]
    for who in ("pfnn", "expert"):
        r = report[who]
        v, w = r["velocity_error_median_mps"], r["yaw_rate_error_median_radps"]
        lines.append(
            f"| {who} | {'-' if v is None else f'{v:.4f}'} | {'-' if w is None else f'{w:.4f}'} "
            f"| {r['fall_rate'] * 100:.0f} % | {r['contact_rate'] * 100:.0f} % |"
        )
    fell = [e["seed"] for e in report["pfnn"]["episodes"] if e["fell"]]
    if fell:
        lines += ["", "PFNN falls (replay: `robopfnn play --robot R --headless --seed S "
                  f"--seconds {report['seconds']:g}`): " + ", ".join(map(str, fell))]  # fmt: skip
    return "\n".join(lines) + "\n"


def plot(report: dict[str, Any], path: Path) -> Path:
    """Each episode's velocity and turn-rate errors, PFNN beside expert (falls marked)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    for ax, key, unit in zip(
        axes, ("velocity_error_mps", "yaw_rate_error_radps"), ("m/s", "rad/s"), strict=True
    ):
        for who, colour in (("expert", "tab:gray"), ("pfnn", "tab:blue")):
            eps = report[who]["episodes"]
            x = [e["seed"] for e in eps]
            y = [np.nan if e[key] is None else e[key] for e in eps]
            ax.plot(x, y, "o", ms=4, color=colour, label=who)
            falls = [(e["seed"], 0.0) for e in eps if e["fell"]]
            if falls:
                ax.plot(*zip(*falls, strict=True), "x", color="tab:red", ms=7,
                        label=f"{who} fell")  # fmt: skip
        ax.set_xlabel("timeline seed")
        ax.set_ylabel(f"mean error [{unit}]")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(f"{report['robot']}: command following on held-out timelines")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
