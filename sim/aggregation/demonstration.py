"""Plain expert demonstrations: the expert drives, its successful runs are the rows."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from sim.aggregation.base import (
    EpisodeOutcome,
    PhasedPolicy,
    RestartableExpert,
    StrategySettings,
    expert_rows,
)
from sim.task import Policy, Stage

if TYPE_CHECKING:
    from sim.rollout import EpisodeResult


class Demonstration:
    """The expert alone (no PFNN)."""

    needs_pfnn = False

    def policy(
        self,
        expert: RestartableExpert,
        pfnn: PhasedPolicy | None,
        rng: np.random.Generator,
        cfg: StrategySettings,
    ) -> Policy[Any]:
        return expert

    def outcome(
        self,
        seed: int,
        cfg: StrategySettings,
        stage: Stage[Any, Any, Any],
        res: EpisodeResult,
        policy: Any,
    ) -> EpisodeOutcome:
        return expert_rows(seed, cfg, stage, res, policy)
