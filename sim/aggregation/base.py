"""What the aggregation strategies share: the protocols they drive, the outcome they return,
and the expert-demonstration rows that plain and handover episodes both make."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from robopfnn.geometry import TWO_PI
from sim.task import Policy, Stage

if TYPE_CHECKING:
    from sim.config import DatagenConfig
    from sim.rollout import EpisodeResult


class Tracked(Protocol):
    """What a strategy reads of an observation: the point that must reach the goal (the
    arm's end effector, a legged robot's base) [m], its distance to the goal [m] and the
    smallest robot-obstacle distance [m]."""

    @property
    def point(self) -> np.ndarray: ...

    @property
    def goal_error_m(self) -> float: ...

    @property
    def clearance_m(self) -> float: ...


class ExpertLimits(Protocol):
    """The expert's motion limits a takeover continues from."""

    @property
    def max_speed(self) -> float: ...

    @property
    def max_accel(self) -> float: ...

    @property
    def stuck_progress_m(self) -> float: ...


class RestartableExpert(Policy[Any], Protocol):
    """A task's expert as the strategies drive it: restartable mid-episode from another
    controller's last command and speed, with its stuck windows and fallbacks counted."""

    dt: float
    limits: ExpertLimits

    def restart(
        self,
        obs: Any,
        last_target: np.ndarray | None,
        speed: float,
        phase: float | None = None,
    ) -> None:
        """Continue from ``obs`` where another controller last commanded ``last_target`` at
        ``speed`` [m/s]; ``phase`` [rad]: that controller's phase, for experts with a clock."""
        ...

    @property
    def stuck_steps(self) -> list[int]: ...

    @property
    def stuck_window(self) -> int: ...

    @property
    def fallbacks(self) -> int: ...


class PhasedPolicy(Policy[Any], Protocol):
    """A PFNN policy: its phase [rad] advances as it acts."""

    @property
    def phase(self) -> float: ...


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


@dataclass(frozen=True)
class StrategySettings:
    """What the strategies read of data generation's settings (:meth:`of`), and nothing else.

    Attributes:
        control_period_s: Control period [s].
        tolerance_m: Goal tolerance [m] (a PFNN that stalls nearer has succeeded).
        features: The task's feature settings of the PFNN input.
        handover_steps: Inclusive range of the handover step.
        handover_clearance_m: Hand over at the first step nearer an obstacle than this [m]
            (0: at the random step only).
        mix_beta: Fraction of the way from the PFNN's target to the expert's label that is
            executed while relabelling.
    """

    control_period_s: float
    tolerance_m: float
    features: Any
    handover_steps: tuple[int, int] = (5, 150)
    handover_clearance_m: float = 0.0
    mix_beta: float = 0.0

    @classmethod
    def of(cls, cfg: DatagenConfig) -> StrategySettings:
        """The strategies' part of ``cfg`` (resolved by its task)."""
        episode = cfg.rollout()
        return cls(
            episode.control_period_s,
            episode.tolerance_m,
            cfg.features,
            cfg.handover_steps,
            cfg.handover_clearance_m,
            cfg.mix_beta,
        )


class Strategy(Protocol):
    """Makes an episode's policy and turns its record into rows."""

    needs_pfnn: bool

    def policy(
        self,
        expert: RestartableExpert,
        pfnn: PhasedPolicy | None,
        rng: np.random.Generator,
        cfg: StrategySettings,
    ) -> Policy[Any]: ...

    def outcome(
        self,
        seed: int,
        cfg: StrategySettings,
        stage: Stage[Any, Any, Any],
        res: EpisodeResult,
        policy: Any,
    ) -> EpisodeOutcome: ...


def complete_cycle(P: np.ndarray, dP: np.ndarray, start: int, p0: float) -> None:
    """Rows ``start..`` are the expert's, after a PFNN that stopped at phase ``p0``: their
    phase runs on linearly from ``p0`` to 2 pi (``P``, and the increment ``dP``: the output
    rows' ``phase_delta`` column, a view)."""
    n = len(P) - start
    P[start:] = (p0 + (TWO_PI - p0) * np.arange(n) / n).astype(np.float32)
    dP[start:] = (TWO_PI - p0) / n


def expert_rows(
    seed: int,
    cfg: StrategySettings,
    stage: Stage[Any, Any, Any],
    res: EpisodeResult,
    expert: RestartableExpert,
    first: int = 0,
    phase_at_switch: float = 0.0,
) -> EpisodeOutcome:
    """Rows of the expert's part of an episode (from step ``first``, after a PFNN that
    stopped at phase ``phase_at_switch``), if it reached the goal without touching (after 5
    steps to get clear of a PFNN's contact), minus the windows where the expert was stuck
    before a fallback: there the input stays put while the label changes, which no
    state-feedback policy can (or should) imitate."""
    if first >= len(res.observations):
        return EpisodeOutcome(seed, False, "PFNN reached the goal before the handover", {})
    summary = res.summary()
    if not res.reached or res.falls:
        return EpisodeOutcome(seed, False, "goal not reached" if not res.falls else "fell", summary)
    late = sum(res.obstacle_contact[first + 5 :]) if first else res.collisions
    if late:
        return EpisodeOutcome(seed, False, f"{late} obstacle contact steps", summary)
    X, Y, P = stage.rows(
        res.observations,
        res.targets,
        cfg.control_period_s,
        cfg.features,
        phases=getattr(expert, "phases", None),
    )
    stuck = {i - 1 + first for i in expert.stuck_steps}
    keep = np.array([i not in stuck and i >= first for i in range(len(X))])
    if first:
        complete_cycle(P, Y[:, stage.task.layouts(cfg.features)[1].slice("phase_delta")], first,
                       phase_at_switch)  # fmt: skip
    summary["rows_dropped_stuck"] = int(sum(first <= i < len(X) for i in stuck))
    summary["handover_step"] = first
    summary["fallbacks"] = int(expert.fallbacks)
    return EpisodeOutcome(seed, True, "ok", summary, X[keep], Y[keep], P[keep])
