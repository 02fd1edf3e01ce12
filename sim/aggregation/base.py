"""What the aggregation strategies share: the protocols they drive, the outcome they return,
and the expert-demonstration rows that plain and handover episodes both make."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from robopfnn.geometry import TWO_PI
from sim.task import Policy, Stage

if TYPE_CHECKING:
    from sim.datagen import DatagenConfig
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


class Strategy(Protocol):
    """Makes an episode's policy and turns its record into rows."""

    needs_pfnn: bool

    def policy(
        self,
        expert: RestartableExpert,
        pfnn: PhasedPolicy | None,
        rng: np.random.Generator,
        cfg: DatagenConfig,
    ) -> Policy[Any]: ...

    def outcome(
        self, seed: int, cfg: DatagenConfig, stage: Stage[Any], res: EpisodeResult, policy: Any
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
    cfg: DatagenConfig,
    stage: Stage[Any],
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
        cfg.rollout().control_period_s,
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
