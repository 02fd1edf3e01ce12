"""Demonstration generation: the expert solves random scenes, its successful runs become data.

Each episode (one seed) draws a scene with :func:`sim.scenes.scene_from_seed`, runs the mink
expert in physics with small DART-style perturbations of the executed joint targets (the
recorded label stays the expert's own target, so the data shows how to recover from being
slightly off course), and, if the expert reached the goal without touching an obstacle, turns
the run into PFNN rows (minus the windows in which the expert was stuck before switching to a
fallback): inputs from :class:`robopfnn.controller.ArmInputBuilder` over the
*measured* observations, outputs ``[q_target - q_measured, phase_delta]``, phase rising
linearly from 0 to 2*pi over the reach (one reach = one cycle).

Episodes run in worker processes (``concurrent.futures``), or on a Ray cluster when
``backend="ray"`` and ``ray`` is installed. A failed or crashed episode is logged and recorded
in ``episodes.jsonl`` with its reason, never silently dropped. Seeds are recorded per episode;
evaluation uses seeds from :data:`EVAL_SEED_BASE` on, disjoint from training seeds below it.
"""

from __future__ import annotations

import concurrent.futures as cf
import json
import logging
import os
import time
from collections.abc import Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from robopfnn.controller import (
    TWO_PI,
    ArmFeatureConfig,
    ArmInputBuilder,
    FutureFn,
    arm_output_layout,
)
from robopfnn.dataset import Dataset
from robopfnn.errors import ConfigError, RobopfnnError
from sim.expert import ExpertConfig, stuck_window

log = logging.getLogger(__name__)

EVAL_SEED_BASE = 1_000_000
"""Evaluation scenes use seeds from here on; training seeds must stay below it."""


@dataclass(frozen=True)
class DatagenConfig:
    """Data generation settings.

    Attributes:
        robot: Robot name (only ``"arm"`` has an expert so far).
        episodes: Number of episodes (seeds ``seed .. seed + episodes - 1``).
        seed: First episode seed.
        workers: Worker processes (1 = in-process).
        action_noise: Std of the executed-target perturbation [rad].
        start_noise_rad: Std of the start pose noise around home [rad].
        stop_tolerance_m: Error at which a demonstration ends [m].
        control_period_s: Control period [s].
        backend: ``"process"`` or ``"ray"``.
        features: Trajectory sampling of the PFNN input.
        handover_model: DAgger-style aggregation: if set, each episode starts under this PFNN
            model and hands over to the expert at a random step in ``handover_steps``; only
            the expert's part (a recovery from a state the PFNN itself reached) is recorded.
        handover_steps: Inclusive range of the handover step.
        expert: The expert's tuning (default: :class:`sim.expert.ExpertConfig`, with its soft
            clearance task).
        handover_clearance_m: If > 0, hand over earlier, at the first step (from the lower
            end of ``handover_steps``) where a link comes closer than this to an obstacle:
            the aggregated data then concentrates on the states where the PFNN is about to
            touch, which is where it fails (0 = random step only).
        aggregation: How ``handover_model`` is used: ``"handover"`` (the PFNN, then the
            expert's recovery, which is recorded) or ``"relabel"`` (DAgger proper: the PFNN
            drives the whole episode and every state it visits is labelled with the target the
            expert would command from there; rows end a few steps after a first contact) or
            ``"recover"`` (relabel, and where the PFNN stalls the expert drives on from there,
            with its own fallbacks; that recovery is recorded too, :class:`RelabelPolicy`).
    """

    robot: str = "arm"
    episodes: int = 100
    seed: int = 0
    workers: int = 1
    action_noise: float = 0.03
    start_noise_rad: float = 0.1
    stop_tolerance_m: float = 0.006
    control_period_s: float = 0.04
    backend: str = "process"
    features: ArmFeatureConfig = field(default_factory=lambda: ArmFeatureConfig(guide="field"))
    handover_model: str | None = None
    handover_steps: tuple[int, int] = (5, 150)
    handover_clearance_m: float = 0.0
    aggregation: str = "handover"
    expert: ExpertConfig = field(default_factory=ExpertConfig)

    def __post_init__(self) -> None:
        if self.robot != "arm":
            raise ConfigError(f"datagen supports robot 'arm' only, got {self.robot!r}")
        if self.episodes < 1:
            raise ConfigError(f"episodes must be >= 1, got {self.episodes}")
        if self.workers < 1:
            raise ConfigError(f"workers must be >= 1, got {self.workers}")
        if self.seed < 0 or self.seed + self.episodes > EVAL_SEED_BASE:
            raise ConfigError(
                f"training seeds {self.seed}..{self.seed + self.episodes - 1} must lie in "
                f"[0, {EVAL_SEED_BASE}) (seeds from {EVAL_SEED_BASE} are held out for evaluation)"
            )
        if not self.handover_clearance_m >= 0.0:
            raise ConfigError(f"handover_clearance_m must be >= 0, got {self.handover_clearance_m}")
        if self.aggregation not in ("handover", "relabel", "recover"):
            raise ConfigError(
                f"aggregation must be 'handover', 'relabel' or 'recover', got {self.aggregation!r}"
            )
        if self.aggregation != "handover" and self.handover_model is None:
            raise ConfigError(
                f"aggregation {self.aggregation!r} needs a handover_model (--handover-model: "
                "the PFNN that drives)"
            )
        if self.backend not in ("process", "ray"):
            raise ConfigError(f"backend must be 'process' or 'ray', got {self.backend!r}")


@dataclass
class EpisodeOutcome:
    """Result of one datagen episode (rows only when ``ok``)."""

    seed: int
    ok: bool
    reason: str
    summary: dict[str, Any]
    X: np.ndarray | None = None
    Y: np.ndarray | None = None
    P: np.ndarray | None = None


def episode_rows(
    observations: list[Any],
    targets: list[np.ndarray],
    control_period_s: float,
    n_links: int,
    features: ArmFeatureConfig,
    future_fn: FutureFn | None = None,
    goal_posture: np.ndarray | None = None,
    commanded: list[np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """PFNN rows ``(X, Y, P)`` of one demonstration (the same builder the controller runs;
    ``future_fn`` as in :class:`robopfnn.controller.ArmInputBuilder`; ``goal_posture`` the
    scene's goal witness, for features with ``goal_posture``).

    ``targets`` are the labels; ``commanded``, where it differs (relabelled PFNN runs), what
    the arm was actually commanded each step, which the next input's ``last_target`` holds.
    """
    n = len(observations[0].q)
    builder = ArmInputBuilder(n, n_links, control_period_s, features, future_fn)
    if goal_posture is not None:
        builder.set_goal_posture(goal_posture)
    T = len(observations)
    X = np.zeros((T, builder.layout.size), np.float32)
    Y = np.zeros((T, arm_output_layout(n).size), np.float32)
    sent = targets if commanded is None else commanded
    for i, (obs, tgt) in enumerate(zip(observations, targets, strict=True)):
        X[i] = builder.build(obs)
        builder.set_last_target(sent[i])
        Y[i, :n] = tgt - obs.q
        Y[i, n] = TWO_PI / T
    P = (TWO_PI * np.arange(T) / T).astype(np.float32)
    return X, Y, P


class HandoverPolicy:
    """PFNN first, then the expert from wherever the PFNN brought the arm (DAgger-style).

    The switch happens at ``switch_step``, or earlier, from ``min_step`` on, at the first
    step where a link is closer than ``clearance_m`` to an obstacle (0 disables that).
    """

    def __init__(
        self,
        controller: Any,
        expert: Any,
        switch_step: int,
        clearance_m: float = 0.0,
        min_step: int = 0,
    ) -> None:
        self.controller = controller
        self.expert = expert
        self.switch_step = switch_step
        self.clearance_m = clearance_m
        self.min_step = min_step
        self.step = 0
        self.phase_at_switch = 0.0

    def reset(self, obs: Any) -> None:
        self.controller.reset()
        self.step = 0
        self._last_target: np.ndarray | None = None
        self._prev_ee = np.asarray(obs.ee_pos, dtype=float).copy()
        self._speed = 0.0

    def act(self, obs: Any) -> np.ndarray:
        ee = np.asarray(obs.ee_pos, dtype=float)
        self._speed = float(np.linalg.norm(ee - self._prev_ee)) / self.expert.dt
        self._prev_ee = ee.copy()
        if (
            self.clearance_m > 0.0
            and self.min_step <= self.step < self.switch_step
            and float(np.min(obs.obst_dist)) < self.clearance_m
        ):
            self.switch_step = self.step
        if self.step == self.switch_step:
            self.phase_at_switch = float(self.controller.phase)
            # take over mid-motion: continue from the PFNN's command and speed, so the
            # recovery labels do not brake to a standstill first
            self.expert.reset(obs.q, self._last_target, min(self._speed, self.expert.cfg.max_speed))
        self.step += 1
        if self.step <= self.switch_step:
            self._last_target = np.asarray(self.controller.step(obs))
            return self._last_target
        return np.asarray(self.expert.step(obs.q))


class RelabelPolicy:
    """The PFNN drives; every step the expert says what it would command from there (DAgger).

    Each step the expert is restarted from the measured state and the PFNN's previous
    command (as at a handover) and takes one step: its target is the label (``labels``); the
    PFNN's target is executed (and returned, so the rollout records it). ``phases`` and
    ``phase_deltas`` are the PFNN's own phase before each step and its increment.

    The restarted expert's carrot speed is the end effector's measured speed, or, if more,
    the speed the expert's own ramp from rest reaches by this step (its acceleration bound
    times the time since the start, up to its cruise speed). Restarted at the measured speed
    alone, it would label a state where the PFNN has stalled with the first, tiny step of a
    start from rest, and so teach the stall.

    With ``recover``, a PFNN that stalls (the expert's own stuck test on the goal error: less
    than ``stuck_progress_m`` gained over ``stuck_window_s``) farther than ``min_error_m``
    from the goal (nearer, the run has already succeeded) hands over: from that step
    (``switch_step``) the expert is no longer restarted but drives on from its restart there,
    with its own stuck test and fallbacks, and its commands are the labels. A stalled PFNN
    is mostly creeping into the goal, where the expert's direct reach is the way on; where
    that is stuck too, restarting the expert every step would only ever label the stall with
    it, and the expert driving on gets to its fallback.
    """

    def __init__(
        self, controller: Any, expert: Any, recover: bool = False, min_error_m: float = 0.02
    ) -> None:
        self.controller = controller
        self.expert = expert
        self.recover = recover
        self.min_error_m = min_error_m
        self.window = stuck_window(expert.cfg, expert.dt)
        self.labels: list[np.ndarray] = []
        self.phases: list[float] = []
        self.phase_deltas: list[float] = []
        self.switch_step: int | None = None

    def reset(self, obs: Any) -> None:
        self.controller.reset()
        self.labels, self.phases, self.phase_deltas = [], [], []
        self.switch_step = None
        self._errors: list[float] = []
        self._last_target: np.ndarray | None = None
        self._prev_ee = np.asarray(obs.ee_pos, dtype=float).copy()
        self._steps = 0

    def _stalled(self) -> bool:
        e = self._errors
        if len(e) <= self.window or e[-1] <= self.min_error_m:
            return False
        return bool(e[-self.window - 1] - e[-1] < self.expert.cfg.stuck_progress_m)

    def act(self, obs: Any) -> np.ndarray:
        ee = np.asarray(obs.ee_pos, dtype=float)
        ecfg = self.expert.cfg
        speed = float(np.linalg.norm(ee - self._prev_ee)) / self.expert.dt
        ramp = self._steps * ecfg.max_accel * self.expert.dt
        self._prev_ee = ee.copy()
        self._steps += 1
        self._errors.append(float(np.linalg.norm(obs.goal_offset)))
        p0 = float(self.controller.phase)
        if self.switch_step is None and self.recover and self._stalled():
            self.switch_step = self._steps - 1
        if self.switch_step is None or self.switch_step == self._steps - 1:
            self.expert.reset(obs.q, self._last_target, min(max(speed, ramp), ecfg.max_speed))
        label = np.asarray(self.expert.step(obs.q), dtype=float)
        self.labels.append(label)
        self.phases.append(p0)
        if self.switch_step is not None:  # the expert drives; rows rephase its part
            self.phase_deltas.append(0.0)
            return label
        q_t = np.asarray(self.controller.step(obs), dtype=float)
        self.phase_deltas.append(float((self.controller.phase - p0) % TWO_PI))
        self._last_target = q_t
        return q_t


RELABEL_STEPS_AFTER_CONTACT = 5
"""Relabelled rows continue this many steps past the PFNN's first obstacle contact."""


def _complete_cycle(P: np.ndarray, Y: np.ndarray, start: int, p0: float) -> None:
    """Rows ``start..`` are the expert's, after a PFNN that stopped at phase ``p0``: their
    phase runs on linearly from ``p0`` to 2 pi (``P``, and the increment in ``Y[:, -1]``)."""
    n = len(P) - start
    P[start:] = (p0 + (TWO_PI - p0) * np.arange(n) / n).astype(np.float32)
    Y[start:, -1] = (TWO_PI - p0) / n


def _relabel_outcome(
    seed: int, cfg: DatagenConfig, scene: Any, res: Any, policy: RelabelPolicy
) -> EpisodeOutcome:
    """Rows of a relabelled PFNN run: its states, the expert's targets, the PFNN's phase.

    The PFNN's rows end a few steps after its first obstacle contact. After a recovery
    handover (``policy.switch_step``) the expert's part is kept if it came within
    ``policy.min_error_m`` of the goal without touching (after 5 steps to get clear), minus
    its own stuck windows, with the phase running on from the PFNN's to 2 pi as after a
    handover; if the expert was stuck from the takeover on, the PFNN's stalled window before
    it goes too (its direct labels are the same stuck reach).
    """
    summary = res.summary()
    T = len(res.observations)
    s = T if policy.switch_step is None else policy.switch_step
    contact = np.asarray(res.obstacle_contact, bool)
    first_contact = int(np.argmax(contact)) if contact.any() else T
    X, Y, _ = episode_rows(
        res.observations,
        policy.labels,
        cfg.control_period_s,
        len(res.observations[0].obst_dist),
        cfg.features,
        policy.expert.guide.future if cfg.features.guide == "field" else None,
        np.asarray(scene.q_goal) if cfg.features.goal_posture else None,
        commanded=res.targets,
    )
    Y[:, -1] = np.asarray(policy.phase_deltas, np.float32)
    P = np.asarray(policy.phases, np.float32)
    keep = np.zeros(T, bool)
    keep[: min(s, first_contact + 1 + RELABEL_STEPS_AFTER_CONTACT)] = True
    recovered = False
    if s < T:
        stuck = [s + i - 1 for i in policy.expert.stuck_steps if s + i - 1 < T]
        if stuck and stuck[0] <= s:
            # the expert was stuck from the takeover on: so were the labels of the stall
            keep[max(0, s - policy.window) : s] = False
        # the expert's own part must get there (the PFNN may have passed the goal before)
        came = min([*res.errors[s + 1 :], res.final_error_m]) < policy.min_error_m
        recovered = came and first_contact >= s and not contact[s + 5 :].any()
        if recovered:
            _complete_cycle(P, Y, s, float(P[s]))
            keep[s:] = True
            keep[[i for i in stuck if i >= s]] = False
    summary["relabelled_rows"] = int(keep[:s].sum())
    summary["recovery_rows"] = int(keep[s:].sum())
    summary["switch_step"] = None if s == T else s
    summary["recovered"] = recovered
    return EpisodeOutcome(seed, True, "ok", summary, X[keep], Y[keep], P[keep])


def run_datagen_episode(seed: int, cfg: DatagenConfig) -> EpisodeOutcome:
    """One expert episode on the scene of ``seed``; never raises for a failed episode."""
    from sim.rollout import RolloutConfig, expert_policy, run_episode
    from sim.scenes import SceneConfig, compile_scene, scene_from_seed

    try:
        scene = scene_from_seed(cfg.robot, seed, SceneConfig(start_noise_rad=cfg.start_noise_rad))
        model = compile_scene(scene)
        rcfg = RolloutConfig(
            control_period_s=cfg.control_period_s, stop_tolerance_m=cfg.stop_tolerance_m
        )
        policy: Any = expert_policy(scene, model, rcfg, expert=cfg.expert)
        rng = np.random.default_rng([seed, 1])
        first = 0
        if cfg.handover_model is not None:
            from sim.pfnn_policy import load_arm_controller

            first = int(rng.integers(cfg.handover_steps[0], cfg.handover_steps[1] + 1))
            ctrl = load_arm_controller(
                model,
                Path(cfg.handover_model),
                robot=cfg.robot,
                guide=policy.expert.guide,
                goal_posture=np.asarray(scene.q_goal),
            )
            if cfg.aggregation in ("relabel", "recover"):
                policy = RelabelPolicy(
                    ctrl, policy.expert, cfg.aggregation == "recover", rcfg.tolerance_m
                )
            else:
                policy = HandoverPolicy(
                    ctrl, policy.expert, first, cfg.handover_clearance_m, cfg.handover_steps[0]
                )
        res = run_episode(
            scene,
            policy,
            rcfg,
            model=model,
            action_noise=cfg.action_noise,
            rng=rng,
            record=True,
            link_jacobian=cfg.features.link_jacobian,
        )
        if isinstance(policy, HandoverPolicy):
            first = policy.switch_step
    except RobopfnnError as exc:
        return EpisodeOutcome(seed, False, f"error: {exc}", {})
    if isinstance(policy, RelabelPolicy):
        return _relabel_outcome(seed, cfg, scene, res, policy)
    if first >= len(res.observations):
        return EpisodeOutcome(seed, False, "PFNN reached the goal before the handover", {})
    summary = res.summary()
    if not res.reached:
        return EpisodeOutcome(seed, False, "goal not reached", summary)
    # with a handover, the PFNN's part may touch; the expert's recovery (after a few steps to
    # get clear) must not
    late = sum(res.obstacle_contact[first + 5 :]) if first else res.collisions
    if late:
        return EpisodeOutcome(seed, False, f"{late} obstacle contact steps", summary)
    n_links = len(res.observations[0].obst_dist)
    guide = policy.expert.guide
    X, Y, P = episode_rows(
        res.observations,
        res.targets,
        cfg.control_period_s,
        n_links,
        cfg.features,
        guide.future if cfg.features.guide == "field" else None,
        np.asarray(scene.q_goal) if cfg.features.goal_posture else None,
    )
    # drop the windows in which the expert was stuck before a fallback: there the input stays
    # put while the label changes, which no state-feedback policy can (or should) imitate
    stuck = {i - 1 + first for i in policy.expert.stuck_steps}
    keep = np.array([i not in stuck and i >= first for i in range(len(X))])
    if first:
        _complete_cycle(P, Y, first, float(policy.phase_at_switch))
    summary["rows_dropped_stuck"] = int(sum(first <= i < len(X) for i in stuck))
    summary["handover_step"] = first
    summary["fallbacks"] = int(policy.expert.fallbacks)
    return EpisodeOutcome(seed, True, "ok", summary, X[keep], Y[keep], P[keep])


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


def generate(
    cfg: DatagenConfig, out_dir: str | Path, append: Dataset | None = None
) -> tuple[Dataset, list[EpisodeOutcome]]:
    """Run all episodes, write ``dataset.npz``, ``episodes.jsonl`` and ``datagen_config.json``.

    ``append``: an earlier dataset whose rows are written first (data aggregation).

    Raises:
        RobopfnnError: no episode succeeded.
    """
    from sim.arm_features import arm_feature_spec
    from sim.robot import actuated_joint_names, load_model
    from sim.scenes import SceneConfig, compile_scene, scene_from_seed

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    seeds = list(range(cfg.seed, cfg.seed + cfg.episodes))
    backend = _ray_backend if cfg.backend == "ray" else _process_backend
    outcomes: list[EpisodeOutcome] = []
    t0 = time.time()
    with (out / "episodes.jsonl").open("w") as fh:
        for oc in tqdm(backend(seeds, cfg), total=len(seeds), desc="datagen", unit="ep"):
            outcomes.append(oc)
            fh.write(
                json.dumps({"seed": oc.seed, "ok": oc.ok, "reason": oc.reason, **oc.summary}) + "\n"
            )
            if not oc.ok:
                log.warning("episode seed %d skipped: %s", oc.seed, oc.reason)
    outcomes.sort(key=lambda o: o.seed)
    good = [o for o in outcomes if o.ok]
    if not good:
        raise RobopfnnError(
            f"datagen: none of {len(seeds)} episodes succeeded; see {out / 'episodes.jsonl'}"
        )
    model = load_model(cfg.robot)
    joints = actuated_joint_names(model)
    probe = compile_scene(
        scene_from_seed(cfg.robot, good[0].seed, SceneConfig(start_noise_rad=cfg.start_noise_rad))
    )
    n_links = arm_feature_spec(probe).n_links
    from robopfnn.controller import arm_input_layout

    ds = Dataset(
        X=np.concatenate([o.X for o in good if o.X is not None]),
        Y=np.concatenate([o.Y for o in good if o.Y is not None]),
        P=np.concatenate([o.P for o in good if o.P is not None]),
        input_layout=arm_input_layout(len(joints), n_links, cfg.features),
        output_layout=arm_output_layout(len(joints)),
        meta={
            "robot": cfg.robot,
            "joint_names": list(joints),
            "control_period_s": cfg.control_period_s,
            "source": "sim.datagen expert demonstrations",
            "seeds": [o.seed for o in good],
            "failed_seeds": [o.seed for o in outcomes if not o.ok],
            "arm_features": asdict(cfg.features),
        },
        episode=np.concatenate(
            [np.full(len(o.X), o.seed, np.int64) for o in good if o.X is not None]
        ),
    )
    if cfg.handover_model is not None:
        ds = Dataset(
            ds.X,
            ds.Y,
            ds.P,
            ds.input_layout,
            ds.output_layout,
            {**ds.meta, "source": f"sim.datagen PFNN {cfg.aggregation} ({cfg.handover_model})"},
            ds.episode,
        )
    if append is not None:
        ds = merge(append, ds)
    ds.save(out / "dataset.npz")
    cfg_json = asdict(cfg)
    cfg_json["elapsed_s"] = round(time.time() - t0, 1)
    cfg_json["succeeded"] = len(good)
    (out / "datagen_config.json").write_text(json.dumps(cfg_json, indent=1))
    log.info(
        "datagen: %d/%d episodes kept, %d rows, %.1f s",
        len(good),
        len(seeds),
        ds.n,
        time.time() - t0,
    )
    return ds, outcomes
