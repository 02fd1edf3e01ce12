"""One episode in physics for any task: measure, ask a policy, step, judge.

:func:`run_episode` is shared by data generation (expert policy), evaluation (expert and PFNN
on the same scenes), ``robopfnn rollout`` and the Gymnasium environments. Each control step it
reads the task's observation from the simulator's ``MjData`` (kinematics are those of the
measured state), asks the policy for joint targets, steps the environment and asks the task's
judge (:class:`sim.task.Verdict`). It stops when the judge's goal error is within
``stop_tolerance_m`` or after ``max_time_s``.

Result keys (``EpisodeResult.summary()``, the JSON of ``robopfnn rollout``): ``reached`` (came
within ``tolerance_m`` of the goal), ``success`` (reached with no obstacle contact and no fall),
``time_s`` (time to reach, or the time limit), ``final_error_m``, ``min_error_m`` (the closest
it came to the goal), ``min_clearance_m`` (smallest robot-obstacle distance seen, capped at the
feature range), ``collisions`` (control steps with at least one robot-obstacle contact),
``floor_contacts``, ``self_contacts``, ``fell`` and ``falls`` (control steps judged fallen: a
fall ends the episode),
``steps``, ``seed``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np

from sim.config import RolloutConfig
from sim.env import Env, EnvConfig
from sim.registry import task_for
from sim.scene import Scene, SpecFactory, compile_scene
from sim.task import Policy, Stage, Task, Verdict

__all__ = ["EpisodeResult", "FrameHook", "RolloutConfig", "run_episode"]


@dataclass
class EpisodeResult:
    """Outcome and trace of one episode (trace lists have one entry per control step)."""

    reached: bool
    time_s: float
    final_error_m: float
    min_clearance_m: float
    min_error_m: float
    collisions: int
    floor_contacts: int
    self_contacts: int
    steps: int
    seed: int | None
    falls: int = 0
    success: bool = False
    observations: list[Any] = field(default_factory=list, repr=False)
    targets: list[np.ndarray] = field(default_factory=list, repr=False)
    errors: list[float] = field(default_factory=list, repr=False)
    obstacle_contact: list[bool] = field(default_factory=list, repr=False)

    def summary(self) -> dict[str, Any]:
        """JSON-able result (see the module docstring for the keys)."""
        return {
            "reached": bool(self.reached),
            "success": bool(self.success),
            "time_s": round(self.time_s, 4),
            "final_error_m": round(self.final_error_m, 5),
            "min_error_m": round(self.min_error_m, 5),
            "min_clearance_m": round(self.min_clearance_m, 5),
            "collisions": int(self.collisions),
            "floor_contacts": int(self.floor_contacts),
            "self_contacts": int(self.self_contacts),
            "fell": self.falls > 0,
            "falls": int(self.falls),
            "steps": int(self.steps),
            "seed": self.seed,
        }


FrameHook = Callable[[mujoco.MjModel, mujoco.MjData], None]


@dataclass
class _Tally:
    """Running figures of an episode."""

    min_clear: float
    min_err: float
    err: float
    collisions: int = 0
    floor: int = 0
    selfc: int = 0
    falls: int = 0
    reached_t: float | None = None


def run_episode(
    scene: Scene,
    policy: Policy[Any],
    config: RolloutConfig | None = None,
    *,
    stage: Stage[Any, Any, Any] | None = None,
    task: Task[Any, Any, Any] | None = None,
    factory: SpecFactory | None = None,
    model: mujoco.MjModel | None = None,
    action_noise: float = 0.0,
    rng: np.random.Generator | None = None,
    record: bool = False,
    on_frame: FrameHook | None = None,
    full_observation: bool | None = None,
    kinematic: bool = False,
) -> EpisodeResult:
    """Run ``policy`` on ``scene`` until the goal is reached or time runs out.

    Args:
        scene: The scene (compiled here unless ``model`` or ``stage`` is given).
        policy: Expert or PFNN controller (:meth:`sim.task.Stage.expert`, ``.pfnn``).
        config: Episode settings.
        stage: The task on this scene (default: the task of ``scene.robot`` on it).
        task: The task, where no ``stage`` is given (default: ``task_for(scene.robot)``).
        factory: Robot scene spec factory (tests pass inline MJCF).
        model: Precompiled model of ``scene`` (skips compilation).
        action_noise: Std of Gaussian noise [rad] added to the *executed* targets (DART-style
            perturbation for data generation; the recorded targets stay the policy's own).
        rng: Source of the action noise; required when ``action_noise > 0``.
        record: Keep observations, targets, errors and contacts of every step.
        on_frame: Called after reset and after each control step (rendering).
        full_observation: Whether observations carry the optional fields; default: if the
            policy says it needs them (:meth:`sim.task.Stage.needs_full`).
        kinematic: No dynamics: each step poses the robot where the policy says
            (:meth:`sim.task.Stage.pose_kinematic`: the joints at their targets, a legged
            base moved by the PFNN's predicted root velocity), as the original PFNN drives a
            character; contacts and the judge still run.
    """
    cfg = config or RolloutConfig()
    if action_noise > 0 and rng is None:
        raise ValueError("action_noise needs an rng")
    stage = _resolve_stage(scene, stage, task, factory, model)
    model = stage.model
    env = Env(model, EnvConfig(control_period_s=cfg.control_period_s))
    full, obs, tally = _begin(env, scene, stage, policy, cfg, on_frame, full_observation)
    result = EpisodeResult(False, 0.0, 0.0, 0.0, 0.0, 0, 0, 0, 0, scene.seed)
    step = 0
    n_steps = round(stage.time_limit_s(cfg.settings()) / cfg.control_period_s)
    for step in range(1, n_steps + 1):  # noqa: B007
        q_t = policy.act(obs)
        if record:
            _record_action(result, obs, q_t, tally.err)
        q_exec = _executed(q_t, action_noise, rng)
        _advance(env, stage, policy, q_exec, cfg.control_period_s, kinematic)
        obs = stage.observe(env.data, full=full)
        v = stage.judge(env.data, obs)
        _count(tally, v, env.data.time, cfg)
        if record:
            result.obstacle_contact.append(v.obstacle_contact)
        if on_frame is not None:
            on_frame(model, env.data)
        if v.error_m < cfg.stop_tolerance_m or v.fell:
            break
    return _finish(result, tally, stage, step, float(env.data.time))


def _begin(
    env: Env,
    scene: Scene,
    stage: Stage[Any, Any, Any],
    policy: Policy[Any],
    cfg: RolloutConfig,
    on_frame: FrameHook | None,
    full_observation: bool | None,
) -> tuple[bool, Any, _Tally]:
    """Reset ``env`` to the scene's start, the stage and the policy; returns whether
    observations carry the optional fields, the first observation and the tally of the
    first judgement."""
    env.reset(np.asarray(scene.q_start))
    stage.begin(cfg.settings())
    if on_frame is not None:
        on_frame(stage.model, env.data)
    full = stage.needs_full(policy) if full_observation is None else full_observation
    obs = stage.observe(env.data, full=full)
    policy.reset(obs)
    first = stage.judge(env.data, obs)
    tally = _Tally(min_clear=first.clearance_m, min_err=first.error_m, err=first.error_m)
    return full, obs, tally


def _resolve_stage(
    scene: Scene,
    stage: Stage[Any, Any, Any] | None,
    task: Task[Any, Any, Any] | None,
    factory: SpecFactory | None,
    model: mujoco.MjModel | None,
) -> Stage[Any, Any, Any]:
    """The task on ``scene``: ``stage`` if given, else ``task`` (default: the task of
    ``scene.robot``) staged on ``model`` (compiled from ``scene`` and ``factory`` if None)."""
    if stage is None:
        model = model if model is not None else compile_scene(scene, factory)
        stage = (task or task_for(scene.robot)).stage(scene, model)
    return stage


def _record_action(result: EpisodeResult, obs: Any, q_t: np.ndarray, err: float) -> None:
    """Append a step's observation, the policy's joint targets [rad] and the goal error
    before the step [m] to ``result``'s trace."""
    result.observations.append(obs)
    result.targets.append(np.array(q_t, dtype=float))
    result.errors.append(err)


def _executed(q_t: np.ndarray, action_noise: float, rng: np.random.Generator | None) -> np.ndarray:
    """The targets [rad] to execute: ``q_t`` plus Gaussian noise of std ``action_noise``
    [rad] drawn from ``rng`` where the noise is on, else ``q_t`` itself."""
    noisy = action_noise > 0 and rng is not None
    return q_t + rng.normal(0.0, action_noise, q_t.shape) if noisy and rng else q_t


def _advance(
    env: Env,
    stage: Stage[Any, Any, Any],
    policy: Policy[Any],
    q_exec: np.ndarray,
    period_s: float,
    kinematic: bool,
) -> None:
    """One control step of ``period_s`` [s] toward ``q_exec`` [rad]: in physics, or, when
    ``kinematic``, posing the robot where the policy says (:meth:`sim.task.Stage.pose_kinematic`)
    and advancing the clock."""
    if kinematic:
        stage.pose_kinematic(env.data, q_exec, policy, period_s)
        env.data.time += period_s
    else:
        env.step(q_exec)


def _count(t: _Tally, v: Verdict, now: float, cfg: RolloutConfig) -> None:
    t.collisions += v.obstacle_contact
    t.floor += v.floor_contact
    t.selfc += v.self_contact
    t.falls += v.fell
    t.min_clear = min(t.min_clear, v.clearance_m)
    t.err = v.error_m
    t.min_err = min(t.min_err, v.error_m)
    if t.reached_t is None and v.error_m < cfg.tolerance_m:
        t.reached_t = now


def _finish(
    r: EpisodeResult, t: _Tally, stage: Stage[Any, Any, Any], steps: int, now: float
) -> EpisodeResult:
    r.reached = t.reached_t is not None
    r.time_s = float(t.reached_t if t.reached_t is not None else now)
    r.final_error_m = t.err
    r.min_clearance_m = t.min_clear
    r.min_error_m = t.min_err
    r.collisions, r.floor_contacts, r.self_contacts = int(t.collisions), int(t.floor), int(t.selfc)
    r.falls = int(t.falls)
    r.steps = steps
    r.success = stage.success(r.reached, r.collisions, r.falls)
    return r
