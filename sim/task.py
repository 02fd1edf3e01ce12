"""Tasks: a robot doing a job in a scene, the one seam every robot plugs into.

A :class:`Task` is the job across scenes (the arm reaching a goal among obstacles, a legged
robot walking to a goal around them, a robot replaying a clip); it draws a scene from a seed
(:meth:`Task.scene`) and binds itself to one compiled scene as a :class:`Stage`. A stage
supplies the rest, one abstract method each:

- :meth:`Stage.observe`: what the controller measures, from the simulator's (or a kinematic
  copy's) ``MjData``;
- :meth:`Stage.judge`: the per-step verdict (distance to the goal, clearance, contacts, fall);
  the per-episode verdict (:meth:`Stage.success`) is derived from it;
- :meth:`Stage.expert` and :meth:`Stage.pfnn`: the two controllers, as :class:`Policy`;
- :meth:`Stage.rows`: PFNN training rows from a recorded episode, through the task's named
  :class:`robopfnn.layout.Layout` (:meth:`Stage.layouts`).

:mod:`sim.rollout`, :mod:`sim.datagen` (and its aggregation strategies, :mod:`sim.aggregation`),
:mod:`sim.evaluate`, :mod:`sim.render`, :mod:`sim.deploy` and :mod:`sim.gym_env` are written
once against this seam; ``--robot`` picks the task by name (:mod:`sim.registry`). This module
imports no task and no simulator: the tasks depend on it, never the other way.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar, Generic, Protocol, TypeVar, overload

import numpy as np

from robopfnn.errors import ConfigError
from robopfnn.layout import Layout
from sim.config import DatagenConfig, EpisodeSettings, Mode

if TYPE_CHECKING:
    import mujoco

    from sim.config import EvalConfig, RolloutConfig
    from sim.deploy import PFNNTargetSource
    from sim.scene import Scene
    from sim.scene_file import SceneSpec

DEFAULT_SCENE_SEED = 2_000_004
"""Seed of the built-in default scene of every task (outside the training and evaluation seed
ranges; chosen among the first seeds >= 2,000,000 as one the shipped arm model solves)."""

ObsT = TypeVar("ObsT")
FeatT = TypeVar("FeatT")
"""A task's feature settings of the PFNN input (the arm's ``ArmFeatureConfig``, ...)."""
ExpT = TypeVar("ExpT")
"""A task's expert tuning (the arm's ``ExpertConfig``, ...)."""
ObsT_contra = TypeVar("ObsT_contra", contravariant=True)


class DynamicsRanges(Protocol):
    """What a task draws an episode's dynamics from (:meth:`Task.dynamics_ranges`)."""

    def draw(self, rng: np.random.Generator) -> object: ...


class Policy(Protocol[ObsT_contra]):
    """A controller a rollout can drive: reset at the start, then joint targets each step."""

    def reset(self, obs: ObsT_contra) -> None: ...

    def act(self, obs: ObsT_contra) -> np.ndarray: ...


@dataclass(frozen=True)
class Verdict:
    """The judge's word on one control step.

    Attributes:
        error_m: Distance from what must reach the goal to the goal [m] (the arm's end
            effector; a legged robot's base on the floor).
        clearance_m: Smallest robot-obstacle distance now [m], capped at the feature range.
        obstacle_contact: The robot touches an obstacle.
        floor_contact: A robot part that should not touches the floor.
        self_contact: The robot touches itself.
        fell: The robot has fallen (legged tasks).
    """

    error_m: float
    clearance_m: float
    obstacle_contact: bool
    floor_contact: bool
    self_contact: bool
    fell: bool = False


class Stage(ABC, Generic[ObsT, FeatT, ExpT]):
    """A task bound to one compiled scene: features, judge, controllers and rows.

    Args:
        task: The task.
        scene: The scene.
        model: ``scene`` compiled.
    """

    def __init__(self, task: Task[ObsT, FeatT, ExpT], scene: Scene, model: mujoco.MjModel) -> None:
        self.task = task
        self.scene = scene
        self.model = model

    @abstractmethod
    def observe(self, data: mujoco.MjData, *, full: bool = False) -> ObsT:
        """The observation in ``data`` (after kinematics); ``full``: also the optional
        fields that some models need (costly ones are left out otherwise)."""

    @abstractmethod
    def judge(self, data: mujoco.MjData, obs: ObsT) -> Verdict:
        """The verdict on the state in ``data`` (after a step)."""

    @abstractmethod
    def expert(self, settings: EpisodeSettings, config: ExpT | None = None) -> Policy[ObsT]:
        """The task's expert on this scene (``config``: its tuning, task-specific)."""

    @abstractmethod
    def pfnn(self, model_path: Path | None = None, mode: Mode = "cubic") -> Policy[ObsT]:
        """The PFNN controller of ``model_path`` (default: the shipped model) on this scene.

        Raises:
            RobopfnnError: the file is damaged or made for another robot or layout.
        """

    @abstractmethod
    def rows(
        self,
        observations: Sequence[ObsT],
        labels: Sequence[np.ndarray],
        control_period_s: float,
        features: FeatT,
        commanded: Sequence[np.ndarray] | None = None,
        phases: Sequence[float] | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """PFNN rows ``(X, Y, P)`` of one recorded episode: inputs built from the measured
        ``observations`` (``features``: the task's feature settings), outputs from the
        ``labels`` (target joint angles); ``commanded``: what was actually commanded where it
        differs from the labels; ``phases``: the driving controller's phase at each step,
        for tasks whose phase is a clock (legged: the expert's gait clock; the arm's reach
        phase rises from 0 to 2 pi over the episode and ignores it)."""

    def begin(self, settings: EpisodeSettings) -> None:
        """An episode starts (before its first observation): forget per-episode state such
        as a pose history."""

    def time_limit_s(self, settings: EpisodeSettings) -> float:
        """The episode's time limit [s] (legged tasks scale it with the route's length)."""
        return settings.max_time_s

    def pose_kinematic(
        self, data: mujoco.MjData, q_target: np.ndarray, policy: object, dt: float
    ) -> None:
        """Kinematic mode: put the actuated joints at ``q_target`` [rad] (velocities from the
        change over ``dt`` [s]) and run ``mj_forward``; a floating base is left where it is
        (legged tasks move it by the policy's predicted root velocity)."""
        m = self.model
        jnt = m.actuator_trnid[:, 0]
        qa, va = m.jnt_qposadr[jnt], m.jnt_dofadr[jnt]
        lo, hi = m.jnt_range[jnt, 0], m.jnt_range[jnt, 1]
        q = np.where(m.jnt_limited[jnt].astype(bool), np.clip(q_target, lo, hi), q_target)
        data.qvel[va] = (q - data.qpos[qa]) / dt
        data.qpos[qa] = q
        data.ctrl[:] = q
        import mujoco

        mujoco.mj_forward(m, data)

    def needs_full(self, policy: object) -> bool:
        """Whether ``policy`` needs the optional observation fields (its ``needs_full``)."""
        return bool(getattr(policy, "needs_full", False))

    def success(self, reached: bool, collisions: int, falls: int) -> bool:
        """Per episode: reached the goal, no obstacle contact, no fall."""
        return reached and collisions == 0 and falls == 0

    def frame_overlay(self, policy: object) -> Callable[[mujoco.MjData], np.ndarray] | None:
        """World points ``(K, 3)`` a video draws each frame (the route), or None."""
        return None

    def randomize_dynamics(self, rng: np.random.Generator) -> dict[str, Any]:
        """Draw this episode's dynamics (:meth:`Task.dynamics_ranges`) and change
        :attr:`model` with them; returns what was drawn.

        Raises:
            ConfigError: the task has no dynamics randomisation.
        """
        task = self.task
        raise ConfigError(f"the {task.robot}'s {task.name} task has no dynamics randomisation")

    def camera(self) -> dict[str, Any]:
        """Free-camera placement of videos: ``distance, azimuth, elevation, lookat``."""
        return {}


class Task(ABC, Generic[ObsT, FeatT, ExpT]):
    """A robot doing a job; :meth:`scene` draws a scene, :meth:`stage` binds to one.

    Attributes:
        robot: Robot name (``sim.robot.ROBOTS``).
        name: Task name.
    """

    robot: str = ""
    name: str = ""
    aggregations: ClassVar[tuple[str, ...]] = ("handover", "relabel", "recover")
    """The data-aggregation strategies this task supports (:mod:`sim.aggregation`)."""
    episode_defaults: ClassVar[dict[str, float]] = {}
    """The task's own :class:`sim.config.RolloutConfig` defaults (control period, time
    limit, tolerances), where they differ from the arm's."""

    @abstractmethod
    def scene(self, seed: int, *, start_noise_rad: float = 0.0) -> Scene:
        """The scene of ``seed`` (the same for datagen, evaluation and ``rollout --seed``)."""

    @abstractmethod
    def stage(
        self,
        scene: Scene,
        model: mujoco.MjModel | None = None,
        *,
        style: str | None = None,
        styled: bool = False,
    ) -> Stage[ObsT, FeatT, ExpT]:
        """This task on ``scene`` (compiled here unless ``model`` is given), in ``style``
        (one of :meth:`styles`; None: the task's own behaviour), the PFNN input holding the
        style's one-hot when ``styled`` (a task without styles refuses both,
        :meth:`check_style`)."""

    def styles(self) -> tuple[str, ...]:
        """Names of the task's styles (a gait at a speed class, say), the default first;
        empty for a task without styles."""
        return ()

    def check_style(self, style: str | None, styled: bool = False) -> None:
        """Refuse a style this task does not have.

        Raises:
            ConfigError: ``style`` is not one of :meth:`styles`, or a style is asked of a
                task without styles.
        """
        names = self.styles()
        if (style is not None or styled) and not names:
            raise ConfigError(f"the {self.robot}'s {self.name} task has no styles")
        if style is not None and style not in names:
            raise ConfigError(
                f"unknown {self.robot} style {style!r}; known styles: {', '.join(names)}"
            )

    def parse_styles(self, text: str) -> tuple[str, ...]:
        """Style names from ``"all"`` or a comma list (``"trot-normal,walk-slow"``).

        Raises:
            ConfigError: an unknown or repeated style, an empty list, or a task without styles.
        """
        if text.strip() == "all":
            self.check_style(None, styled=True)
            return self.styles()
        names = [n.strip() for n in text.split(",") if n.strip()]
        if not names:
            raise ConfigError(f"empty style set {text!r}: give 'all' or a comma list of names")
        for n in names:
            self.check_style(n)
        if len(set(names)) != len(names):
            raise ConfigError(f"style set {text!r} names a style twice")
        return tuple(names)

    @abstractmethod
    def layouts(self, features: FeatT | None) -> tuple[Layout, Layout]:
        """The PFNN input and output layouts of this task for feature settings ``features``."""

    def rollout_config(self, **given: float) -> RolloutConfig:
        """Episode settings: the task's defaults, overridden by ``given``."""
        from sim.config import RolloutConfig

        return RolloutConfig(**{**self.defaults(), **given})

    @overload
    def resolve(self, cfg: DatagenConfig) -> DatagenConfig: ...

    @overload
    def resolve(self, cfg: EvalConfig) -> EvalConfig: ...

    def resolve(self, cfg: DatagenConfig | EvalConfig) -> DatagenConfig | EvalConfig:
        """``cfg`` with the defaults this task gives filled in (the episode settings, feature
        and expert settings of data generation, the style count of a styled input), checked
        against what the task has (styles, dynamics randomisation, aggregation strategies).
        The settings objects stay plain data: they never build a task.

        Raises:
            ConfigError: ``cfg`` asks for something this task does not have.
        """
        if not isinstance(cfg, DatagenConfig):
            self.check_style(cfg.style)
            return cfg
        given: dict[str, Any] = {
            **self.datagen_defaults(),
            "features": self.default_features(),
            "expert": self.default_expert_config(),
        }
        filled = {k: v for k, v in given.items() if getattr(cfg, k) is None}
        if cfg.randomize_dynamics and self.dynamics_ranges() is None:
            raise ConfigError(f"the {self.robot}'s {self.name} task has no dynamics randomisation")
        if cfg.user_goal_share and cfg.scene is not None:
            raise ConfigError("--user-goal-share draws its own scenes: give it or --scene")
        if cfg.command_share and not self.takes_commands:
            raise ConfigError(f"the {self.robot}'s {self.name} task takes no velocity commands")
        if cfg.handover_model is not None and cfg.aggregation not in self.aggregations:
            raise ConfigError(
                f"the {self.robot}'s task supports aggregation "
                f"{', '.join(self.aggregations)}, not {cfg.aggregation!r}"
            )
        features: Any = filled.get("features", cfg.features)
        if cfg.styles:
            self.parse_styles(cfg.styles)  # unknown names stop here
            n = len(self.styles())
            if getattr(features, "n_styles", n) != n:
                filled["features"] = replace(features, n_styles=n)
        return replace(cfg, **filled) if filled else cfg

    takes_commands: ClassVar[bool] = False
    """Whether the task's stages are steered by velocity commands (:mod:`sim.steer`; a task
    that says so gives :meth:`command_scene` and stages with ``command_ranges``,
    ``command_guide`` and ``steer``)."""

    takes_goal_moves: ClassVar[bool] = False
    """Whether the task's goal may move during a run (the arm's: its stages have
    ``move_goal`` and :mod:`sim.arm.follow` runs them under a goal timeline)."""

    def command_scene(self, seed: int) -> Scene:
        """An open scene for commanded walking, drawn from ``seed``."""
        raise ConfigError(f"the {self.robot}'s {self.name} task takes no velocity commands")

    def style_names(self, cfg: DatagenConfig) -> tuple[str, ...]:
        """The styles ``cfg``'s episodes draw from (empty: unstyled)."""
        return self.parse_styles(cfg.styles) if cfg.styles else ()

    def flag_settings(self) -> dict[str, tuple[type, dict[str, Any]]]:
        """The settings that ``datagen`` builds from its flags for this task: by
        :class:`sim.config.DatagenConfig` field, the settings class and the values fixed for
        data generation; empty for a task that reads none."""
        return {}

    def default_scene(self) -> Scene:
        """The scene ``rollout`` runs when neither a seed nor a goal is given."""
        return self.scene(DEFAULT_SCENE_SEED)

    def scene_for_goal(
        self, goal_text: str | None, obstacles: int | None, seed: int | None
    ) -> Scene:
        """The scene of a goal given as text (``--goal``) among ``obstacles`` random obstacles
        drawn from ``seed``.

        Raises:
            ConfigError: the task takes no goal, or the goal is malformed, out of reach or
                blocked.
        """
        raise ConfigError(
            f"the {self.robot}'s {self.name} task takes no --goal or --obstacles: its scenes "
            "are drawn from a seed (the scenes datagen and evaluate use)"
        )

    user_goal_obstacles: ClassVar[tuple[int, int]] = (3, 6)
    """Inclusive range of the obstacle count of :meth:`user_goal_scene`."""

    def user_goal_text(self, rng: np.random.Generator) -> str:
        """A goal as a user gives one (``--goal`` text), drawn from ``rng`` over the whole
        region the task's goals may lie in (not from the task's own scene draw).

        Raises:
            ConfigError: the task takes no goal.
        """
        raise ConfigError(f"the {self.robot}'s {self.name} task takes no --goal")

    def user_goal_scene(self, seed: int, *, attempts: int = 20) -> Scene:
        """The scene of a user's goal drawn from ``seed``: :meth:`user_goal_text` among a
        count of obstacles uniform over :attr:`user_goal_obstacles`, drawn round the start and
        the goal as ``rollout --goal G --obstacles K --seed S`` draws them
        (:meth:`scene_for_goal`). A draw the task refuses (out of reach, blocked, no route) is
        replaced by the next from the same stream, ``attempts`` draws in all.

        Raises:
            ConfigError: every draw refused (the last refusal's reason).
        """
        rng = np.random.default_rng([seed, 7])
        lo, hi = self.user_goal_obstacles
        why = ""
        for _ in range(attempts):
            goal, k = self.user_goal_text(rng), int(rng.integers(lo, hi + 1))
            try:
                return self.scene_for_goal(goal, k, seed)
            except ConfigError as exc:
                why = str(exc)
        raise ConfigError(f"seed {seed}: no user goal accepted in {attempts} draws ({why})")

    def scene_from_spec(self, spec: SceneSpec) -> Scene:
        """The scene of a scene file's contents (:mod:`sim.scene_file`), with the defaults the
        file leaves out filled in, checked against what this task can run.

        Raises:
            ConfigError: what is wrong, naming the key.
        """
        raise ConfigError(f"the {self.robot}'s {self.name} task reads no scene files")

    def goal_from_text(self, text: str) -> dict[str, float]:
        """A goal as ``--goal`` gives it, as a scene file's ``[goal]`` keys (x, y, z).

        Raises:
            ConfigError: malformed.
        """
        raise ConfigError(f"the {self.robot}'s {self.name} task takes no --goal")

    def deploy_source(
        self,
        stage: Stage[ObsT, FeatT, ExpT],
        model_path: Path | None,
        *,
        dry_run: bool = False,
        estimator: str | None = None,
    ) -> PFNNTargetSource:
        """The target source ``deploy`` streams on ``stage``: the PFNN of ``model_path`` (None:
        the shipped one) fed the measured state; ``dry_run``: into a mock rig without a real
        base state; ``estimator``: the name of a floating base's state estimator (None: the
        task's default).

        Raises:
            ConfigError: the task cannot be deployed.
        """
        raise ConfigError(f"the {self.robot}'s {self.name} task has no deploy")

    def defaults(self) -> dict[str, float]:
        """The task's own episode settings (:attr:`episode_defaults`)."""
        return dict(self.episode_defaults)

    def default_features(self) -> FeatT | None:
        """The feature settings data generation uses by default."""
        return None

    def mirror_rows(
        self, X: np.ndarray, Y: np.ndarray, P: np.ndarray, features: FeatT
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The left-right mirror images of rows ``(X, Y, P)``.

        Raises:
            ConfigError: the task has no mirror symmetry.
        """
        raise ConfigError(f"the {self.robot}'s {self.name} task has no left-right mirroring")

    def default_expert_config(self) -> ExpT | None:
        """The expert's tuning data generation uses by default."""
        return None

    def dynamics_ranges(self) -> DynamicsRanges | None:
        """What :meth:`Stage.randomize_dynamics` draws from; None: the task has none."""
        return None

    def datagen_defaults(self) -> dict[str, float]:
        """Data generation's episode settings: ``control_period_s``, ``tolerance_m`` and
        ``stop_tolerance_m`` (demonstrations end nearer the goal than rollouts count)."""
        cfg = self.rollout_config()
        return {
            "control_period_s": cfg.control_period_s,
            "tolerance_m": cfg.tolerance_m,
            "stop_tolerance_m": cfg.stop_tolerance_m,
        }


def draw_style(names: Sequence[str], seed: int) -> str:
    """The style of episode ``seed``, uniform over ``names`` (its own stream, so the episode's
    scene and action noise are those of an unstyled run)."""
    rng = np.random.default_rng([seed, 2])
    return str(names[int(rng.integers(len(names)))])
