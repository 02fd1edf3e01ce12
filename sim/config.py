"""The settings of the simulated jobs, declared once for their dataclasses and their flags.

Rollout, data generation, evaluation and the arm's expert take these frozen dataclasses; every
user-facing field is a :func:`robopfnn.params.param` (default, help, range, flag), which the
CLI turns into flags. This module imports neither mujoco nor mink, so ``robopfnn --help``
builds every parser cheaply; each job's module re-exports its config.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any, Literal

from robopfnn.errors import ConfigError
from robopfnn.params import check_fields, param

Mode = Literal["cubic", "linear", "constant"]
"""Runtime mode of a PFNN (:class:`robopfnn.pfnn.runtime.PFNNRuntime`)."""

Aggregation = Literal["handover", "relabel", "recover"]
"""The data-aggregation strategies that take a PFNN (:mod:`sim.aggregation`)."""

Backend = Literal["process", "ray"]
"""Where datagen episodes run."""


@dataclass(frozen=True)
class EpisodeSettings:
    """What every task's episode needs to know.

    Attributes:
        control_period_s: Control period [s].
        max_time_s: Time limit [s].
        tolerance_m: Goal tolerance that counts as reached [m].
        stop_tolerance_m: Error at which the episode ends [m].
    """

    control_period_s: float
    max_time_s: float
    tolerance_m: float
    stop_tolerance_m: float


@dataclass(frozen=True)
class RolloutConfig:
    """Episode settings.

    Attributes:
        control_period_s: Control period [s].
        max_time_s: Time limit [s].
        tolerance_m: Goal tolerance that counts as reached [m].
        stop_tolerance_m: Error at which the episode ends [m] (datagen uses a tighter value
            than ``tolerance_m`` so demonstrations converge onto the goal).
    """

    control_period_s: float = param(0.04, "control period [s]", gt=0, le=1, cli=False)
    max_time_s: float = param(10.0, "time limit [s]", gt=0, le=3600, flag="--max-time")
    tolerance_m: float = param(0.02, "goal tolerance [m]", gt=0, le=1, flag="--tolerance")
    stop_tolerance_m: float = param(0.02, "error that ends the episode [m]", gt=0, cli=False)

    def __post_init__(self) -> None:
        check_fields(self, "rollout config")

    def settings(self) -> EpisodeSettings:
        """What every task's episode needs of these settings."""
        return EpisodeSettings(
            self.control_period_s, self.max_time_s, self.tolerance_m, self.stop_tolerance_m
        )


EVAL_SEED_BASE = 1_000_000
"""Evaluation scenes use seeds from here on; training seeds must stay below it."""


@dataclass(frozen=True)
class DatagenConfig:
    """Data generation settings.

    Attributes:
        robot: Robot whose task runs (``sim.task.task_names()``).
        episodes: Number of episodes (seeds ``seed .. seed + episodes - 1``).
        seed: First episode seed.
        workers: Worker processes (1 = in-process).
        action_noise: Std of the executed-target perturbation [rad].
        start_noise_rad: Std of the start pose noise around home [rad].
        stop_tolerance_m: Error at which a demonstration ends [m].
        tolerance_m: Goal tolerance [m] (a PFNN that stalls nearer has succeeded).
        control_period_s: Control period [s].
        backend: ``"process"`` or ``"ray"``.
        features: The task's feature settings of the PFNN input (arm:
            :class:`robopfnn.controller.ArmFeatureConfig`).
        handover_model: A PFNN model file for data aggregation (``aggregation``).
        handover_steps: Inclusive range of the handover step.
        expert: The expert's tuning (arm: :class:`sim.arm.expert.ExpertConfig`).
        handover_clearance_m: If > 0, hand over earlier, at the first step (from the lower
            end of ``handover_steps``) where the robot comes closer than this to an obstacle:
            the aggregated data then concentrates on the states where the PFNN is about to
            touch, which is where it fails (0 = random step only).
        styles: Legged styles drawn per episode (:mod:`sim.legged.styles`): ``"all"`` or a
            comma list of names, each episode's drawn from its seed; the input then holds the
            style one-hot. Empty: no style input, the walker's own gait and limits.
        mix_beta: With ``aggregation`` relabel or recover, the fraction of the way from the
            PFNN's target to the expert's label that is executed (DAgger's mixture policy);
            0: the PFNN alone.
        randomize_dynamics: Draw each episode's dynamics from the task's
            :meth:`sim.task.Task.dynamics_ranges` (legged: servo P gain, floor friction, trunk
            mass; :mod:`sim.legged.dynamics`), seeded by the episode's seed.
        aggregation: How ``handover_model`` is used (:mod:`sim.aggregation`): ``"handover"``
            (the PFNN, then the expert's recovery, which is recorded), ``"relabel"`` (DAgger
            proper: the PFNN drives the whole episode and every state it visits is labelled
            with the target the expert would command from there; rows end a few steps after a
            first contact) or ``"recover"`` (relabel, and where the PFNN stalls the expert
            drives on from there, with its own fallbacks; that recovery is recorded too).
    """

    robot: str = param("arm", "robot whose task runs")
    episodes: int = param(100, "number of episodes", ge=1, le=EVAL_SEED_BASE)
    seed: int = param(0, "first episode seed", ge=0, lt=EVAL_SEED_BASE)
    workers: int = param(1, "worker processes", ge=1, le=1024)
    action_noise: float = param(0.03, "executed-target noise [rad]", ge=0, le=0.5)
    start_noise_rad: float = param(0.1, "start pose noise around home [rad]", ge=0, le=1)
    stop_tolerance_m: float | None = param(
        None, "error that ends a demonstration [m]", gt=0, cli=False
    )
    tolerance_m: float | None = param(None, "goal tolerance [m]", gt=0, cli=False)
    control_period_s: float | None = param(None, "control period [s]", gt=0, le=1, cli=False)
    backend: Backend = param("process", "where episodes run: process pool or a Ray cluster")
    features: Any = None
    handover_model: str | None = None
    handover_steps: tuple[int, int] = param((5, 150), "range of the handover step", ge=0)
    handover_clearance_m: float = param(
        0.0,
        "with --handover-model: hand over earlier, as soon as a link comes closer than this to "
        "an obstacle [m] (0 = random step only)",
        ge=0,
        le=1,
        flag="--handover-clearance",
    )
    aggregation: Aggregation = param(
        "handover",
        "with --handover-model: 'handover' records the expert's recovery after the handover "
        "step; 'relabel' (DAgger) lets the PFNN drive the whole episode and labels every state "
        "it visits with the expert's target from there; 'recover' relabels too, and where the "
        "PFNN stalls the expert drives on from there (with its own fallbacks) and that recovery "
        "is recorded",
    )
    expert: Any = None
    mirror: bool = param(False, "also write each demonstration's left-right mirror image (legged)")
    styles: str = param(
        "",
        "legged: styles drawn per episode, 'all' or a comma list (e.g. trot-normal,walk-slow); "
        "the input gets the style one-hot (default: none, no style input)",
    )

    mix_beta: float = param(
        0.0,
        "with --aggregation relabel/recover: execute the PFNN's target moved this fraction "
        "towards the expert's label (DAgger's mixture; 0 = the PFNN alone)",
        ge=0,
        lt=1,
    )
    randomize_dynamics: bool = param(
        False,
        "legged: draw each episode's servo P gain, floor friction and trunk mass (domain "
        "randomisation; the task's ranges, e.g. P gain x0.8-1.2)",
    )
    command_share: float = param(
        0.0,
        "legged: share of the episodes driven by a seeded random command timeline on an open "
        "floor (velocity and turn rate changing every 2-5 s) instead of walking to a goal",
        ge=0,
        le=1,
    )
    command_seconds: float = param(20.0, "length of a command episode [s]", gt=1, le=600)
    user_goal_share: float = param(
        0.0,
        "share of the episodes whose goal is drawn as a user gives one (uniform over the "
        "task's goal region, obstacles drawn round it: Task.user_goal_scene) instead of the "
        "task's own scene of the seed",
        ge=0,
        le=1,
    )

    scene: str | None = None
    """A scene file, or a folder of them: the episodes run on these scenes (seed ``seed + k``
    on file ``k`` modulo their number, in name order; the seeds draw the action noise and
    dynamics) instead of on the scenes of their seeds."""

    def rollout(self) -> RolloutConfig:
        """The episodes' settings (those the task filled in: :meth:`sim.task.Task.resolve`).

        Raises:
            ConfigError: the task has not resolved this config.
        """
        values = (self.control_period_s, self.tolerance_m, self.stop_tolerance_m)
        if any(v is None for v in values):
            raise ConfigError("datagen config not resolved by its task (sim.task.Task.resolve)")
        period, tolerance, stop = (float(v) for v in values)  # type: ignore[arg-type]
        return RolloutConfig(control_period_s=period, tolerance_m=tolerance, stop_tolerance_m=stop)

    def __post_init__(self) -> None:
        """The checks that need no task; the task fills its defaults and checks the rest
        (:meth:`sim.task.Task.resolve`)."""
        check_fields(self, "datagen config")
        cores = os.cpu_count() or 1
        if self.backend == "process" and self.workers > 4 * cores:
            raise ConfigError(
                f"datagen config workers={self.workers}: this machine has {cores} cores "
                f"(at most {4 * cores} worker processes; a cluster: backend 'ray')"
            )
        if self.seed + self.episodes > EVAL_SEED_BASE:
            raise ConfigError(
                f"training seeds {self.seed}..{self.seed + self.episodes - 1} must lie in "
                f"[0, {EVAL_SEED_BASE}) (seeds from {EVAL_SEED_BASE} are held out for evaluation)"
            )
        if self.mix_beta and (self.handover_model is None or self.aggregation == "handover"):
            raise ConfigError(
                "mix_beta blends the PFNN's targets with the expert's labels: it needs "
                "--handover-model with --aggregation relabel or recover"
            )
        lo, hi = self.handover_steps
        if lo > hi:
            raise ConfigError(f"handover_steps {lo},{hi}: the first must not exceed the second")
        if self.handover_model is None and (
            self.aggregation != "handover" or self.handover_clearance_m > 0
        ):
            what = (
                f"aggregation {self.aggregation!r}"
                if self.aggregation != "handover"
                else "handover_clearance_m"
            )
            raise ConfigError(
                f"{what} needs a handover_model (--handover-model: the PFNN that drives)"
            )


EvalTask = Literal["goal", "command"]


@dataclass(frozen=True)
class EvalConfig:
    """Evaluation settings (see the module docstring)."""

    robot: str = param("arm", "robot whose task is evaluated")
    episodes: int = param(100, "number of held-out scenes", ge=1, le=100_000)
    seed: int = param(
        EVAL_SEED_BASE,
        "first held-out seed (below: training seeds)",
        ge=EVAL_SEED_BASE,
        le=2**32 - 1,
    )
    max_time_s: float | None = param(
        None, "time limit per episode [s] (default: the task's)", gt=0, le=3600, flag="--max-time"
    )
    tolerance_m: float | None = param(
        None, "goal tolerance [m] (default: the task's)", gt=0, le=1, flag="--tolerance"
    )
    mode: Mode = param("cubic", "PFNN runtime mode", flag="--runtime")
    style: str | None = param(
        None, "legged style of the scenes' walk, e.g. trot-slow (default: the robot's first)"
    )
    task: EvalTask = param(
        "goal",
        "goal: walk or reach to held-out goals among obstacles; command: follow held-out random "
        "command timelines on an open floor (legged; velocity and turn-rate errors, falls)",
    )
    seconds: float = param(20.0, "with --task command: length of each timeline [s]", gt=1, le=600)

    def __post_init__(self) -> None:
        check_fields(self, "evaluation config")

    def rollout(self, task: Any) -> RolloutConfig:
        """The episode settings: those of ``task`` (a :class:`sim.task.Task`), with this
        config's time limit and tolerance."""
        given: dict[str, float] = {}
        if self.max_time_s is not None:
            given["max_time_s"] = self.max_time_s
        if self.tolerance_m is not None:
            given["tolerance_m"] = given["stop_tolerance_m"] = self.tolerance_m
        cfg: RolloutConfig = task.rollout_config(**given)
        if self.tolerance_m is None:  # evaluation ends an episode where it counts as reached
            cfg = RolloutConfig(
                cfg.control_period_s, cfg.max_time_s, cfg.tolerance_m, cfg.tolerance_m
            )
        return cfg
