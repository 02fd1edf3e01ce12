"""One reaching episode in physics: measure, compute features, ask a policy, step.

:func:`run_episode` is shared by data generation (expert policy), evaluation (expert and PFNN
on the same scenes) and ``robopfnn rollout``. Each control step it reads the measured joint
state, evaluates the arm features on the simulator's ``MjData`` (kinematics are those of the
measured state), asks the policy for joint targets and steps the environment. It stops when the
end effector is within ``stop_tolerance_m`` of the goal or after ``max_time_s``.

Result keys (``EpisodeResult.summary()``, the JSON of ``robopfnn rollout``): ``reached`` (end
effector came within ``tolerance_m``), ``success`` (reached with no obstacle contact),
``time_s`` (time to reach, or the time limit), ``final_error_m``, ``min_error_m`` (the closest
the end effector came to the goal), ``min_clearance_m`` (smallest
link-obstacle distance seen, capped at the feature range), ``collisions`` (control steps with at
least one robot-obstacle contact), ``floor_contacts``, ``self_contacts``, ``steps``, ``seed``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

import mujoco
import numpy as np

from robopfnn.controller import ArmObservation
from sim import arm_features as feats
from sim.env import Env, EnvConfig
from sim.guide import GuideField

if TYPE_CHECKING:
    from sim.expert import ExpertConfig
from sim.scenes import Scene, SpecFactory, compile_scene


@dataclass(frozen=True)
class RolloutConfig:
    """Episode settings.

    Attributes:
        control_period_s: Control period [s].
        max_time_s: Time limit [s].
        tolerance_m: Goal tolerance that counts as reached [m].
        stop_tolerance_m: Error at which the episode ends [m] (datagen uses a tighter value
            than ``tolerance_m`` so demonstrations converge onto the goal).
        distmax: Feature range of the obstacle distances [m].
    """

    control_period_s: float = 0.04
    max_time_s: float = 10.0
    tolerance_m: float = 0.02
    stop_tolerance_m: float = 0.02
    distmax: float = 0.25


class Policy(Protocol):
    """A controller the rollout can drive: reset at the start, then one target per step."""

    def reset(self, obs: ArmObservation) -> None: ...

    def act(self, obs: ArmObservation) -> np.ndarray: ...


@dataclass
class EpisodeResult:
    """Outcome and trace of one episode (trace arrays have one row per control step)."""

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
    observations: list[ArmObservation] = field(default_factory=list, repr=False)
    targets: list[np.ndarray] = field(default_factory=list, repr=False)
    errors: list[float] = field(default_factory=list, repr=False)
    obstacle_contact: list[bool] = field(default_factory=list, repr=False)

    @property
    def success(self) -> bool:
        """Reached the goal with no obstacle contact."""
        return self.reached and self.collisions == 0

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
            "steps": int(self.steps),
            "seed": self.seed,
        }


def observe(env: Env, spec: feats.ArmFeatureSpec, link_jacobian: bool = False) -> ArmObservation:
    """Observation from the environment's current (measured) state."""
    return observe_data(env.model, env.data, spec, env.qpos_adr, env.dof_adr, link_jacobian)


def observe_data(
    m: mujoco.MjModel,
    d: mujoco.MjData,
    spec: feats.ArmFeatureSpec,
    qpos_adr: np.ndarray,
    dof_adr: np.ndarray,
    link_jacobian: bool = False,
) -> ArmObservation:
    """Observation from ``d`` after kinematics (a simulator's data or a kinematic copy);
    ``link_jacobian``: also the links' distance gradients (``obst_jac``, about 50 us more)."""
    geometry = feats.link_obstacle_geometry(m, d, spec)
    dist, direc, point = geometry
    return ArmObservation(
        q=d.qpos[qpos_adr].copy(),
        dq=d.qvel[dof_adr].copy(),
        ee_pos=feats.ee_position(d, spec),
        goal_offset=feats.goal_offset(d, spec),
        obst_dist=dist,
        obst_dir=direc,
        obst_point=point,
        obst_jac=feats.link_distance_jacobian(m, d, spec, geometry, dof_adr)
        if link_jacobian
        else None,
    )


FrameHook = Callable[[mujoco.MjModel, mujoco.MjData], None]


def run_episode(
    scene: Scene,
    policy: Policy,
    config: RolloutConfig | None = None,
    *,
    factory: SpecFactory | None = None,
    model: mujoco.MjModel | None = None,
    action_noise: float = 0.0,
    rng: np.random.Generator | None = None,
    record: bool = False,
    on_frame: FrameHook | None = None,
    link_jacobian: bool | None = None,
) -> EpisodeResult:
    """Run ``policy`` on ``scene`` until the goal is reached or time runs out.

    Args:
        scene: The scene (compiled here unless ``model`` is given).
        policy: Expert or PFNN controller.
        config: Episode settings.
        factory: Robot scene spec factory (tests pass inline MJCF).
        model: Precompiled model of ``scene`` (skips compilation).
        action_noise: Std of Gaussian noise [rad] added to the *executed* targets (DART-style
            perturbation for data generation; the recorded targets stay the policy's own).
        rng: Source of the action noise; required when ``action_noise > 0``.
        record: Keep observations, targets and errors of every step.
        on_frame: Called after reset and after each control step (rendering).
        link_jacobian: Whether observations carry ``obst_jac``; default: if the policy says
            it needs them (its ``link_jacobian`` attribute, as :class:`PFNNPolicy` has).
    """
    cfg = config or RolloutConfig()
    model = model if model is not None else compile_scene(scene, factory)
    env = Env(model, EnvConfig(control_period_s=cfg.control_period_s))
    spec = feats.arm_feature_spec(model, cfg.distmax)
    env.reset(np.asarray(scene.q_start))
    if on_frame is not None:
        on_frame(model, env.data)
    goal = np.asarray(scene.goal)
    n_steps = round(cfg.max_time_s / cfg.control_period_s)
    jac = bool(getattr(policy, "link_jacobian", False)) if link_jacobian is None else link_jacobian
    obs = observe(env, spec, jac)
    policy.reset(obs)
    min_clear = feats.min_clearance(obs.obst_dist)
    collisions = floor = selfc = 0
    reached_t: float | None = None
    result_obs: list[ArmObservation] = []
    targets: list[np.ndarray] = []
    errors: list[float] = []
    contact: list[bool] = []
    err = float(np.linalg.norm(env.data.site_xpos[spec.ee_site] - goal))
    min_err = err
    step = 0
    if action_noise > 0 and rng is None:
        raise ValueError("action_noise needs an rng")
    for step in range(1, n_steps + 1):  # noqa: B007 - step is read after the loop
        q_t = policy.act(obs)
        if record:
            result_obs.append(obs)
            targets.append(np.array(q_t, dtype=float))
            errors.append(err)
        q_exec = (
            q_t + rng.normal(0.0, action_noise, q_t.shape)
            if action_noise > 0 and rng is not None
            else q_t
        )
        env.step(q_exec)
        c = env.contacts()
        collisions += c.obstacle > 0
        if record:
            contact.append(c.obstacle > 0)
        floor += c.floor > 0
        selfc += c.self_ > 0
        obs = observe(env, spec, jac)
        min_clear = min(min_clear, feats.min_clearance(obs.obst_dist))
        err = float(np.linalg.norm(env.data.site_xpos[spec.ee_site] - goal))
        min_err = min(min_err, err)
        if on_frame is not None:
            on_frame(model, env.data)
        if reached_t is None and err < cfg.tolerance_m:
            reached_t = env.data.time
        if err < cfg.stop_tolerance_m:
            break
    return EpisodeResult(
        reached=reached_t is not None,
        time_s=float(reached_t if reached_t is not None else env.data.time),
        final_error_m=err,
        min_clearance_m=min_clear,
        min_error_m=min_err,
        collisions=int(collisions),
        floor_contacts=int(floor),
        self_contacts=int(selfc),
        steps=step,
        seed=scene.seed,
        observations=result_obs,
        targets=targets,
        errors=errors,
        obstacle_contact=contact,
    )


class ExpertPolicy:
    """Adapter: the mink expert as a rollout policy."""

    def __init__(self, expert: Any) -> None:
        self.expert = expert

    def reset(self, obs: ArmObservation) -> None:
        self.expert.reset(obs.q)

    def act(self, obs: ArmObservation) -> np.ndarray:
        return np.asarray(self.expert.step(obs.q))


class PFNNPolicy:
    """Adapter: the PFNN arm controller as a rollout policy."""

    def __init__(self, controller: Any) -> None:
        self.controller = controller
        self.link_jacobian = bool(getattr(controller, "link_jacobian", False))

    def reset(self, obs: ArmObservation) -> None:
        self.controller.reset()

    def act(self, obs: ArmObservation) -> np.ndarray:
        return np.asarray(self.controller.step(obs))


def expert_policy(
    scene: Scene,
    model: mujoco.MjModel,
    config: RolloutConfig | None = None,
    *,
    guide: GuideField | None = None,
    expert: ExpertConfig | None = None,
) -> ExpertPolicy:
    """The expert for ``scene`` (``model`` compiled from it); its carrot follows the scene's
    :class:`sim.guide.GuideField` route (``guide`` when the caller has it, else built here);
    ``expert``: its tuning (default :class:`sim.expert.ExpertConfig`)."""
    from sim.expert import Expert

    cfg = config or RolloutConfig()
    goal = np.asarray(scene.goal)
    guide = guide if guide is not None else GuideField(model, goal)
    return ExpertPolicy(
        Expert(model, goal, cfg.control_period_s, np.asarray(scene.q_goal), expert, guide=guide)
    )
