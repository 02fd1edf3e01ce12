"""The arm's task: reach a goal point with the end effector among obstacles.

Scenes from :func:`sim.arm.scenes.scene_from_seed` (3-6 obstacles, a goal with a collision-free
witness posture); observations :class:`robopfnn.controller.ArmObservation` from
:mod:`sim.arm.features`; the expert is the mink reacher of :mod:`sim.arm.expert`, the PFNN the
:class:`robopfnn.controller.ArmPFNNController`; both follow the scene's obstacle-aware route
(:class:`sim.arm.guide.GuideField`), built once per goal and shared by expert, PFNN, training rows
and the video's overlay. Judge: the end effector's distance to the goal; contacts with
obstacles, floor and itself. The goal may move during a run (:meth:`ArmStage.move_goal`; the
loop that follows a moving goal is :mod:`sim.arm.follow`).
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Callable, Sequence
from dataclasses import replace
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import mujoco
import numpy as np

from robopfnn.controller import (
    TWO_PI,
    ArmFeatureConfig,
    ArmInputBuilder,
    ArmObservation,
    ArmPFNNController,
    arm_input_layout,
    arm_output_layout,
)
from robopfnn.errors import ConfigError
from robopfnn.layout import Layout
from sim.arm import features as feats
from sim.arm.expert import Expert, ExpertConfig, stuck_window
from sim.arm.goals import arm_scene_from_spec, moved_goal, parse_goal, scene_for_goal
from sim.arm.guide import GuideField
from sim.arm.scenes import SceneConfig, scene_from_seed
from sim.config import EpisodeSettings, Mode
from sim.deploy import PFNNTargetSource
from sim.env import GeomClasses, count_contacts
from sim.robot import EE_SITE, load_model
from sim.scene import Scene, compile_scene
from sim.task import Stage, Task, Verdict

if TYPE_CHECKING:
    from sim.scene_file import SceneSpec

DISTMAX_M = 0.25
"""Range of the obstacle-distance features [m] (what the shipped models were trained with)."""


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


class ArmExpertPolicy:
    """The mink expert as a policy, restartable mid-episode (data aggregation)."""

    def __init__(self, expert: Expert) -> None:
        self.expert = expert
        self.dt = expert.dt
        self.limits = expert.cfg

    def reset(self, obs: ArmObservation) -> None:
        self.expert.reset(obs.q)

    def restart(
        self,
        obs: ArmObservation,
        last_target: np.ndarray | None,
        speed: float,
        phase: float | None = None,
    ) -> None:
        """Take over from another controller: from its last command, at ``speed`` [m/s]
        (the reach has no clock: ``phase`` is not used)."""
        self.expert.reset(obs.q, last_target, speed)

    def act(self, obs: ArmObservation) -> np.ndarray:
        return np.asarray(self.expert.step(obs.q))

    def retarget(self, goal: np.ndarray, posture: np.ndarray, guide: GuideField) -> None:
        """Head for a goal that moved (:meth:`ArmStage.move_goal`)."""
        self.expert.set_goal(goal, posture, guide)

    @property
    def stuck_steps(self) -> list[int]:
        return self.expert.stuck_steps

    @property
    def fallbacks(self) -> int:
        return self.expert.fallbacks

    @property
    def stuck_window(self) -> int:
        """Control steps over which the expert judges progress."""
        return stuck_window(self.expert.cfg, self.dt)


class ArmPFNNPolicy:
    """The PFNN arm controller as a policy."""

    def __init__(self, controller: ArmPFNNController) -> None:
        self.controller = controller
        self.needs_full = controller.link_jacobian

    @property
    def phase(self) -> float:
        return self.controller.phase

    def reset(self, obs: ArmObservation) -> None:
        self.controller.reset()

    def act(self, obs: ArmObservation) -> np.ndarray:
        return np.asarray(self.controller.step(obs))

    def retarget(self, goal: np.ndarray, posture: np.ndarray, guide: GuideField) -> None:
        """Reach for a goal that moved (:meth:`ArmStage.move_goal`); the observation carries
        the goal offset, the controller takes the new route and witness posture."""
        self.controller.retarget(guide.future, posture)


class GoalFollower(Protocol):
    """A policy that follows its stage's goal when it moves."""

    def retarget(self, goal: np.ndarray, posture: np.ndarray, guide: GuideField) -> None: ...


class ArmStage(Stage[ArmObservation, ArmFeatureConfig, ExpertConfig]):
    """The arm reach on one compiled scene.

    The goal may move during a run (:meth:`move_goal`): ``goal``, ``scene`` (its goal and
    witness posture), :attr:`guide`, the goal site of the model and the policies this stage
    made (:meth:`expert`, :meth:`pfnn`) follow it.
    """

    def __init__(self, task: ArmReachTask, scene: Scene, model: mujoco.MjModel) -> None:
        super().__init__(task, scene, model)
        self.spec = feats.arm_feature_spec(model, DISTMAX_M)
        self.classes = GeomClasses(model)
        jnt = model.actuator_trnid[:, 0]
        self.qpos_adr = model.jnt_qposadr[jnt].copy()
        self.dof_adr = model.jnt_dofadr[jnt].copy()
        self.goal = np.asarray(scene.goal, dtype=float)
        self._guide: GuideField | None = None
        self._followers: weakref.WeakSet[GoalFollower] = weakref.WeakSet()

    @property
    def guide(self) -> GuideField:
        """The obstacle-aware route to the goal (built on first use, anew when it moves)."""
        if self._guide is None:
            self._guide = GuideField(self.model, self.goal)
        return self._guide

    def checked_goal(
        self, goal_xyz: Sequence[float] | np.ndarray, q_now: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """The goal ``(3,)`` [m] a :meth:`move_goal` to ``goal_xyz`` would set and its witness
        posture ``(n,)`` [rad], nothing moved (:func:`sim.arm.goals.moved_goal`: the IK
        starts from ``q_now``, the arm's posture ``(n,)`` [rad] if given, the current
        witness, the start pose, then random postures).

        Raises:
            ConfigError: as :meth:`move_goal`, but for the guide.
        """
        now = [] if q_now is None else [np.array(q_now, dtype=float)]
        starts = now + [np.asarray(q) for q in (self.scene.q_goal, self.scene.q_start) if len(q)]
        return moved_goal(self.model, self.scene.obstacles, goal_xyz, starts)

    def move_goal(
        self, goal_xyz: Sequence[float] | np.ndarray, data: mujoco.MjData | None = None
    ) -> None:
        """Move the goal to ``goal_xyz`` ``(3,)`` [m, world frame] during a run.

        The goal is checked and given a collision-free witness posture
        (:meth:`checked_goal`, from the arm's posture in ``data``), its guide is built
        (40-90 ms), and only then does anything change: ``goal``, ``scene.goal`` and
        ``scene.q_goal``, the goal site (:func:`sim.arm.features.place_goal`; in ``data``,
        the running state, at once) and every policy this stage made, which heads for the
        new goal from where the arm is.

        Raises:
            ConfigError: the goal is malformed, below the floor, inside or next to an
                obstacle, out of reach, reached only by colliding postures, or cut off from
                the guide's open cells; the stage is left as it was.
        """
        goal, posture = self.checked_goal(
            goal_xyz, None if data is None else data.qpos[self.qpos_adr]
        )
        guide = GuideField(self.model, goal)
        self.goal, self._guide = goal, guide
        self.scene = replace(self.scene, goal=_xyz(goal), q_goal=tuple(float(v) for v in posture))
        feats.place_goal(self.model, self.spec, goal, data)
        for follower in list(self._followers):
            follower.retarget(goal, posture, guide)

    def observe(self, data: mujoco.MjData, *, full: bool = False) -> ArmObservation:
        return observe_data(self.model, data, self.spec, self.qpos_adr, self.dof_adr, full)

    def judge(self, data: mujoco.MjData, obs: ArmObservation) -> Verdict:
        c = count_contacts(data, self.classes)
        return Verdict(
            error_m=float(np.linalg.norm(data.site_xpos[self.spec.ee_site] - self.goal)),
            clearance_m=feats.min_clearance(obs.obst_dist),
            obstacle_contact=c.obstacle > 0,
            floor_contact=c.floor > 0,
            self_contact=c.self_ > 0,
        )

    def expert(self, settings: EpisodeSettings, config: Any = None) -> ArmExpertPolicy:
        cfg: ExpertConfig | None = config
        policy = ArmExpertPolicy(
            Expert(
                self.model,
                self.goal,
                settings.control_period_s,
                np.asarray(self.scene.q_goal),
                cfg,
                guide=self.guide,
            )
        )
        self._followers.add(policy)
        return policy

    def pfnn(self, model_path: Path | None = None, mode: Mode = "cubic") -> ArmPFNNPolicy:
        from sim.arm.policy import load_arm_controller

        policy = ArmPFNNPolicy(
            load_arm_controller(
                self.model,
                model_path,
                robot=self.task.robot,
                mode=mode,
                guide=self.guide,
                goal_posture=np.asarray(self.scene.q_goal),
            )
        )
        self._followers.add(policy)
        return policy

    def rows(
        self,
        observations: Sequence[ArmObservation],
        labels: Sequence[np.ndarray],
        control_period_s: float,
        features: Any,
        commanded: Sequence[np.ndarray] | None = None,
        phases: Sequence[float] | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Arm rows: inputs from :class:`robopfnn.controller.ArmInputBuilder` (the one the
        controller runs), outputs ``[label - q_measured, phase_delta]``; one reach is one
        cycle, the phase rising linearly from 0 to 2 pi."""
        cfg: ArmFeatureConfig = features
        return episode_rows(
            observations,
            labels,
            control_period_s,
            self.spec.n_links,
            cfg,
            self.guide.future if cfg.guide == "field" else None,
            np.asarray(self.scene.q_goal) if cfg.goal_posture else None,
            commanded,
        )

    def frame_overlay(self, policy: object) -> Callable[[mujoco.MjData], np.ndarray] | None:
        """The guide's route from the end effector, where the policy follows it."""
        ctrl = getattr(policy, "controller", None)
        if isinstance(ctrl, ArmPFNNController) and ctrl.builder.cfg.guide != "field":
            return None
        ee = self.model.site(EE_SITE).id
        return lambda data: self.guide.world_route(data.site_xpos[ee])  # the goal may move


def episode_rows(
    observations: Sequence[ArmObservation],
    targets: Sequence[np.ndarray],
    control_period_s: float,
    n_links: int,
    features: ArmFeatureConfig,
    future_fn: Any = None,
    goal_posture: np.ndarray | None = None,
    commanded: Sequence[np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """PFNN rows ``(X, Y, P)`` of one arm demonstration (see :meth:`ArmStage.rows`;
    ``future_fn`` as in :class:`robopfnn.controller.ArmInputBuilder`; ``goal_posture`` the
    scene's goal witness, for features with ``goal_posture``; ``commanded``, where it differs
    from ``targets``, what the arm was actually commanded, which the next input's
    ``last_target`` holds)."""
    n = len(observations[0].q)
    builder = ArmInputBuilder(n, n_links, control_period_s, features, future_fn)
    if goal_posture is not None:
        builder.set_goal_posture(goal_posture)
    T = len(observations)
    X = np.zeros((T, builder.layout.size), np.float32)
    Y = np.zeros((T, arm_output_layout(n).size), np.float32)
    sent = targets if commanded is None else commanded
    for i, (obs, tgt) in enumerate(zip(observations, targets, strict=True)):
        X[i] = builder.build(obs)
        builder.set_last_target(sent[i])
        Y[i, :n] = tgt - obs.q
        Y[i, n] = TWO_PI / T
    P = (TWO_PI * np.arange(T) / T).astype(np.float32)
    return X, Y, P


def _xyz(v: np.ndarray) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))


@cache
def _arm_sizes(robot: str) -> tuple[int, int]:
    """(actuated joints, links with obstacle features) of the robot, compiled once (the
    layouts are asked for every datagen episode)."""
    model = load_model(robot)
    return int(model.nu), feats.arm_feature_spec(model).n_links


class ArmReachTask(Task[ArmObservation, ArmFeatureConfig, ExpertConfig]):
    """The arm reaching a goal among obstacles."""

    robot = "arm"
    name = "reach"
    takes_goal_moves = True

    def scene(self, seed: int, *, start_noise_rad: float = 0.0) -> Scene:
        return scene_from_seed(self.robot, seed, SceneConfig(start_noise_rad=start_noise_rad))

    def stage(
        self,
        scene: Scene,
        model: mujoco.MjModel | None = None,
        *,
        style: str | None = None,
        styled: bool = False,
    ) -> ArmStage:
        self.check_style(style, styled)
        return ArmStage(self, scene, model if model is not None else compile_scene(scene))

    def flag_settings(self) -> dict[str, tuple[type, dict[str, Any]]]:
        return {"features": (ArmFeatureConfig, {"guide": "field"}), "expert": (ExpertConfig, {})}

    def default_scene(self) -> Scene:
        return scene_for_goal(self.robot, None)

    def scene_for_goal(
        self, goal_text: str | None, obstacles: int | None, seed: int | None
    ) -> Scene:
        goal = None if goal_text is None else parse_goal(goal_text)
        return scene_for_goal(self.robot, goal, obstacles=obstacles, seed=seed)

    def user_goal_text(self, rng: np.random.Generator) -> str:
        """Uniform over the workspace shell round the base at the origin (the goal radius and
        height ranges of :class:`sim.arm.scenes.SceneConfig`), by area and height."""
        cfg = SceneConfig()
        ang = rng.uniform(-math.pi, math.pi)
        r = math.sqrt(rng.uniform(cfg.goal_radius[0] ** 2, cfg.goal_radius[1] ** 2))
        z = rng.uniform(*cfg.goal_height)
        return f"{r * math.cos(ang):.4f},{r * math.sin(ang):.4f},{z:.4f}"

    def scene_from_spec(self, spec: SceneSpec) -> Scene:
        return arm_scene_from_spec(spec)

    def goal_from_text(self, text: str) -> dict[str, float]:
        return dict(zip(("x", "y", "z"), (float(v) for v in parse_goal(text)), strict=True))

    def deploy_source(
        self,
        stage: Stage[ArmObservation, ArmFeatureConfig, ExpertConfig],
        model_path: Path | None,
        *,
        dry_run: bool = False,
        estimator: str | None = None,
    ) -> PFNNTargetSource:
        if estimator is not None:
            raise ConfigError(f"the {self.robot} has a fixed base: no base state to estimate")
        return PFNNTargetSource(stage, stage.pfnn(model_path))

    def layouts(self, features: Any) -> tuple[Layout, Layout]:
        n_joints, n_links = _arm_sizes(self.robot)
        return arm_input_layout(n_joints, n_links, features), arm_output_layout(n_joints)

    def default_features(self) -> ArmFeatureConfig:
        return ArmFeatureConfig(guide="field")

    def default_expert_config(self) -> ExpertConfig:
        return ExpertConfig()

    def datagen_defaults(self) -> dict[str, float]:
        # demonstrations converge onto the goal: 6 mm, where a rollout stops at 2 cm
        return {**super().datagen_defaults(), "stop_tolerance_m": 0.006}
