"""Demonstration generation: the expert solves random scenes, its successful runs become data.

For any task (:mod:`sim.task`; ``--robot`` picks it) each episode (one seed) draws the task's
scene, runs its expert in physics with small DART-style perturbations of the executed joint
targets (the recorded label stays the expert's own target, so the data shows how to recover
from being slightly off course), and, if the expert reached the goal without touching an
obstacle or falling, turns the run into PFNN rows through the task's layout
(:meth:`sim.task.Stage.rows`). With a PFNN model, an aggregation strategy
(:mod:`sim.aggregation`: handover, relabel, recover) decides who drives and what is labelled.

Episodes run in worker processes (``concurrent.futures``), or on a Ray cluster when
``backend="ray"`` and ``ray`` is installed. A failed or crashed episode is logged and recorded
in ``episodes.jsonl`` with its reason, never silently dropped; a PFNN model that cannot be
loaded stops the run before any episode. Seeds are recorded per episode; evaluation uses seeds
from :data:`EVAL_SEED_BASE` on, disjoint from training seeds below it.
"""

from __future__ import annotations

import concurrent.futures as cf
import json
import logging
import os
import time
from collections.abc import Iterator
from dataclasses import asdict
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from tqdm import tqdm

from robopfnn.dataset import Dataset
from robopfnn.errors import ConfigError, RobopfnnError
from sim.aggregation import strategy
from sim.aggregation.base import EpisodeOutcome, StrategySettings
from sim.config import EVAL_SEED_BASE, DatagenConfig
from sim.registry import task_for
from sim.task import draw_style

if TYPE_CHECKING:
    from sim.scene import Scene
    from sim.task import Task

log = logging.getLogger(__name__)

__all__ = [
    "EVAL_SEED_BASE",
    "DatagenConfig",
    "EpisodeOutcome",
    "generate",
    "merge",
    "resolve",
    "run_datagen_episode",
]


def resolve(cfg: DatagenConfig) -> DatagenConfig:
    """``cfg`` with its task's defaults filled in and checked (:meth:`sim.task.Task.resolve`)."""
    return task_for(cfg.robot).resolve(cfg)


def run_datagen_episode(seed: int, cfg: DatagenConfig) -> EpisodeOutcome:
    """One episode on the scene of ``seed``; never raises for a failed episode."""
    from sim.rollout import run_episode

    task = task_for(cfg.robot)
    cfg = task.resolve(cfg)
    strat = strategy(None if cfg.handover_model is None else cfg.aggregation)
    settings = StrategySettings.of(cfg)
    commanded = is_command_episode(cfg, seed)
    try:
        scene = task.command_scene(seed) if commanded else episode_scene(task, cfg, seed)
        styles = task.style_names(cfg)
        style = draw_style(styles, seed) if styles else None
        stage = task.stage(scene, style=style, styled=bool(styles))
        rcfg = cfg.rollout()
        expert: Any = stage.expert(rcfg.settings(), cfg.expert)
        pfnn: Any = None
        if cfg.handover_model is not None:
            pfnn = stage.pfnn(Path(cfg.handover_model))
        dynamics = None
        if cfg.randomize_dynamics:  # after the controllers: they see the nominal model
            dynamics = stage.randomize_dynamics(np.random.default_rng([seed, 2]))
        rng = np.random.default_rng([seed, 1])
        policy = strat.policy(expert, pfnn, rng, settings)
        if commanded:
            res = _command_episode(stage, policy, cfg, seed, rng)
        else:
            res = run_episode(
                scene,
                policy,
                rcfg,
                stage=stage,
                action_noise=cfg.action_noise,
                rng=rng,
                record=True,
                full_observation=getattr(cfg.features, "link_jacobian", False),
            )
    except RobopfnnError as exc:
        return EpisodeOutcome(seed, False, f"error: {exc}", {})
    outcome = strat.outcome(seed, settings, stage, res, policy)
    if cfg.scene is not None:  # the scene's own seed says nothing of this episode
        outcome.summary.update(seed=seed, course=cfg.scene)
    if style is not None:
        outcome.summary["style"] = style
    if commanded:
        outcome.summary["commands"] = True
    elif cfg.scene is None and is_user_goal_episode(cfg, seed):
        outcome.summary["user_goal"] = True
    if dynamics is not None:
        outcome.summary["dynamics"] = dynamics
    return outcome


def is_command_episode(cfg: DatagenConfig, seed: int) -> bool:
    """Whether episode ``seed`` is driven by commands (a share ``cfg.command_share`` of the
    episodes, drawn by seed)."""
    return cfg.command_share > 0 and bool(
        np.random.default_rng([seed, 3]).random() < cfg.command_share
    )


def is_user_goal_episode(cfg: DatagenConfig, seed: int) -> bool:
    """Whether episode ``seed`` runs on a user's goal (a share ``cfg.user_goal_share`` of the
    episodes, drawn by seed; :meth:`sim.task.Task.user_goal_scene`)."""
    return cfg.user_goal_share > 0 and bool(
        np.random.default_rng([seed, 5]).random() < cfg.user_goal_share
    )


def _command_episode(
    stage: Any, policy: Any, cfg: DatagenConfig, seed: int, rng: np.random.Generator
) -> Any:
    """A recorded run of ``policy`` on a random command timeline of ``seed``, as a rollout's
    result (:meth:`sim.steer.SteerRun.as_episode`)."""
    from robopfnn.command.sources import random_timeline
    from sim.steer import run_commands

    ranges = stage.command_ranges(cfg.expert)
    source = random_timeline(ranges, np.random.default_rng([seed, 4]), cfg.command_seconds,
                             stage.style.name if stage.style is not None else None)  # fmt: skip
    run = run_commands(stage, policy, source, cfg.rollout().settings(), cfg.command_seconds,
                       record=True, action_noise=cfg.action_noise, rng=rng)  # fmt: skip
    return run.as_episode(seed)


def episode_scene(task: Task[Any, Any, Any], cfg: DatagenConfig, seed: int) -> Scene:
    """The scene of episode ``seed``: the task's scene of that seed, or, with ``cfg.scene``,
    the user's course (its files in turn)."""
    if cfg.scene is None:
        if is_user_goal_episode(cfg, seed):
            return task.user_goal_scene(seed)
        return task.scene(seed, start_noise_rad=cfg.start_noise_rad)
    course = course_scenes(cfg.scene)
    return course[(seed - cfg.seed) % len(course)]


@cache
def course_scenes(path: str) -> tuple[Scene, ...]:
    """The scenes of a scene file or of a folder's ``*.toml`` files, in name order (read once
    per process).

    Raises:
        RobopfnnError: no scene file there, or one the task refuses.
    """
    from sim.scene_file import load_scene_set

    return tuple(scene for _, scene in load_scene_set(path))


def check_handover_model(cfg: DatagenConfig) -> None:
    """Load ``cfg.handover_model`` once on the first scene, so a damaged or mismatched file
    stops the run at once with its own message (not one failed episode per seed).

    Raises:
        RobopfnnError: the model cannot drive this task.
    """
    if cfg.handover_model is None:
        return
    task = task_for(cfg.robot)
    styles = task.style_names(task.resolve(cfg))
    scene = episode_scene(task, cfg, cfg.seed)
    stage = task.stage(scene, style=styles[0] if styles else None, styled=bool(styles))
    stage.pfnn(Path(cfg.handover_model))


def _safe_episode(seed: int, cfg: DatagenConfig) -> EpisodeOutcome:
    try:
        return run_datagen_episode(seed, cfg)
    except Exception as exc:  # a crash in one episode must not lose the others
        return EpisodeOutcome(seed, False, f"crashed: {type(exc).__name__}: {exc}", {})


def _process_backend(seeds: list[int], cfg: DatagenConfig) -> Iterator[EpisodeOutcome]:
    if cfg.workers == 1:
        for s in seeds:
            yield _safe_episode(s, cfg)
        return
    with cf.ProcessPoolExecutor(max_workers=cfg.workers) as pool:
        futures = {pool.submit(_safe_episode, s, cfg): s for s in seeds}
        for fut in cf.as_completed(futures):
            try:
                yield fut.result()
            except Exception as exc:  # the worker process itself died
                yield EpisodeOutcome(futures[fut], False, f"worker died: {exc!r}", {})


def _ray_backend(seeds: list[int], cfg: DatagenConfig) -> Iterator[EpisodeOutcome]:
    """Episodes as Ray tasks: on the cluster at ``RAY_ADDRESS`` when set, else on a local Ray
    instance with ``cfg.workers`` CPUs. A task whose worker dies (or that Ray cannot run) is
    a failed outcome for its seed, as with the process backend."""
    try:
        import ray
    except ImportError as exc:
        raise ConfigError(
            "backend 'ray' needs the ray package (pip install robopfnn[ray])"
        ) from exc
    if not ray.is_initialized():
        address = os.environ.get("RAY_ADDRESS")
        if address:
            ray.init(address=address, ignore_reinit_error=True)
        else:
            ray.init(num_cpus=cfg.workers, include_dashboard=False, ignore_reinit_error=True)
    # one attempt per episode: a crash is recorded, not retried into a different result
    remote = ray.remote(num_cpus=1, max_retries=0)(_safe_episode)
    refs = {remote.remote(s, cfg): s for s in seeds}
    pending = list(refs)
    while pending:
        done, pending = ray.wait(pending, num_returns=1)
        try:
            yield ray.get(done[0])
        except Exception as exc:  # the worker died or the task could not run
            yield EpisodeOutcome(refs[done[0]], False, f"worker died: {type(exc).__name__}", {})


def merge(a: Dataset, b: Dataset) -> Dataset:
    """Rows of ``a`` then ``b`` (same layouts, robot, joints and control period required)."""
    for key in ("robot", "joint_names", "control_period_s"):
        if a.meta.get(key) != b.meta.get(key):
            raise ConfigError(
                f"cannot merge datasets: {key} differs ({a.meta.get(key)!r} vs {b.meta.get(key)!r})"
            )
    if a.input_layout != b.input_layout or a.output_layout != b.output_layout:
        raise ConfigError("cannot merge datasets: feature layouts differ")
    ea = a.episode if a.episode is not None else np.full(a.n, -1, np.int64)
    eb = b.episode if b.episode is not None else np.full(b.n, -1, np.int64)
    meta = dict(a.meta)
    meta["merged_from"] = [a.meta.get("source"), b.meta.get("source")]
    meta["seeds"] = list(a.meta.get("seeds", [])) + list(b.meta.get("seeds", []))
    return Dataset(
        X=np.concatenate([a.X, b.X]),
        Y=np.concatenate([a.Y, b.Y]),
        P=np.concatenate([a.P, b.P]),
        input_layout=a.input_layout,
        output_layout=a.output_layout,
        meta=meta,
        # keep episode ids distinct: handover episodes reuse seeds of the plain ones
        episode=np.concatenate([ea, eb + (int(ea.max()) + 1 if ea.size else 0)]),
    )


def _with_mirror(ds: Dataset, cfg: DatagenConfig) -> Dataset:
    """``ds`` followed by its left-right mirror image (same episode ids, so a validation
    split keeps an episode and its mirror together)."""
    X, Y, P = task_for(cfg.robot).mirror_rows(ds.X, ds.Y, ds.P, cfg.features)
    return Dataset(
        np.concatenate([ds.X, X]),
        np.concatenate([ds.Y, Y]),
        np.concatenate([ds.P, P]),
        ds.input_layout,
        ds.output_layout,
        {**ds.meta, "mirrored": True},
        None if ds.episode is None else np.concatenate([ds.episode, ds.episode]),
    )


def _run_all(cfg: DatagenConfig, seeds: list[int], out: Path) -> list[EpisodeOutcome]:
    """Every episode, each logged to ``out/episodes.jsonl`` as it ends; sorted by seed."""
    backend = _ray_backend if cfg.backend == "ray" else _process_backend
    outcomes: list[EpisodeOutcome] = []
    with (out / "episodes.jsonl").open("w") as fh:
        for oc in tqdm(backend(seeds, cfg), total=len(seeds), desc="datagen", unit="ep"):
            outcomes.append(oc)
            fh.write(
                json.dumps({"seed": oc.seed, "ok": oc.ok, "reason": oc.reason, **oc.summary}) + "\n"
            )
            if not oc.ok:
                log.warning("episode seed %d skipped: %s", oc.seed, oc.reason)
    return sorted(outcomes, key=lambda o: o.seed)


def _dataset(cfg: DatagenConfig, outcomes: list[EpisodeOutcome]) -> Dataset:
    """The rows of the successful episodes, with what made them in ``meta``."""
    from sim.robot import actuated_joint_names, load_model

    good = [o for o in outcomes if o.ok and o.X is not None]
    input_layout, output_layout = task_for(cfg.robot).layouts(cfg.features)
    source = (
        "sim.datagen expert demonstrations"
        if cfg.handover_model is None
        else f"sim.datagen PFNN {cfg.aggregation} ({cfg.handover_model})"
    )
    return Dataset(
        X=np.concatenate([o.X for o in good if o.X is not None]),
        Y=np.concatenate([o.Y for o in good if o.Y is not None]),
        P=np.concatenate([o.P for o in good if o.P is not None]),
        input_layout=input_layout,
        output_layout=output_layout,
        meta={
            "robot": cfg.robot,
            "joint_names": list(actuated_joint_names(load_model(cfg.robot))),
            "control_period_s": cfg.control_period_s,
            "source": source,
            "seeds": [o.seed for o in good],
            "failed_seeds": [o.seed for o in outcomes if not o.ok],
            "features": asdict(cfg.features),
        },
        episode=np.concatenate(
            [np.full(len(o.X), o.seed, np.int64) for o in good if o.X is not None]
        ),
    )


def generate(
    cfg: DatagenConfig, out_dir: str | Path, append: Dataset | None = None
) -> tuple[Dataset, list[EpisodeOutcome]]:
    """Run all episodes, write ``dataset.npz``, ``episodes.jsonl`` and ``datagen_config.json``.

    ``append``: an earlier dataset whose rows are written first (data aggregation).

    Raises:
        RobopfnnError: no episode succeeded, or the PFNN model cannot drive this task.
    """
    cfg = task_for(cfg.robot).resolve(cfg)
    if cfg.scene is not None:
        robots = {sc.robot for sc in course_scenes(cfg.scene)}
        if robots != {cfg.robot}:
            raise ConfigError(f"{cfg.scene}: scenes of {', '.join(sorted(robots))}, not of the "
                              f"{cfg.robot} (--robot)")  # fmt: skip
    check_handover_model(cfg)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    seeds = list(range(cfg.seed, cfg.seed + cfg.episodes))
    t0 = time.time()
    outcomes = _run_all(cfg, seeds, out)
    n_ok = sum(o.ok for o in outcomes)
    if not n_ok:
        raise RobopfnnError(
            f"datagen: none of {len(seeds)} episodes succeeded; see {out / 'episodes.jsonl'}"
        )
    ds = _dataset(cfg, outcomes)
    if cfg.mirror:
        ds = _with_mirror(ds, cfg)
    if append is not None:
        ds = merge(append, ds)
    ds.save(out / "dataset.npz")
    cfg_json = asdict(cfg)
    cfg_json["elapsed_s"] = round(time.time() - t0, 1)
    cfg_json["succeeded"] = n_ok
    (out / "datagen_config.json").write_text(json.dumps(cfg_json, indent=1))
    log.info("datagen: %d/%d episodes kept, %d rows, %.1f s", n_ok, len(seeds), ds.n,
             time.time() - t0)  # fmt: skip
    return ds, outcomes
