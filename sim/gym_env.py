"""Every task as a Gymnasium environment (the optional ``gymnasium`` extra).

``import sim.gym_env`` registers one environment per task, ``robopfnn/<Robot><Task>-v0``
(``robopfnn/ArmReach-v0``); ``gymnasium.make("sim.gym_env:robopfnn/ArmReach-v0")`` imports and
makes it in one call. The environment is the rollout of :mod:`sim.rollout` taken apart into
steps, on the same seam (:mod:`sim.task`):

- ``reset(seed=S)`` draws the task's scene of seed ``S`` (the scene ``robopfnn rollout --seed
  S`` runs; without a seed, one from the training range, from the environment's generator);
- observation: a ``Dict`` of the task observation's arrays (arm: ``q``, ``dq``, ``ee_pos``,
  ``goal_offset``, ``obst_dist``, ``obst_dir``, ``obst_point``; ``full_observation=True`` adds
  the optional ones such as ``obst_jac``);
- action: joint position targets ``(n,)`` [rad], bounded by the actuators' control ranges;
- reward: the judge's terms, in ``info["reward_terms"]``: ``progress`` (goal error gained this
  step [m] x ``progress_weight``), ``contact`` (``-contact_cost`` per step touching an obstacle),
  ``fall`` (``-fall_cost`` on a fall) and ``goal`` (``+goal_bonus`` on reaching the goal);
- terminated: reached the goal (within ``tolerance_m``) or fell; truncated: the time limit.

The expert and the PFNN are policies on the same interface (:func:`expert_policy`,
:func:`pfnn_policy`: ``policy(obs) -> action``), so a learned policy can be compared with them
scene by scene.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path
from typing import Any, SupportsFloat

import gymnasium
import mujoco
import numpy as np
from gymnasium import spaces

from sim.config import EVAL_SEED_BASE, Mode, RolloutConfig
from sim.env import Env, EnvConfig
from sim.registry import task_for, task_names
from sim.task import Policy, Stage, Task, Verdict


class TaskEnv(gymnasium.Env[dict[str, np.ndarray], np.ndarray]):
    """One task as a Gymnasium environment (see the module docstring).

    Args:
        robot: Robot whose task runs.
        config: Episode settings (time limit, tolerance, control period).
        full_observation: Include the optional observation fields.
        render_mode: ``"rgb_array"`` or None.
        progress_weight, contact_cost, fall_cost, goal_bonus: Reward terms.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 25}  # noqa: RUF012 (gymnasium's)

    def __init__(
        self,
        robot: str = "arm",
        config: RolloutConfig | None = None,
        *,
        full_observation: bool = False,
        render_mode: str | None = None,
        progress_weight: float = 10.0,
        contact_cost: float = 1.0,
        fall_cost: float = 10.0,
        goal_bonus: float = 10.0,
    ) -> None:
        self.task: Task[Any, Any, Any] = task_for(robot)
        self.config = config or self.task.rollout_config()
        self.full = full_observation
        self.render_mode = render_mode
        self.weights = (progress_weight, contact_cost, fall_cost, goal_bonus)
        scene = self.task.scene(0)
        self.stage: Stage[Any, Any, Any] = self.task.stage(scene)
        self._env = Env(self.stage.model, EnvConfig(self.config.control_period_s))
        self._env.reset(np.asarray(scene.q_start))
        self.stage.begin(self.config.settings())
        self.observation = self.stage.observe(self._env.data, full=self.full)
        self.observation_space = spaces.Dict(  # type: ignore[assignment]
            {
                k: spaces.Box(-np.inf, np.inf, v.shape, np.float64)
                for k, v in _arrays(self.observation).items()
            }
        )
        m = self.stage.model
        lo = np.where(m.actuator_ctrllimited, m.actuator_ctrlrange[:, 0], -np.inf)
        hi = np.where(m.actuator_ctrllimited, m.actuator_ctrlrange[:, 1], np.inf)
        self.action_space = spaces.Box(lo, hi, dtype=np.float64)
        self._renderer: mujoco.Renderer | None = None
        self._steps = 0
        self._error = 0.0

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        super().reset(seed=seed)
        scene_seed = int(self.np_random.integers(0, EVAL_SEED_BASE)) if seed is None else seed
        scene = self.task.scene(scene_seed)
        self.stage = self.task.stage(scene)
        self._env = Env(self.stage.model, EnvConfig(self.config.control_period_s))
        self._env.reset(np.asarray(scene.q_start))
        self.stage.begin(self.config.settings())
        self.observation = self.stage.observe(self._env.data, full=self.full)
        self._error = self.stage.judge(self._env.data, self.observation).error_m
        self._steps = 0
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        return _arrays(self.observation), {"scene_seed": scene_seed, "error_m": self._error}

    def step(
        self, action: np.ndarray
    ) -> tuple[dict[str, np.ndarray], SupportsFloat, bool, bool, dict[str, Any]]:
        self._env.step(np.asarray(action, dtype=float))
        self._steps += 1
        self.observation = self.stage.observe(self._env.data, full=self.full)
        v = self.stage.judge(self._env.data, self.observation)
        terms = self._reward_terms(v)
        self._error = v.error_m
        reached = v.error_m < self.config.tolerance_m
        settings = self.config.settings()
        limit = round(self.stage.time_limit_s(settings) / settings.control_period_s)
        info = {"reward_terms": terms, "verdict": dataclasses.asdict(v), "reached": reached}
        return (
            _arrays(self.observation),
            float(sum(terms.values())),
            bool(reached or v.fell),
            self._steps >= limit,
            info,
        )

    def _reward_terms(self, v: Verdict) -> dict[str, float]:
        progress, contact, fall, goal = self.weights
        return {
            "progress": progress * (self._error - v.error_m),
            "contact": -contact * float(v.obstacle_contact),
            "fall": -fall * float(v.fell),
            "goal": goal * float(v.error_m < self.config.tolerance_m),
        }

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.stage.model, 240, 320)
        self._renderer.update_scene(self._env.data)
        return np.asarray(self._renderer.render())

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def _arrays(obs: Any, prefix: str = "") -> dict[str, np.ndarray]:
    """The array fields of a task observation (a dataclass), None fields left out; a nested
    dataclass (a legged observation's joint/IMU ``state``) gives ``state_q``, ``state_gyro``..."""
    out: dict[str, np.ndarray] = {}
    for f in dataclasses.fields(obs):
        value = getattr(obs, f.name)
        if value is None:
            continue
        if dataclasses.is_dataclass(value):
            out.update(_arrays(value, f"{prefix}{f.name}_"))
        else:
            out[prefix + f.name] = np.atleast_1d(np.asarray(value, dtype=np.float64))
    return out


def _task_env(env: gymnasium.Env[Any, Any]) -> TaskEnv:
    """The robopfnn task environment under ``env``'s wrappers."""
    inner = env.unwrapped
    if not isinstance(inner, TaskEnv):
        raise TypeError(f"a robopfnn task environment is needed, got {type(inner).__name__}")
    return inner


class StagePolicy:
    """A task's controller (expert or PFNN) as ``policy(obs) -> action`` on a
    :class:`TaskEnv`: it acts on the environment's own task observation, and restarts when
    the environment has been reset onto a new scene."""

    def __init__(
        self, env: gymnasium.Env[Any, Any], make: Callable[[Stage[Any, Any, Any]], Policy[Any]]
    ) -> None:
        self.env = _task_env(env)
        self.make = make
        self._stage: Stage[Any, Any, Any] | None = None
        self._policy: Policy[Any] | None = None

    def __call__(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        if self._stage is not self.env.stage:
            self._stage = self.env.stage
            self._policy = self.make(self._stage)
            self._policy.reset(self.env.observation)
        assert self._policy is not None
        return np.asarray(self._policy.act(self.env.observation))


def expert_policy(env: gymnasium.Env[Any, Any]) -> StagePolicy:
    """The task's expert as a policy on ``env``."""
    settings = _task_env(env).config.settings()
    return StagePolicy(env, lambda stage: stage.expert(settings))


def pfnn_policy(
    env: gymnasium.Env[Any, Any], model_path: Path | None = None, mode: Mode = "cubic"
) -> StagePolicy:
    """The PFNN of ``model_path`` (default: the shipped one) as a policy on ``env``."""
    return StagePolicy(env, lambda stage: stage.pfnn(model_path, mode))


def env_id(task: Task[Any, Any, Any]) -> str:
    """``robopfnn/<Robot><Task>-v0``."""
    return f"robopfnn/{task.robot.capitalize()}{task.name.capitalize()}-v0"


def make_env(**kwargs: Any) -> TaskEnv:
    """Gymnasium's entry point: ``TaskEnv(**kwargs)``."""
    return TaskEnv(**kwargs)


for _robot in task_names():
    _id = env_id(task_for(_robot))
    if _id not in gymnasium.registry:
        gymnasium.register(_id, entry_point=make_env, kwargs={"robot": _robot})
