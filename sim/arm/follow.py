"""The arm following a goal that moves: the loop ``play`` runs for the arm.

Each control step the policy acts, physics steps, the frame hook runs (rendering, the viewer's
sync), and then the goal source is polled at the step's time: when its goal lies more than
``min_move_m`` from the stage's and ``min_interval_s`` has passed since the last move, the
stage moves its goal (:meth:`sim.arm.task.ArmStage.move_goal`: checked, a witness posture,
a new guide, its policies retargeted) before the observation is built, so the next action
already heads for it. A goal the stage refuses is logged and recorded, the goal in force
stays, and the same point is not tried again. A move costs 40-90 ms (median 55 ms, most of
it the guide's rebuild; 2 cores shared with a training job), one or two 40 ms control periods:
the thresholds keep a goal dragged in the viewer from rebuilding it every step.

The run is judged per goal segment (from one move to the next): whether and when the end
effector came within the task's tolerance of that segment's goal, the closest it came, the
smallest clearance and the steps with contacts. Before the source's first word, and with a
source that repeats the goal in force, the run is that of :func:`sim.rollout.run_episode`
step for step (it only runs on after the goal is reached).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np

from robopfnn.command.goals import HOLD_S, GoalSource, GoalTimeline
from robopfnn.errors import ConfigError
from sim.arm.scenes import draw_scene_goal
from sim.arm.task import ArmStage
from sim.config import EpisodeSettings
from sim.env import Env, EnvConfig
from sim.task import Policy, Verdict

log = logging.getLogger(__name__)

StepHook = Callable[[mujoco.MjModel, mujoco.MjData], None]


@dataclass(frozen=True)
class FollowConfig:
    """When a polled goal moves the stage's goal.

    Attributes:
        min_move_m: A goal no farther than this from the goal in force leaves it there [m].
        min_interval_s: Shortest time between two moves [s].
    """

    min_move_m: float = 0.01
    min_interval_s: float = 0.2

    def __post_init__(self) -> None:
        if self.min_move_m < 0 or self.min_interval_s < 0:
            raise ConfigError("follow thresholds min_move_m and min_interval_s must be >= 0")


@dataclass
class GoalSegment:
    """The run while one goal was in force.

    Attributes:
        goal: The goal [m], world frame.
        start_s: When it came into force [s].
        end_s: The time of its last step [s].
        reached_s: When the end effector first came within the tolerance, after ``start_s``
            [s]; None: it did not.
        min_error_m, final_error_m: Closest and last distance to the goal [m].
        min_clearance_m: Smallest robot-obstacle distance [m] (capped at the feature range).
        obstacle_contact_steps, floor_contact_steps, self_contact_steps: Steps with contacts.
        steps: Control steps.
    """

    goal: tuple[float, float, float]
    start_s: float
    end_s: float = 0.0
    reached_s: float | None = None
    min_error_m: float = math.inf
    final_error_m: float = math.inf
    min_clearance_m: float = math.inf
    obstacle_contact_steps: int = 0
    floor_contact_steps: int = 0
    self_contact_steps: int = 0
    steps: int = 0

    def add(self, t_s: float, v: Verdict, tolerance_m: float) -> None:
        """Count one step's verdict at ``t_s`` [s]."""
        self.end_s = t_s
        self.steps += 1
        self.final_error_m = v.error_m
        self.min_error_m = min(self.min_error_m, v.error_m)
        self.min_clearance_m = min(self.min_clearance_m, v.clearance_m)
        self.obstacle_contact_steps += v.obstacle_contact
        self.floor_contact_steps += v.floor_contact
        self.self_contact_steps += v.self_contact
        if self.reached_s is None and v.error_m < tolerance_m:
            self.reached_s = t_s - self.start_s

    def summary(self) -> dict[str, Any]:
        """JSON-able figures (lengths [m] rounded to 0.01 mm, times to 0.1 ms)."""
        return {
            "goal": [round(v, 5) for v in self.goal],
            "start_s": round(self.start_s, 4),
            "end_s": round(self.end_s, 4),
            "reached": self.reached_s is not None,
            "reached_s": None if self.reached_s is None else round(self.reached_s, 4),
            "min_error_m": round(self.min_error_m, 5),
            "final_error_m": round(self.final_error_m, 5),
            "min_clearance_m": round(self.min_clearance_m, 5),
            "obstacle_contact_steps": self.obstacle_contact_steps,
            "floor_contact_steps": self.floor_contact_steps,
            "self_contact_steps": self.self_contact_steps,
            "steps": self.steps,
        }


@dataclass
class FollowRun:
    """One run under a moving goal; the arrays have one row per control step (after it).

    Attributes:
        dt: Control period [s].
        tolerance_m: What counts as reached [m].
        segments: One per goal in force, in order.
        refused: ``(t_s, goal, reason)`` of each goal the stage refused.
        t: Times [s] ``(T,)``.
        ee: End-effector positions ``(T, 3)`` [m], world frame.
        goal: The goal in force ``(T, 3)`` [m].
        targets: The policy's joint targets ``(T, n)`` [rad] (the action before each step).
    """

    dt: float
    tolerance_m: float
    segments: list[GoalSegment] = field(default_factory=list)
    refused: list[tuple[float, tuple[float, float, float], str]] = field(default_factory=list)
    t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    ee: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    goal: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    targets: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))

    def summary(self) -> dict[str, Any]:
        """The JSON of the run: per segment, and the totals."""
        segs = self.segments
        return {
            "seconds": float(self.t[-1]) if len(self.t) else 0.0,
            "steps": len(self.t),
            "tolerance_m": self.tolerance_m,
            "goals": len(segs),
            "goals_reached": sum(s.reached_s is not None for s in segs),
            "obstacle_contact_steps": sum(s.obstacle_contact_steps for s in segs),
            "segments": [s.summary() for s in segs],
            "refused": [
                {"t": round(t, 4), "goal": list(g), "why": why} for t, g, why in self.refused
            ],
        }

    def trace(self, every_s: float = 0.1) -> dict[str, list[float]]:
        """The end effector and the goal every ``every_s`` [s], for the JSON."""
        k = max(1, round(every_s / self.dt))
        sel = slice(0, len(self.t), k)

        def r(a: np.ndarray) -> list[float]:
            return [round(float(v), 4) for v in a]

        out = {"t": r(self.t[sel])}
        for i, axis in enumerate("xyz"):
            out[f"ee_{axis}"] = r(self.ee[sel, i])
            out[f"goal_{axis}"] = r(self.goal[sel, i])
        return out


class _Mover:
    """Applies the polled goals to the stage under :class:`FollowConfig`'s thresholds."""

    def __init__(self, stage: ArmStage, run: FollowRun, cfg: FollowConfig) -> None:
        self.stage, self.run, self.cfg = stage, run, cfg
        self.last_move_s = -math.inf
        self.refused: np.ndarray | None = None

    def poll(self, source: GoalSource, t_s: float, data: mujoco.MjData) -> None:
        goal = source.poll(t_s)
        if goal is None or self._near(goal, self.stage.goal):
            return
        if t_s - self.last_move_s < self.cfg.min_interval_s - 1e-9:
            return
        if self.refused is not None and self._near(goal, self.refused):
            return
        try:
            self.stage.move_goal(goal, data)
        except ConfigError as exc:
            log.warning("goal at %.2f s refused: %s", t_s, exc)
            self.refused = np.array(goal, dtype=float)
            self.run.refused.append((t_s, _xyz(goal), str(exc)))
            source.refused(self.refused, str(exc))
            return
        self.last_move_s, self.refused = t_s, None
        self.run.segments.append(GoalSegment(_xyz(self.stage.goal), t_s))

    def _near(self, a: np.ndarray, b: np.ndarray) -> bool:
        return float(np.linalg.norm(np.asarray(a) - b)) <= self.cfg.min_move_m


def _xyz(v: np.ndarray) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))


def follow_goals(
    stage: ArmStage,
    policy: Policy[Any],
    source: GoalSource,
    settings: EpisodeSettings,
    seconds: float,
    *,
    config: FollowConfig | None = None,
    on_frame: StepHook | None = None,
    keep_going: Callable[[], bool] | None = None,
) -> FollowRun:
    """Drive ``policy`` on ``stage`` for up to ``seconds`` [s] while ``source`` moves the goal.

    Args:
        stage: The arm's stage; its goal moves with the source (and stays where the run
            left it).
        policy: Made by ``stage`` (:meth:`~sim.arm.task.ArmStage.pfnn`, ``.expert``), so
            that it follows the goal.
        source: The goals; polled at 0 (before the policy's reset) and after every step.
        settings: Control period and the goal tolerance.
        seconds: Longest run [s] (the source's end stops it sooner).
        config: When a polled goal moves the stage's.
        on_frame: Called after the reset and after each physics step, before the poll.
        keep_going: Asked after each step; False ends the run (a viewer closed).
    """
    dt = settings.control_period_s
    env = Env(stage.model, EnvConfig(control_period_s=dt))
    env.reset(np.asarray(stage.scene.q_start))
    stage.begin(settings)
    run = FollowRun(dt, settings.tolerance_m)
    mover = _Mover(stage, run, config or FollowConfig())
    mover.poll(source, 0.0, env.data)
    if not run.segments:  # the scene's goal holds
        run.segments.append(GoalSegment(_xyz(stage.goal), 0.0))
    if on_frame is not None:
        on_frame(stage.model, env.data)
    full = stage.needs_full(policy)
    obs = stage.observe(env.data, full=full)
    policy.reset(obs)
    rows: list[np.ndarray] = []
    for k in range(1, math.ceil(seconds / dt - 1e-9) + 1):  # the first step at or past the end
        q = np.asarray(policy.act(obs), dtype=float)
        env.step(q)
        t = k * dt
        if on_frame is not None:
            on_frame(stage.model, env.data)
        mover.poll(source, t, env.data)
        obs = stage.observe(env.data, full=full)
        run.segments[-1].add(t, stage.judge(env.data, obs), settings.tolerance_m)
        ee = env.data.site_xpos[stage.spec.ee_site]
        rows.append(np.concatenate([[t], ee, stage.goal, q]))
        if source.finished(t) or (keep_going is not None and not keep_going()):
            break
    _fill(run, rows, stage.model.nu)
    return run


def _fill(run: FollowRun, rows: list[np.ndarray], n: int) -> None:
    a = np.asarray(rows, dtype=float).reshape(-1, 7 + n)
    run.t, run.ee, run.goal, run.targets = a[:, 0], a[:, 1:4], a[:, 4:7], a[:, 7:]


MAX_TRAVEL_M = 0.25
"""Farthest a random goal lies from the one before [m] (what the shipped PFNN covers in a few
seconds around obstacles)."""


def random_goal_timeline(
    stage: ArmStage,
    rng: np.random.Generator,
    seconds: float,
    hold_s: float = HOLD_S,
    max_travel_m: float = MAX_TRAVEL_M,
) -> GoalTimeline:
    """A seeded sequence of goals in ``stage``'s scene over ``seconds`` [s], one every
    ``hold_s`` [s]: the scene's goal first, then goals drawn as the scene's was, clear of its
    obstacles, each at most ``max_travel_m`` [m] from the one before
    (:func:`sim.arm.scenes.draw_scene_goal`).

    Raises:
        ConfigError: ``seconds`` or ``hold_s`` not positive, or no goal could be drawn.
    """
    if not (seconds > 0 and hold_s > 0):
        raise ConfigError(f"a random goal timeline needs seconds and hold_s > 0, got "
                          f"{seconds:g} and {hold_s:g}")  # fmt: skip
    entries: list[tuple[float, np.ndarray]] = [(0.0, np.asarray(stage.scene.goal, dtype=float))]
    while entries[-1][0] + hold_s < seconds - 1e-9:
        goal, _ = draw_scene_goal(stage.scene, rng, entries[-1][1], max_travel_m=max_travel_m)
        entries.append((entries[-1][0] + hold_s, goal))
    return GoalTimeline(entries, seconds)


def check_timeline(stage: ArmStage, timeline: GoalTimeline) -> None:
    """Refuse a timeline with a goal that ``stage`` refuses
    (:meth:`~sim.arm.task.ArmStage.checked_goal`), naming its row.

    Raises:
        ConfigError: ``goals[i] (t=... s): why``.
    """
    for i, (t, goal) in enumerate(zip(timeline.times, timeline.goals, strict=True)):
        try:
            stage.checked_goal(goal)
        except ConfigError as exc:
            raise ConfigError(f"goals[{i}] (t={t:g} s): {exc}") from None
