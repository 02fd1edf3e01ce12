"""Relabel (DAgger proper): the PFNN drives the whole episode and every state it visits is
labelled with the target the expert would command from there."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from robopfnn.errors import ConfigError
from robopfnn.geometry import TWO_PI
from sim.aggregation.base import (
    EpisodeOutcome,
    PhasedPolicy,
    RestartableExpert,
    StrategySettings,
    Tracked,
    complete_cycle,
)
from sim.task import Stage

if TYPE_CHECKING:
    from sim.rollout import EpisodeResult

STEPS_AFTER_CONTACT = 5
"""Relabelled rows continue this many steps past the PFNN's first obstacle contact."""


class RelabelPolicy:
    """The PFNN drives; every step the expert says what it would command from there.

    Each step the expert is restarted from the measured state and the PFNN's previous
    command (as at a handover) and takes one step: its target is the label (``labels``); the
    PFNN's target is executed (and returned, so the rollout records it). ``phases`` and
    ``phase_deltas`` are the PFNN's own phase before each step and its increment.

    The restarted expert's speed is the tracked point's measured speed, or, if more, the
    speed the expert's own ramp from rest reaches by this step (its acceleration bound times
    the time since the start, up to its cruise speed). Restarted at the measured speed alone,
    it would label a state where the PFNN has stalled with the first, tiny step of a start
    from rest, and so teach the stall.

    With ``beta`` > 0 the executed target is the PFNN's moved that fraction of the way to the
    label (DAgger's mixture of the learner and the expert, Ross et al. 2011, as a blend of
    targets: a per-step switch between two gait controllers jolts the servos). A young PFNN
    that falls within a second or two (a slow walk's three-legged sway) yields a second or
    two of rows an episode; the blend keeps it walking where it drifts, and its states stay
    near the ones it visits alone as ``beta`` falls over the rounds.

    With ``recover``, a PFNN that stalls (the expert's own stuck test on the goal error: less
    than ``stuck_progress_m`` gained over its stuck window) farther than ``min_error_m`` from
    the goal (nearer, the run has already succeeded) hands over: from that step
    (``switch_step``) the expert is no longer restarted but drives on from its restart there,
    with its own stuck test and fallbacks, and its commands are the labels. A stalled PFNN
    is mostly creeping into the goal, where the expert's direct way is the way on; where
    that is stuck too, restarting the expert every step would only ever label the stall with
    it, and the expert driving on gets to its fallback.
    """

    def __init__(
        self,
        controller: PhasedPolicy,
        expert: RestartableExpert,
        recover: bool = False,
        min_error_m: float = 0.02,
        beta: float = 0.0,
    ) -> None:
        if not 0.0 <= beta < 1.0:
            raise ConfigError(f"mixture beta must be in [0, 1), got {beta}")
        self.controller = controller
        self.expert = expert
        self.recover = recover
        self.beta = float(beta)
        self.min_error_m = min_error_m
        self.window = expert.stuck_window
        self.labels: list[np.ndarray] = []
        self.phases: list[float] = []
        self.phase_deltas: list[float] = []
        self.switch_step: int | None = None

    def reset(self, obs: Tracked) -> None:
        self.controller.reset(obs)
        self.labels, self.phases, self.phase_deltas = [], [], []
        self.switch_step = None
        self._errors: list[float] = []
        self._last_target: np.ndarray | None = None
        self._prev = np.asarray(obs.point, dtype=float).copy()
        self._steps = 0

    def _stalled(self) -> bool:
        e = self._errors
        if len(e) <= self.window or e[-1] <= self.min_error_m:
            return False
        return bool(e[-self.window - 1] - e[-1] < self.expert.limits.stuck_progress_m)

    def act(self, obs: Tracked) -> np.ndarray:
        p = np.asarray(obs.point, dtype=float)
        lim, dt = self.expert.limits, self.expert.dt
        speed = float(np.linalg.norm(p - self._prev)) / dt
        ramp = self._steps * lim.max_accel * dt
        self._prev = p.copy()
        self._steps += 1
        self._errors.append(float(obs.goal_error_m))
        p0 = float(self.controller.phase)
        if self.switch_step is None and self.recover and self._stalled():
            self.switch_step = self._steps - 1
        if self.switch_step is None or self.switch_step == self._steps - 1:
            self.expert.restart(
                obs, self._last_target, min(max(speed, ramp), lim.max_speed), p0
            )
        label = np.asarray(self.expert.act(obs), dtype=float)
        self.labels.append(label)
        self.phases.append(p0)
        if self.switch_step is not None:  # the expert drives; rows rephase its part
            self.phase_deltas.append(0.0)
            return label
        q_t = np.asarray(self.controller.act(obs), dtype=float)
        self.phase_deltas.append(float((self.controller.phase - p0) % TWO_PI))
        if self.beta:
            q_t = q_t + self.beta * (label - q_t)
        self._last_target = q_t
        return q_t


def relabel_outcome(
    seed: int,
    cfg: StrategySettings,
    stage: Stage[Any, Any, Any],
    res: EpisodeResult,
    policy: RelabelPolicy,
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
    X, Y, _ = stage.rows(
        res.observations,
        policy.labels,
        cfg.control_period_s,
        cfg.features,
        res.targets,
        policy.phases,
    )
    dp = stage.task.layouts(cfg.features)[1].slice("phase_delta")
    Y[:, dp] = np.asarray(policy.phase_deltas, np.float32)[:, None]
    P = np.asarray(policy.phases, np.float32)
    keep = np.zeros(T, bool)
    keep[: min(s, first_contact + 1 + STEPS_AFTER_CONTACT)] = True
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
            complete_cycle(P, Y[:, dp], s, float(P[s]))
            keep[s:] = True
            keep[[i for i in stuck if i >= s]] = False
    summary["relabelled_rows"] = int(keep[:s].sum())
    summary["recovery_rows"] = int(keep[s:].sum())
    summary["switch_step"] = None if s == T else s
    summary["recovered"] = recovered
    return EpisodeOutcome(seed, True, "ok", summary, X[keep], Y[keep], P[keep])


class Relabel:
    """The relabel strategy."""

    needs_pfnn = True
    recover = False

    def policy(
        self,
        expert: RestartableExpert,
        pfnn: PhasedPolicy | None,
        rng: np.random.Generator,
        cfg: StrategySettings,
    ) -> RelabelPolicy:
        assert pfnn is not None
        return RelabelPolicy(pfnn, expert, self.recover, cfg.tolerance_m, cfg.mix_beta)

    def outcome(
        self,
        seed: int,
        cfg: StrategySettings,
        stage: Stage[Any, Any, Any],
        res: EpisodeResult,
        policy: Any,
    ) -> EpisodeOutcome:
        return relabel_outcome(seed, cfg, stage, res, policy)
