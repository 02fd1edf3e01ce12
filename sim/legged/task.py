"""The legged robots' task: walk the base to a goal on the floor around obstacles.

Scenes from :func:`sim.legged.scenes.legged_scene_from_seed`, drawn per walker (the
quadruped: 3-6 obstacles taller than a step, start and goal 2-4 m apart; the biped: 3-5
obstacles, 1.5-3 m); the route (:class:`sim.legged.route.FloorRoute`, the footprints
grown by the robot's half-width plus a margin) is built once per scene and shared by the
expert's velocity commands, the PFNN's desired trajectory and the video. Observations
(:class:`LeggedObservation`) hold what a real robot measures: joint encoders, an IMU's
attitude and gyro, the base pose from odometry, the obstacle ray fan and terrain heights, and
the PFNN input built from them (:func:`sim.legged.features.legged_input`). The phase is the
expert's gait clock, exactly (0 at the front-left touchdown).

Judge: the base's distance on the floor to the goal; obstacle contacts; a fall when the trunk's
up axis tilts below the walker's ``fall_up_z`` (quadruped 0.5, biped 0.85), the trunk drops
below 40 % of its standing height, or a body that must stay off the floor touches it (the
quadruped: trunk or a thigh; the biped: anything but the feet).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar, Protocol

import mujoco
import numpy as np

from robopfnn.command.command import CommandRanges
from robopfnn.errors import ConfigError
from robopfnn.geometry import TWO_PI
from robopfnn.layout import Layout
from robopfnn.legged_controller import LeggedPFNNController
from sim.config import EpisodeSettings, Mode
from sim.deploy import BaseStateSource, PFNNTargetSource
from sim.env import GeomClasses
from sim.legged import kernels
from sim.legged.biped_expert import BipedExpert, BipedExpertConfig
from sim.legged.dynamics import DynamicsRanges
from sim.legged.ekf import rig_base_state
from sim.legged.features import (
    BaseHistory,
    LeggedFeatureConfig,
    base_pose,
    foot_contacts,
    legged_feature_groups,
    legged_feature_spec,
    legged_input_layout,
    legged_output_layout,
)
from sim.legged.guide import CommandGuide, FloorGuide
from sim.legged.odometry import StandingBase
from sim.legged.quadruped_expert import (
    LeggedState,
    QuadrupedExpert,
    QuadrupedExpertConfig,
    StateReader,
)
from sim.legged.route import FloorRoute, RouteConfig
from sim.legged.scenes import (
    LeggedScene,
    LeggedSceneConfig,
    compile_legged_scene,
    legged_scene_for_goal,
    legged_scene_from_seed,
    legged_scene_from_spec,
    parse_floor_goal,
    robot_footprint,
)
from sim.legged.stand_up import StandUp
from sim.legged.styles import Style, robot_styles, style_by_name, style_one_hot
from sim.robot import load_model, robot_info
from sim.task import DEFAULT_SCENE_SEED, Stage, Task, Verdict

if TYPE_CHECKING:
    from sim.scene_file import SceneSpec

FALL_HEIGHT_FRACTION = 0.4
"""... or when the trunk is lower than this fraction of its standing height."""
ROUTE_MARGIN_M = 0.10
"""Route clearance beyond the robot's half-width [m]: the legs swing out and pure pursuit cuts
corners, so at 5 cm the expert touched obstacles on 4 of 50 held-out scenes, at 10 cm on none
of those 4."""
SPEED_SHARE = 0.4
"""The time limit allows this share of the walker's top speed along the route (plus
:data:`TIME_SLACK_S`)."""
TIME_SLACK_S = 5.0

LeggedExpertConfig = QuadrupedExpertConfig | BipedExpertConfig
"""The tuning of a legged robot's expert (its walker's)."""

log = logging.getLogger(__name__)


class GaitExpert(Protocol):
    """What the task needs of a gait expert (:class:`QuadrupedExpert`, :class:`BipedExpert`)."""

    dt: float
    kin: Any
    clock: Any
    feet: np.ndarray
    cfg: Any

    @property
    def phase(self) -> float: ...

    def reset(self, q_meas: np.ndarray, phase: float = 0.0) -> None: ...

    def command(self, vx: float, yaw_rate: float) -> None: ...

    def step(self, state: LeggedState) -> np.ndarray: ...


@dataclass(frozen=True)
class Walker:
    """How one legged robot walks: its expert, its control period and its speed limits.

    Attributes:
        make_expert: ``(model, config or None, control_period_s) -> expert``.
        default_config: The expert's default tuning.
        control_period_s: Control period of the expert and the PFNN [s].
        max_speed: Forward speed limit [m/s] (route commands and future trajectory).
        max_yaw_rate: Turn rate limit [rad/s].
        fall_up_z: The robot has fallen when its base's up axis' world z drops below this.
        feet_only: Whether any body but the feet on the floor is a fall (else only the base
            and the thighs).
        scenes: How the robot's scenes are drawn (obstacle count, goal distance, ...).
    """

    make_expert: Callable[[mujoco.MjModel, Any, float], GaitExpert]
    default_config: Callable[[], Any]
    control_period_s: float
    max_speed: float
    max_yaw_rate: float
    fall_up_z: float = 0.5
    feet_only: bool = False
    scenes: LeggedSceneConfig = field(default_factory=LeggedSceneConfig)

    def period_s(self) -> float:
        """The default gait's cycle [s]."""
        return float(self.default_config().gait_spec().period_s)


WALKERS: dict[str, Walker] = {
    # the quadruped's trot walked every tested rate from 25 to 250 Hz; 50 Hz halves the PFNN's
    # cost against the expert's own 100 Hz (bench_quadruped_expert)
    "quadruped": Walker(QuadrupedExpert, QuadrupedExpertConfig, 0.02, 0.25, 1.0),
    # the biped's OP3-style walk was tuned at 125 Hz and walks as well at 50 Hz (speed within
    # 1.1 %, turns 0.27 of 0.3 rad/s, no fall; bench_biped_expert --period 0.02): 50 Hz gives
    # the PFNN 30 steps per 0.6 s cycle at 40 % of the 125 Hz cost
    # the biped's own scenes: the goal 1.5-3 m away among 3-5 obstacles
    "biped": Walker(
        BipedExpert,
        BipedExpertConfig,
        0.02,
        0.12,
        0.3,
        0.85,
        True,
        LeggedSceneConfig(n_obstacles=(3, 5), goal_distance=(1.5, 3.0)),
    ),
}


@dataclass(frozen=True)
class LeggedObservation:
    """What a legged robot measures each control step, and the PFNN input built from it.

    Attributes:
        state: Joints, IMU and odometry (:class:`sim.legged.quadruped_expert.LeggedState`).
        pose: Base pose on the floor ``(x, y, yaw)`` [m, m, rad] (odometry).
        x: The PFNN input (:func:`sim.legged.features.legged_input_layout` order).
        goal_offset: Goal minus base position on the floor, world frame ``(2,)`` [m].
        fan: Obstacle ray distances from the base ``(R,)`` [m].
        contacts: Measured foot contacts ``(F,)`` (labels of the predicted ones).
        root_vel: Measured base velocity ``(forward, left, yaw rate)`` [m/s, rad/s].
    """

    state: LeggedState
    pose: np.ndarray
    x: np.ndarray
    goal_offset: np.ndarray
    fan: np.ndarray
    contacts: np.ndarray
    root_vel: np.ndarray

    @property
    def q(self) -> np.ndarray:
        return self.state.q

    @property
    def point(self) -> np.ndarray:
        """The base on the floor ``(x, y)`` [m]."""
        return self.pose[:2]

    @property
    def goal_error_m(self) -> float:
        return float(np.linalg.norm(self.goal_offset))

    @property
    def clearance_m(self) -> float:
        """Distance from the base centre to the nearest obstacle along the fan [m]."""
        return float(np.min(self.fan)) if len(self.fan) else math.inf


@dataclass(frozen=True)
class _ExpertLimits:
    max_speed: float
    max_accel: float
    stuck_progress_m: float = 0.02


class LeggedExpertPolicy:
    """The gait expert steered by the stage's guide (``guide()``, asked each step): the
    route's velocity command (pure pursuit) or the commands', then the expert's joint
    targets. ``phases`` records the gait clock after each step (the phase the targets belong
    to)."""

    def __init__(self, expert: GaitExpert, guide: Callable[[], FloorGuide]) -> None:
        self.expert = expert
        self.guide = guide
        self.dt = expert.dt
        self.limits = _ExpertLimits(expert.cfg.max_vx, expert.cfg.max_accel)
        self.phases: list[float] = []
        self.stuck_steps: list[int] = []
        self.fallbacks = 0
        self.stuck_window = max(2, round(1.0 / self.dt))

    def reset(self, obs: LeggedObservation) -> None:
        self.expert.reset(obs.q)
        self.phases = []

    def restart(
        self,
        obs: LeggedObservation,
        last_target: np.ndarray | None,
        speed: float,
        phase: float | None = None,
    ) -> None:
        """Take over mid-walk, or label a state another controller reached (relabelling):
        the expert keeps its own commanded feet, command, feedback and clock (it runs
        alongside, fed the measured state; re-seating its feet from the joints each step put
        the gait's tilt compensation and sway into the feet and labelled a different motion,
        0.04-0.1 rad off its own commands); with ``phase`` (the PFNN's), the clock is set so
        that its next step lands on that phase, so labels and phases agree."""
        if phase is not None:
            step = TWO_PI * self.dt / self.expert.clock.spec.period_s
            self.expert.clock.reset((phase - step) % TWO_PI)

    def act(self, obs: LeggedObservation) -> np.ndarray:
        self.expert.command(*self.guide().velocity_command(obs.pose))
        q = self.expert.step(obs.state)
        self.phases.append(self.expert.phase)
        return q


class LeggedPFNNPolicy:
    """The legged PFNN controller as a policy; it starts at the expert's first phase."""

    def __init__(self, controller: LeggedPFNNController, phase0: float) -> None:
        self.controller = controller
        self.phase0 = phase0

    @property
    def phase(self) -> float:
        return self.controller.phase

    def reset(self, obs: LeggedObservation) -> None:
        self.controller.reset(self.phase0)

    def act(self, obs: LeggedObservation) -> np.ndarray:
        return self.controller.step(obs.x, obs.q)


class LeggedStage(Stage[LeggedObservation, LeggedFeatureConfig, LeggedExpertConfig]):
    """The legged walk on one compiled scene, in one style (:mod:`sim.legged.styles`): the
    style sets the expert's gait, the route's limits and the future trajectory's speed, and a
    styled input (``styled``) holds its one-hot; without a style, the walker's own limits."""

    task: LeggedWalkTask

    def __init__(
        self,
        task: LeggedWalkTask,
        scene: LeggedScene,
        model: mujoco.MjModel,
        style: Style | None = None,
        styled: bool = False,
    ) -> None:
        super().__init__(task, scene, model)
        self.legged_scene = scene
        self.info = robot_info(task.robot)
        self.spec = legged_feature_spec(model, self.info)
        self._measure = StateReader(model, self.info.base_body)
        self.style = style
        self.half_width = robot_footprint(model, self.info).half_width
        self.walker = walker = task.walker
        self.max_speed = walker.max_speed if style is None else style.max_speed
        self.max_yaw_rate = walker.max_yaw_rate if style is None else style.max_yaw_rate
        self._base_features = task.features
        self._set_features(task.features, styled)
        self.route = FloorRoute(
            scene,
            self.half_width,
            ROUTE_MARGIN_M,
            config=RouteConfig(max_speed=self.max_speed, max_yaw_rate=self.max_yaw_rate),
        )
        self.guide: FloorGuide = self.route
        self.goal_xy = np.asarray(scene.goal[:2], dtype=float)
        self.classes = GeomClasses(model)
        self._feet = frozenset(self.spec.foot_geoms)
        self._fallen_geoms = _fall_geoms(model, self.info.base_body, self._feet, walker.feet_only)
        self._kind = _contact_kinds(self.classes, self._feet, self._fallen_geoms)
        self.standing_z = _standing_height(model, self.spec.base_body)
        self.history = BaseHistory(0.02, self.features.window_s)

    def _set_features(self, base: LeggedFeatureConfig, styled: bool) -> None:
        """Features of this style: the future at its speed and turn rate; with ``styled``,
        the one-hot of every style of the robot (the style must then be given)."""
        styles = robot_styles(self.task.robot)
        if styled and (not styles or self.style is None):
            raise ConfigError(f"a styled {self.task.robot} input needs a style")
        self.features = replace(
            base,
            nominal_speed=self.max_speed,
            max_yaw_rate=self.max_yaw_rate,
            n_styles=len(styles) if styled else 0,
        )
        self._style_w = (
            style_one_hot(self.task.robot, self.style.name, self.features.n_samples)
            if styled and self.style is not None
            else None
        )
        self._input_names = legged_input_layout(self.spec.n_joints, self.features).names

    def period_s(self) -> float:
        """The cycle of this stage's gait [s]."""
        if self.style is None:
            return self.walker.period_s()
        return float(self.style.expert_config(self.walker.default_config()).gait_spec().period_s)

    def begin(self, settings: EpisodeSettings) -> None:
        self.history = BaseHistory(settings.control_period_s, self.features.window_s)

    def steer(self, guide: FloorGuide | None) -> None:
        """Steer by ``guide`` (a :class:`sim.legged.guide.CommandGuide`) from now on: the
        future trajectory and the expert's commands come from it; None: the route again.
        Policies made after this follow it."""
        self.guide = self.route if guide is None else guide

    def command_ranges(self, config: Any = None) -> CommandRanges:
        """The commands this stage's expert walks well: its speed, backward and turn limits
        in this style (``config``: the expert's tuning, default the walker's), no sideways
        step (neither gait takes one). A run walks one style (``play --style``): the only
        style a command may name is the stage's own, so a timeline that switches styles is
        refused rather than silently walked in one."""
        cfg = config or self.walker.default_config()
        if self.style is not None:
            cfg = self.style.expert_config(cfg)
        return CommandRanges(
            max_vx=float(cfg.max_vx),
            max_vx_back=float(cfg.max_vx_back),
            max_yaw_rate=float(cfg.max_yaw_rate),
            turn_slowdown=float(getattr(cfg, "turn_slowdown", 0.0)),
            styles=() if self.style is None else (self.style.name,),
        )

    def command_guide(self, control_period_s: float) -> CommandGuide:
        """A command guide with this stage's future samples and limits."""
        f = self.features
        return CommandGuide(f.n_future, f.sample_dt, control_period_s, self.max_speed,
                            self.max_yaw_rate)  # fmt: skip

    def time_limit_s(self, settings: EpisodeSettings) -> float:
        length = self.route.length(self._start_xy())
        if not math.isfinite(length):
            length = float(np.linalg.norm(self.goal_xy - self._start_xy()))
        speed = SPEED_SHARE * self.max_speed
        return max(settings.max_time_s, length / speed + TIME_SLACK_S)

    def _start_xy(self) -> np.ndarray:
        return np.asarray(self.legged_scene.start[:2])

    def observe(self, data: mujoco.MjData, *, full: bool = False) -> LeggedObservation:
        pose = base_pose(data, self.spec)
        self.history.push(pose)
        groups = legged_feature_groups(
            self.model, data, self.spec, self.history, self.guide, self.features, self._style_w
        )
        return LeggedObservation(
            state=self._measure(data),
            pose=pose,
            x=np.concatenate([groups[name] for name in self._input_names]),
            goal_offset=self.goal_xy - pose[:2],
            fan=groups["obst_fan"],
            contacts=foot_contacts(data, self.spec).astype(float),
            root_vel=groups["base_vel"],
        )

    def randomize_dynamics(self, rng: np.random.Generator) -> dict[str, Any]:
        change = self.task.dynamics_ranges().draw(rng)
        change.apply(self.model, self.spec.base_body)
        return change.to_json()

    def judge(self, data: mujoco.MjData, obs: LeggedObservation) -> Verdict:
        if kernels.AVAILABLE:
            con = data.contact
            flags = kernels.contact_flags(con.geom1, con.geom2, con.dist, self._kind)
            selfc = bool(flags & kernels.SELF_CONTACT)
            obstacle = bool(flags & kernels.OBSTACLE_CONTACT)
            floor = bool(flags & kernels.FLOOR_CONTACT)
            fallen = bool(flags & kernels.FALLEN)
        else:
            obstacle, floor, selfc, fallen = self._contacts_numpy(data)
        b = self.spec.base_body
        up_z = float(data.xmat[b][8])
        low = float(data.xpos[b][2]) < FALL_HEIGHT_FRACTION * self.standing_z
        return Verdict(
            error_m=obs.goal_error_m,
            clearance_m=obs.clearance_m,
            obstacle_contact=obstacle,
            floor_contact=floor,
            self_contact=selfc,
            fell=bool(fallen or up_z < self.walker.fall_up_z or low),
        )

    def _contacts_numpy(self, data: mujoco.MjData) -> tuple[bool, bool, bool, bool]:
        """Obstacle, floor, self contact and a fall geom on the floor, in Python (the
        reference of :func:`sim.legged.kernels.contact_flags`)."""
        obstacle = floor = selfc = fallen = False
        is_robot, is_obst, is_floor = (
            self.classes.is_robot,
            self.classes.is_obstacle,
            self.classes.is_floor,
        )
        for i in range(data.ncon):
            c = data.contact[i]
            if c.dist > 0:
                continue
            g1, g2 = int(c.geom1), int(c.geom2)
            if is_robot[g1] and is_robot[g2]:
                selfc = True
            elif is_robot[g1] or is_robot[g2]:
                mine, other = (g1, g2) if is_robot[g1] else (g2, g1)
                if is_obst[other]:
                    obstacle = True
                elif is_floor[other] and mine not in self._feet:
                    floor = True
                    fallen = fallen or mine in self._fallen_geoms
        return obstacle, floor, selfc, fallen

    def expert(self, settings: EpisodeSettings, config: Any = None) -> LeggedExpertPolicy:
        if self.style is not None:
            config = self.style.expert_config(config or self.walker.default_config())
        expert = self.walker.make_expert(self.model, config, settings.control_period_s)
        return LeggedExpertPolicy(expert, lambda: self.guide)

    def pfnn(self, model_path: Path | None = None, mode: Mode = "cubic") -> LeggedPFNNPolicy:
        from robopfnn.models import default_model_path
        from robopfnn.pfnn.modelfile import load_model as load_pfnn
        from robopfnn.pfnn.runtime import PFNNRuntime
        from sim.robot import actuated_joint_names

        path = default_model_path(self.task.robot) if model_path is None else Path(model_path)
        pfnn = load_pfnn(path, robot=self.task.robot, joint_names=actuated_joint_names(self.model))
        styled = "traj_style" in pfnn.input_layout.names
        default = self._default_style()
        if not styled and self.style is not None and self.style != default:
            raise ConfigError(
                f"model {path} has no style input: it walks the "
                f"{default.name if default else 'default'} only, not {self.style.name!r}"
            )
        if styled != bool(self.features.n_styles):
            if styled and self.style is None:
                self.style = self._default_style()
            self._set_features(self._base_features, styled)  # the input the model reads
        lay_in, lay_out = self.task.layouts(self.features)
        ctrl = LeggedPFNNController(
            PFNNRuntime(pfnn, mode=mode), pfnn.input_layout, pfnn.output_layout, lay_in, lay_out
        )
        step = TWO_PI * pfnn.control_period_s / self.period_s()
        return LeggedPFNNPolicy(ctrl, step)

    def _default_style(self) -> Style | None:
        styles = robot_styles(self.task.robot)
        return styles[0] if styles else None

    def rows(
        self,
        observations: Sequence[LeggedObservation],
        labels: Sequence[np.ndarray],
        control_period_s: float,
        features: Any,
        commanded: Sequence[np.ndarray] | None = None,
        phases: Sequence[float] | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Legged rows: the measured input, outputs ``[label - q, phase_delta, contacts,
        root_vel]`` with the contacts and velocity measured after the step, phase the
        expert's clock (``phases``)."""
        if phases is None or len(phases) != len(observations):
            raise ConfigError("legged rows need the driving controller's phase of every step")
        T = len(observations)
        n = len(observations[0].q)
        X = np.stack([o.x for o in observations]).astype(np.float32)
        nxt = [*observations[1:], observations[-1]]
        P = np.asarray(phases, dtype=float) % TWO_PI
        dp = np.diff(np.unwrap(P), append=np.nan)
        dp[-1] = dp[-2] if T > 1 else 0.0
        Y = np.concatenate(
            [
                np.stack([lab - o.q for lab, o in zip(labels, observations, strict=True)]),
                dp[:, None],
                np.stack([o.contacts for o in nxt]),
                np.stack([o.root_vel for o in nxt]),
            ],
            axis=1,
        ).astype(np.float32)
        assert Y.shape[1] == n + 1 + len(self.spec.foot_geoms) + 3
        return X, Y, P.astype(np.float32)

    def pose_kinematic(
        self, data: mujoco.MjData, q_target: np.ndarray, policy: object, dt: float
    ) -> None:
        """Joints at their targets; the base moved on the floor by the PFNN's predicted root
        velocity (forward, left, yaw rate) at its standing height, level (the expert, which
        predicts none, is refused)."""
        ctrl = getattr(policy, "controller", None)
        if not isinstance(ctrl, LeggedPFNNController):
            raise ConfigError("kinematic mode needs the PFNN (its predicted root velocity)")
        m, b = self.model, self.spec.base_body
        adr = int(m.jnt_qposadr[m.body_jntadr[b]])
        x, y, yaw = base_pose(data, self.spec)
        vf, vl, wz = ctrl.root_vel
        c, s = math.cos(yaw), math.sin(yaw)
        yaw += wz * dt
        data.qpos[adr : adr + 3] = [x + (c * vf - s * vl) * dt, y + (s * vf + c * vl) * dt,
                                    self.standing_z]  # fmt: skip
        data.qpos[adr + 3 : adr + 7] = [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]
        super().pose_kinematic(data, q_target, policy, dt)

    def frame_overlay(self, policy: object) -> Callable[[mujoco.MjData], np.ndarray] | None:
        """The route from the base, just above the floor."""
        b = self.spec.base_body
        route = self.guide

        def points(data: mujoco.MjData) -> np.ndarray:
            pts = route.path(np.asarray(data.xpos[b][:2]))
            return np.column_stack([pts, np.full(len(pts), 0.01)])

        return points

    def camera(self) -> dict[str, Any]:
        # from high above, so the obstacles (up to 0.5 m tall) do not hide the robot
        return {"track_body": self.info.base_body, "distance": 2.2, "elevation": -65.0}


def _contact_kinds(
    classes: GeomClasses, feet: frozenset[int], fallen: frozenset[int]
) -> np.ndarray:
    """Per geom, its class bits for :func:`sim.legged.kernels.contact_flags` ``(ngeom,)``."""
    kind = (
        classes.is_robot * kernels.ROBOT
        + classes.is_obstacle * kernels.OBSTACLE
        + classes.is_floor * kernels.FLOOR
    ).astype(np.int64)
    kind[list(feet)] |= kernels.FOOT
    kind[list(fallen)] |= kernels.FALL
    return kind


def _fall_geoms(
    model: mujoco.MjModel, base_body: str, feet: frozenset[int], feet_only: bool
) -> frozenset[int]:
    """Robot geoms whose touching the floor is a fall: every one but the feet
    (``feet_only``), or those of the trunk and the thighs."""
    out = set()
    for g in range(model.ngeom):
        body = int(model.geom_bodyid[g])
        if body == 0 or g in feet:
            continue
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, body) or ""
        if feet_only or name == base_body or "thigh" in name:
            out.add(g)
    return frozenset(out)


def _standing_height(model: mujoco.MjModel, base: int) -> float:
    """Height of the base at the ``home`` keyframe [m]."""
    data = mujoco.MjData(model)
    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "home")
    if key >= 0:
        mujoco.mj_resetDataKeyframe(model, data, key)
    mujoco.mj_kinematics(model, data)
    return float(data.xpos[base][2])


@cache
def _legged_sizes(robot: str) -> tuple[int, int]:
    """(actuated joints, feet) of the robot, compiled once (the layouts are asked for every
    datagen episode)."""
    return int(load_model(robot).nu), len(robot_info(robot).foot_geoms)


class LeggedWalkTask(Task[LeggedObservation, LeggedFeatureConfig, LeggedExpertConfig]):
    """A legged robot walking to a goal around obstacles."""

    name = "walk"
    # the reach's handover and recovery rephase the expert's part to end a cycle at the goal;
    # a gait clock runs on, so only relabelling applies
    aggregations: ClassVar[tuple[str, ...]] = ("relabel",)
    takes_commands: ClassVar[bool] = True
    episode_defaults: ClassVar[dict[str, float]] = {
        "max_time_s": 20.0,
        "tolerance_m": 0.15,
        "stop_tolerance_m": 0.15,
    }

    def __init__(
        self,
        robot: str = "quadruped",
        scene_config: LeggedSceneConfig | None = None,
        dynamics: DynamicsRanges | None = None,
    ) -> None:
        """``scene_config``: how scenes are drawn (default: the walker's, flat floor); a given
        one keeps its own terrain and counts, at the task's route margin.
        ``dynamics``: what :meth:`LeggedStage.randomize_dynamics` draws from (default: the
        span of the robustness conditions)."""
        if robot not in WALKERS:
            raise ConfigError(f"no walker for robot {robot!r}; walkers: {', '.join(WALKERS)}")
        self.robot = robot
        self.walker = WALKERS[robot]
        self.features = LeggedFeatureConfig(
            nominal_speed=self.walker.max_speed, max_yaw_rate=self.walker.max_yaw_rate
        )
        self._dynamics = dynamics or DynamicsRanges()
        # every scene has a route at the task's margin
        self.scene_config = replace(
            scene_config or self.walker.scenes, route_margin_m=ROUTE_MARGIN_M
        )

    def defaults(self) -> dict[str, float]:
        return {**self.episode_defaults, "control_period_s": self.walker.control_period_s}

    def scene(self, seed: int, *, start_noise_rad: float = 0.0) -> LeggedScene:
        return legged_scene_from_seed(self.robot, seed, self.scene_config)

    def command_scene(self, seed: int) -> LeggedScene:
        """An open floor for commanded walking (no obstacles; the goal, which no one walks
        to, 3 m ahead), the start drawn from ``seed``."""
        return legged_scene_for_goal(
            self.robot, (3.0, 0.0), obstacles=0, seed=seed, config=self.scene_config,
            default_seed=seed,
        )  # fmt: skip

    def scene_from_spec(self, spec: SceneSpec) -> LeggedScene:
        return legged_scene_from_spec(spec, self.scene_config)

    def goal_from_text(self, text: str) -> dict[str, float]:
        x, y = parse_floor_goal(text)
        return {"x": x, "y": y}

    user_goal_obstacles: ClassVar[tuple[int, int]] = (3, 5)
    user_goal_distance_m: ClassVar[tuple[float, float]] = (1.5, 4.0)
    """Range of a user goal's distance from the start (:meth:`user_goal_text`) [m]."""

    def user_goal_text(self, rng: np.random.Generator) -> str:
        """A place on the floor uniform over directions, at a distance from the start at the
        origin uniform by area over :attr:`user_goal_distance_m`."""
        ang = rng.uniform(-math.pi, math.pi)
        lo, hi = self.user_goal_distance_m
        d = math.sqrt(rng.uniform(lo**2, hi**2))
        return f"{d * math.cos(ang):.4f},{d * math.sin(ang):.4f}"

    def scene_for_goal(
        self, goal_text: str | None, obstacles: int | None, seed: int | None
    ) -> LeggedScene:
        """``--goal X,Y`` on the floor: among the obstacles of the scene of ``seed`` (default:
        the default scene's), or among ``obstacles`` drawn round the start and the goal."""
        if goal_text is None:
            if obstacles is not None:
                raise ConfigError("--obstacles places obstacles round a goal: it needs --goal X,Y")
            return self.scene(DEFAULT_SCENE_SEED if seed is None else seed)
        return legged_scene_for_goal(
            self.robot,
            parse_floor_goal(goal_text),
            obstacles=obstacles,
            seed=seed,
            config=self.scene_config,
            default_seed=DEFAULT_SCENE_SEED,
        )

    def stage(
        self,
        scene: Any,
        model: mujoco.MjModel | None = None,
        *,
        style: str | None = None,
        styled: bool = False,
    ) -> LeggedStage:
        """The walk on ``scene`` in ``style`` (a name of :data:`sim.legged.styles.STYLES`;
        None: the walker's own limits, as an unstyled model was trained), its input with the
        style one-hot when ``styled``."""
        if not isinstance(scene, LeggedScene):
            raise ConfigError(f"the {self.robot}'s walk needs a legged scene, got {scene!r}")
        self.check_style(style, styled)
        st = None if style is None else style_by_name(self.robot, style)
        if styled and st is None:
            st = robot_styles(self.robot)[0] if robot_styles(self.robot) else None
        return LeggedStage(
            self, scene, model if model is not None else compile_legged_scene(scene), st, styled
        )

    def styles(self) -> tuple[str, ...]:
        return tuple(st.name for st in robot_styles(self.robot))

    def deploy_source(
        self,
        stage: Stage[LeggedObservation, LeggedFeatureConfig, LeggedExpertConfig],
        model_path: Path | None,
        *,
        dry_run: bool = False,
        estimator: str | None = None,
    ) -> PFNNTargetSource:
        """The PFNN after a stand-up: the servos are limp until the bus is configured, so the
        robot first ramps to the scene's start pose (:class:`StandUp`); its base state from
        the rig's IMU and leg kinematics by ``estimator`` (:func:`sim.legged.ekf.rig_base_state`:
        ``"ekf"``, ``"odometry"``; None: the default; the IMU is connected once the bus is
        open), or, in a dry run, held at the scene's start (:class:`StandingBase`)."""
        dt = self.rollout_config().control_period_s
        stand = StandUp(np.asarray(stage.scene.q_start, dtype=float), dt)
        log.info("standing up to the start pose for %.1f s before the PFNN walks", stand.ticks * dt)
        policy = stage.pfnn(model_path)
        if dry_run:
            log.warning("dry run of a legged robot: its base is held at the scene's start pose")
            base: BaseStateSource = StandingBase(stage.model)
        else:
            base = rig_base_state(stage, policy, estimator)
        return PFNNTargetSource(stage, policy, base_state=base, stand_up=stand)

    def layouts(self, features: Any) -> tuple[Layout, Layout]:
        cfg: LeggedFeatureConfig = features or self.features
        n_joints, n_feet = _legged_sizes(self.robot)
        return legged_input_layout(n_joints, cfg), legged_output_layout(n_joints, n_feet)

    def default_features(self) -> LeggedFeatureConfig:
        return self.features

    def mirror_rows(
        self, X: np.ndarray, Y: np.ndarray, P: np.ndarray, features: Any
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        from sim.legged.mirror import Mirror

        lay_in, lay_out = self.layouts(features)
        base = self.walker.default_config()
        gaits = [s.expert_config(base).gait_spec() for s in robot_styles(self.robot)]
        mirror = Mirror(
            load_model(self.robot),
            robot_info(self.robot).foot_geoms,
            features or self.features,
            base.gait_spec(),
            lay_in,
            lay_out,
            style_gaits=gaits if "traj_style" in lay_in.names else None,
        )
        out = mirror.rows(X, Y, P)
        return out[0].astype(X.dtype), out[1].astype(Y.dtype), out[2].astype(P.dtype)

    def dynamics_ranges(self) -> DynamicsRanges:
        return self._dynamics

    def default_expert_config(self) -> LeggedExpertConfig:
        return self.walker.default_config()

    def datagen_defaults(self) -> dict[str, float]:
        return {**super().datagen_defaults(), "stop_tolerance_m": 0.10}


def quadruped_task() -> LeggedWalkTask:
    """The quadruped walking to a goal (the registry's ``quadruped``)."""
    return LeggedWalkTask("quadruped")


def biped_task() -> LeggedWalkTask:
    """The biped walking to a goal (the registry's ``biped``)."""
    return LeggedWalkTask("biped")
