"""Handover (DAgger-style): the PFNN drives first, the expert takes over and its recovery from
the state the PFNN reached is recorded."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from sim.aggregation.base import (
    EpisodeOutcome,
    PhasedPolicy,
    RestartableExpert,
    StrategySettings,
    Tracked,
    expert_rows,
)
from sim.task import Stage

if TYPE_CHECKING:
    from sim.rollout import EpisodeResult


class HandoverPolicy:
    """PFNN first, then the expert from wherever the PFNN brought the robot.

    The switch happens at ``switch_step``, or earlier, from ``min_step`` on, at the first
    step where the robot is closer than ``clearance_m`` to an obstacle (0 disables that).
    """

    def __init__(
        self,
        controller: PhasedPolicy,
        expert: RestartableExpert,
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

    def reset(self, obs: Tracked) -> None:
        self.controller.reset(obs)
        self.step = 0
        self._last_target: np.ndarray | None = None
        self._prev = np.asarray(obs.point, dtype=float).copy()
        self._speed = 0.0

    def act(self, obs: Tracked) -> np.ndarray:
        p = np.asarray(obs.point, dtype=float)
        self._speed = float(np.linalg.norm(p - self._prev)) / self.expert.dt
        self._prev = p.copy()
        if (
            self.clearance_m > 0.0
            and self.min_step <= self.step < self.switch_step
            and obs.clearance_m < self.clearance_m
        ):
            self.switch_step = self.step
        if self.step == self.switch_step:
            self.phase_at_switch = float(self.controller.phase)
            # take over mid-motion: continue from the PFNN's command and speed, so the
            # recovery labels do not brake to a standstill first
            self.expert.restart(
                obs,
                self._last_target,
                min(self._speed, self.expert.limits.max_speed),
                self.phase_at_switch,
            )
        self.step += 1
        if self.step <= self.switch_step:
            self._last_target = np.asarray(self.controller.act(obs))
            return self._last_target
        return np.asarray(self.expert.act(obs))


class Handover:
    """The handover strategy: the switch step drawn from ``cfg.handover_steps``."""

    needs_pfnn = True

    def policy(
        self,
        expert: RestartableExpert,
        pfnn: PhasedPolicy | None,
        rng: np.random.Generator,
        cfg: StrategySettings,
    ) -> HandoverPolicy:
        assert pfnn is not None
        lo, hi = cfg.handover_steps
        first = int(rng.integers(lo, hi + 1))
        return HandoverPolicy(pfnn, expert, first, cfg.handover_clearance_m, lo)

    def outcome(
        self,
        seed: int,
        cfg: StrategySettings,
        stage: Stage[Any, Any, Any],
        res: EpisodeResult,
        policy: Any,
    ) -> EpisodeOutcome:
        hp: HandoverPolicy = policy
        return expert_rows(seed, cfg, stage, res, hp.expert, hp.switch_step, hp.phase_at_switch)
