"""A legged robot steered by commands: the loop that ``play`` runs in the viewer, headless and
for the evaluation of command following.

Each control step the source is polled at the step's time (through the silence watchdog when
one is given), the command reaches the stage's :class:`sim.legged.guide.CommandGuide` before
the observation is built, and the frame hook (the viewer's sync, which takes its key presses)
runs between the physics step and the poll, so a key pressed while step ``k`` is shown is in
the next action's future trajectory; the policy acts, physics steps, the judge speaks. The
run ends when the source's timeline ends, after ``seconds``, or at a fall.

:func:`measured_velocity` and :func:`command_errors` judge the run against the commands:
the base velocity over one gait cycle (centred; the sway within a cycle is not an error), in
the frame of the base's heading at the window's middle, against the command in force,
excluding ``settle_s`` after each change (and the half window before it).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

import mujoco
import numpy as np

from robopfnn.command.command import STOP, Command
from robopfnn.command.sources import CommandSource
from robopfnn.command.watchdog import CommandWatchdog
from sim.config import EpisodeSettings
from sim.env import Env, EnvConfig
from sim.legged.features import base_pose
from sim.legged.guide import CommandGuide
from sim.task import Policy, Verdict

if TYPE_CHECKING:
    from sim.rollout import EpisodeResult

log = logging.getLogger(__name__)

SETTLE_S = 1.0
"""Time after a command change that the errors leave out [s]."""

StepHook = Callable[[mujoco.MjModel, mujoco.MjData], None]


class SteerableStage(Protocol):
    """What the loop needs of a stage (:class:`sim.legged.task.LeggedStage`)."""

    model: mujoco.MjModel
    scene: Any
    spec: Any

    def begin(self, settings: EpisodeSettings) -> None: ...

    def command_guide(self, control_period_s: float) -> CommandGuide: ...

    def steer(self, guide: CommandGuide | None) -> None: ...

    def observe(self, data: mujoco.MjData, *, full: bool = False) -> Any: ...

    def judge(self, data: mujoco.MjData, obs: Any) -> Verdict: ...

    def period_s(self) -> float: ...


@dataclass
class SteerRun:
    """One commanded run; arrays have one row per control step (after the step).

    Attributes:
        dt: Control period [s].
        t: Times [s] ``(T,)``.
        commanded: The command in force ``(T, 3)``: vx, vy [m/s], yaw rate [rad/s].
        pose: The base's true pose ``(T, 3)``: x, y [m], yaw [rad] (unwrapped).
        phase: The policy's phase after each step ``(T,)`` [rad] (NaN: none).
        obstacle_contact, fell: Per-step verdicts ``(T,)``.
        changes: When the command changed [s].
        watchdog_trips: Times the source went silent long enough to stop the robot.
    """

    dt: float
    t: np.ndarray
    commanded: np.ndarray
    pose: np.ndarray
    phase: np.ndarray
    obstacle_contact: np.ndarray
    fell: np.ndarray
    changes: list[float] = field(default_factory=list)
    watchdog_trips: int = 0
    styles: list[str | None] = field(default_factory=list)
    observations: list[Any] = field(default_factory=list, repr=False)
    targets: list[np.ndarray] = field(default_factory=list, repr=False)

    @property
    def time_to_fall_s(self) -> float | None:
        hit = np.flatnonzero(self.fell)
        return float(self.t[hit[0]]) if len(hit) else None

    def as_episode(self, seed: int | None) -> EpisodeResult:
        """The run as a rollout's result, for the data strategies (:mod:`sim.aggregation`): a
        commanded walk has no goal, so it has "reached" when it ran to its end standing, and
        its goal errors are zero."""
        from sim.rollout import EpisodeResult

        falls, contacts = int(self.fell.sum()), int(self.obstacle_contact.sum())
        n = len(self.observations)
        clear = [float(getattr(o, "clearance_m", 0.0)) for o in self.observations]
        res = EpisodeResult(
            reached=not falls, time_s=float(self.t[-1]) if len(self.t) else 0.0,
            final_error_m=0.0, min_clearance_m=min(clear, default=0.0), min_error_m=0.0,
            collisions=contacts, floor_contacts=0, self_contacts=0, steps=len(self.t),
            seed=seed, falls=falls, success=not falls and not contacts,
        )  # fmt: skip
        res.observations, res.targets = list(self.observations), list(self.targets)
        res.errors = [0.0] * n
        res.obstacle_contact = [bool(c) for c in self.obstacle_contact[:n]]
        return res


def run_commands(
    stage: SteerableStage,
    policy: Policy[Any],
    source: CommandSource,
    settings: EpisodeSettings,
    seconds: float,
    *,
    watchdog: CommandWatchdog | None = None,
    on_frame: StepHook | None = None,
    on_command: Callable[[Command], None] | None = None,
    keep_going: Callable[[], bool] | None = None,
    stop_on_fall: bool = True,
    record: bool = False,
    action_noise: float = 0.0,
    rng: np.random.Generator | None = None,
) -> SteerRun:
    """Drive ``policy`` on ``stage`` by ``source`` for up to ``seconds`` [s].

    Args:
        stage: The legged stage; it is steered by a fresh command guide for the run (and
            back on its route after it).
        policy: The stage's PFNN or expert policy, made before or after: both ask the stage
            for its guide each step, and the run's guide is swapped in before the first.
        source: The commands.
        settings: Control period and the task's episode settings.
        seconds: Longest run [s] (a timeline's end stops it sooner).
        watchdog: Silence handling (default: a silent source means stop at once).
        on_frame: Called after reset and after each physics step, before the poll (rendering,
            the viewer's sync).
        on_command: Called with each step's command (an overlay).
        keep_going: Asked after each step; False ends the run (a viewer closed).
        stop_on_fall: End the run at a fall (a viewer runs on: its user resets).
        record: Keep observations and targets (data generation).
        action_noise: Std of Gaussian noise [rad] on the executed targets (needs ``rng``).
    """
    dt = settings.control_period_s
    guide = stage.command_guide(dt)
    stage.steer(guide)
    try:
        hooks = _Hooks(on_frame, on_command, keep_going, stop_on_fall)
        return _drive(stage, policy, source, settings, seconds, guide, watchdog, hooks, record,
                      action_noise, rng)  # fmt: skip
    finally:
        stage.steer(None)


@dataclass(frozen=True)
class _Hooks:
    on_frame: StepHook | None
    on_command: Callable[[Command], None] | None
    keep_going: Callable[[], bool] | None
    stop_on_fall: bool


def _poll(source: CommandSource, t: float, watchdog: CommandWatchdog | None) -> Command:
    said = source.poll(t)
    if watchdog is not None:
        return watchdog(t, said)
    return STOP if said is None else said


def _drive(
    stage: SteerableStage,
    policy: Policy[Any],
    source: CommandSource,
    settings: EpisodeSettings,
    seconds: float,
    guide: CommandGuide,
    watchdog: CommandWatchdog | None,
    hooks: _Hooks,
    record: bool,
    action_noise: float,
    rng: np.random.Generator | None,
) -> SteerRun:
    dt = settings.control_period_s
    env = Env(stage.model, EnvConfig(control_period_s=dt))
    env.reset(np.asarray(stage.scene.q_start))
    stage.begin(settings)
    if hooks.on_frame is not None:
        hooks.on_frame(stage.model, env.data)
    cmd = _poll(source, 0.0, watchdog)
    guide.set_command(cmd)
    obs = stage.observe(env.data)
    policy.reset(obs)
    rows: list[tuple[float, ...]] = []
    e = np.empty(0)
    run = SteerRun(dt, e, e, e, e, e, e)
    last: Command | None = None
    for k in range(1, round(seconds / dt) + 1):
        q = policy.act(obs)
        if record:
            run.observations.append(obs)
            run.targets.append(np.array(q, dtype=float))
        if action_noise > 0 and rng is not None:
            q = q + rng.normal(0.0, action_noise, np.shape(q))
        env.step(q)
        t = k * dt
        if source.take_reset():
            log.info("reset at %.2f s", t)
            env.reset(np.asarray(stage.scene.q_start))
            stage.begin(settings)
            guide.reset()
        if cmd != last:
            run.changes.append(t - dt)
            run.styles.append(cmd.style)
        last = cmd
        if hooks.on_frame is not None:  # the viewer's keys reach this step's poll
            hooks.on_frame(stage.model, env.data)
        cmd = _poll(source, t, watchdog)
        guide.set_command(cmd)
        if hooks.on_command is not None:
            hooks.on_command(cmd)
        obs = stage.observe(env.data)
        v = stage.judge(env.data, obs)
        pose = base_pose(env.data, stage.spec)
        phase = float(getattr(policy, "phase", math.nan))
        vel = last.velocity
        rows.append((t, *vel, *pose, phase, float(v.obstacle_contact), float(v.fell)))
        if (
            (v.fell and hooks.stop_on_fall)
            or source.finished(t)
            or (hooks.keep_going and not hooks.keep_going())
        ):
            break
    return _fill(run, rows, watchdog)


def _fill(run: SteerRun, rows: list[Any], watchdog: CommandWatchdog | None) -> SteerRun:
    a = np.asarray(rows, dtype=float).reshape(-1, 10)
    run.t, run.commanded, run.phase = a[:, 0], a[:, 1:4], a[:, 7]
    pose = a[:, 4:7].copy()
    pose[:, 2] = np.unwrap(pose[:, 2]) if len(pose) else pose[:, 2]
    run.pose = pose
    run.obstacle_contact, run.fell = a[:, 8].astype(bool), a[:, 9].astype(bool)
    run.watchdog_trips = watchdog.trips if watchdog is not None else 0
    return run


def measured_velocity(run: SteerRun, window_s: float) -> tuple[np.ndarray, np.ndarray]:
    """The base velocity over ``window_s`` [s] centred on each step, ``(T, 3)`` (forward,
    left [m/s], yaw rate [rad/s]) in the heading's frame at the middle, and which steps have a
    whole window ``(T,)``."""
    n = len(run.t)
    h = max(1, round(0.5 * window_s / run.dt))
    out = np.full((n, 3), np.nan)
    ok = np.zeros(n, bool)
    if n <= 2 * h:
        return out, ok
    i = np.arange(h, n - h)
    d = run.pose[i + h] - run.pose[i - h]
    yaw = run.pose[i, 2]
    c, s = np.cos(yaw), np.sin(yaw)
    span = 2 * h * run.dt
    out[i, 0] = (c * d[:, 0] + s * d[:, 1]) / span
    out[i, 1] = (-s * d[:, 0] + c * d[:, 1]) / span
    out[i, 2] = d[:, 2] / span
    ok[i] = True
    return out, ok


def judged_steps(run: SteerRun, window_s: float, settle_s: float = SETTLE_S) -> np.ndarray:
    """Steps the errors count ``(T,)``: a whole window, not within ``settle_s`` after a change
    or half a window before it, before any fall."""
    _, ok = measured_velocity(run, window_s)
    keep = ok.copy()
    for c in run.changes:
        keep &= ~((run.t > c - 0.5 * window_s) & (run.t <= c + settle_s))
    hit = np.flatnonzero(run.fell)
    if len(hit):
        keep[max(0, hit[0] - round(0.5 * window_s / run.dt)) :] = False
    return keep


def command_errors(run: SteerRun, window_s: float, settle_s: float = SETTLE_S) -> dict[str, Any]:
    """Mean velocity error ``|measured - commanded|`` on the floor [m/s] and mean turn-rate
    error [rad/s] over the judged steps, and how many steps were judged."""
    vel, _ = measured_velocity(run, window_s)
    keep = judged_steps(run, window_s, settle_s)
    if not keep.any():
        return {"velocity_error_mps": None, "yaw_rate_error_radps": None, "judged_steps": 0}
    dv = vel[keep, :2] - run.commanded[keep, :2]
    dw = vel[keep, 2] - run.commanded[keep, 2]
    return {
        "velocity_error_mps": float(np.mean(np.linalg.norm(dv, axis=1))),
        "yaw_rate_error_radps": float(np.mean(np.abs(dw))),
        "judged_steps": int(keep.sum()),
    }


def run_summary(run: SteerRun, window_s: float) -> dict[str, Any]:
    """The JSON of one run: errors, fall, contacts, length."""
    return {
        **command_errors(run, window_s),
        "fell": bool(run.fell.any()),
        "time_to_fall_s": run.time_to_fall_s,
        "contact_steps": int(run.obstacle_contact.sum()),
        "seconds": float(run.t[-1]) if len(run.t) else 0.0,
        "steps": len(run.t),
        "command_changes": len(run.changes),
        "watchdog_trips": run.watchdog_trips,
    }
