"""The goal-directed PFNN controller for the arm (numpy only).

Every control step the controller builds the PFNN input from the *measured* robot state and
the environment features, runs the network at the current phase, and returns joint position
targets; the phase then advances by the network's predicted increment. Because the input is
rebuilt from measurement every step, prediction errors are corrected in closed loop.

Input vector (``arm_input_layout``), all positions in the robot base frame [m]:

- ``q``, ``dq``: measured joint angles [rad] and velocities [rad/s], actuator order;
- ``last_target``: the controller's own previous joint targets minus the measured angles [rad]
  (zero at the start): with position servos the target leads the measured angle, and the lead
  is the servo's state that measurement alone does not show;
- ``ee_pos``: end-effector position;
- ``goal_offset``: goal minus end effector;
- ``traj_past``: the end effector's last ``n_samples`` positions, every ``stride`` control
  steps (about 1 s), relative to the current end effector;
- ``traj_future`` (or ``guide_future``): the desired future trajectory, ``n_samples`` points
  every ``stride`` steps at ``nominal_speed``, stopping at the goal (the arm's counterpart of
  the original's gamepad-blended future trajectory). With ``guide="straight"`` the points lie
  on the straight path to the goal (:func:`future_trajectory`); with ``guide="field"`` they
  come from a route around the obstacles that the caller passes in as a :data:`FutureFn`
  (``sim.arm.guide.GuideField.future``), and the group is named ``guide_future`` so a model file
  says which one it was trained with;
- ``obst_dist``, ``obst_dir``: per link, distance [m] and unit direction to the nearest obstacle;
- ``obst_point`` (models built with ``link_points``): per link, the link's point nearest to
  that obstacle. Distance and direction alone do not say *where* along a long link (upper arm,
  forearm) the obstacle is, and so not which joints move that part of the link away from it.
- ``obst_jac`` (models built with ``link_jacobian``, as the shipped one is): per
  link, the gradient of that distance with respect to the joint angles [m/rad]: which joint
  motions open or close each gap (zero rows for links out of feature range);
- ``goal_posture`` (models built with ``goal_posture``): a collision-free joint posture at the
  goal minus the measured angles [rad] (set per reach, :meth:`ArmInputBuilder.set_goal_posture`).

Output vector (``arm_output_layout``): ``dq_target`` (joint target minus measured angle [rad],
a small increment) and ``phase_delta`` (phase increment per control step [rad]).

**Phase of the arm**: one reach is one cycle. Demonstrations are labelled with a phase that
rises linearly from 0 at the start of a reach to 2*pi when the goal is reached; at run time the
phase starts at 0 and advances by the predicted increment, wrapping at 2*pi (the phase
function is cyclic, so a reach that takes longer than predicted simply begins a new cycle,
which again drives towards the goal). Measured alternatives did worse on the held-out scenes
(``docs/training.md``): holding the phase at 2*pi instead of wrapping, and a phase measured
as the reach's progress (the fraction of the start distance covered), retrained on such
labels; a stalled reach keeps a measured phase where it is, while a wrapping one retries.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal, Protocol

import numpy as np

from robopfnn.errors import ConfigError, ModelMismatchError
from robopfnn.geometry import TWO_PI, wrap_angle
from robopfnn.layout import Layout
from robopfnn.params import param


@dataclass(frozen=True)
class ArmFeatureConfig:
    """How the trajectory part of the input is sampled.

    Attributes:
        n_samples: Past and future trajectory samples each.
        stride: Control steps between samples.
        nominal_speed: Speed of the desired future trajectory [m/s].
        guide: Where the desired future trajectory comes from: ``"straight"`` (the straight
            path to the goal) or ``"field"`` (an obstacle-aware route passed in by the caller).
        link_points: Whether the input has the per-link nearest points (``obst_point``).
        link_jacobian: Whether the input has, per link, the gradient of its obstacle distance
            with respect to the joints (``obst_jac``, ``n_links x n_joints``): which joint
            motions open or close each gap.
        goal_posture: Whether the input has the gap to a collision-free goal posture
            (``goal_posture``: that posture minus the measured joint angles), set per reach
            with :meth:`ArmInputBuilder.set_goal_posture`.
    """

    n_samples: int = 6
    stride: int = 4
    nominal_speed: float = 0.15
    guide: Literal["straight", "field"] = "straight"
    link_points: bool = param(
        False, "add each link's point nearest to its nearest obstacle to the PFNN input"
    )
    goal_posture: bool = param(
        False, "add the gap to the scene's collision-free goal posture to the PFNN input"
    )
    link_jacobian: bool = param(
        False, "add each link's obstacle-distance gradient in joint space to the PFNN input"
    )

    @property
    def future_group(self) -> str:
        """Name of the future-trajectory input group for this guide."""
        return "guide_future" if self.guide == "field" else "traj_future"


FutureFn = Callable[[np.ndarray, np.ndarray, float, ArmFeatureConfig], np.ndarray]
"""``(ee_pos (3,), goal_offset (3,), dt [s], cfg) -> (n_samples, 3)`` future points relative
to the end effector, base frame [m] (:func:`future_trajectory` is the straight one)."""


def feature_config_for(layout: Layout) -> ArmFeatureConfig:
    """The feature settings a model's input layout was built with (default sampling; the
    guide from the future group's name, link points from the ``obst_point`` group)."""
    guide: Literal["straight", "field"] = "field" if "guide_future" in layout.names else "straight"
    return ArmFeatureConfig(
        guide=guide,
        link_points="obst_point" in layout.names,
        goal_posture="goal_posture" in layout.names,
        link_jacobian="obst_jac" in layout.names,
    )


@dataclass(frozen=True)
class ArmControllerConfig:
    """Run-time limits of the controller.

    Attributes:
        max_step_rad: Largest joint target increment over the measured angle [rad].
        max_phase_step: Largest phase increment per step [rad].
    """

    max_step_rad: float = 0.25
    max_phase_step: float = 0.5


@dataclass(frozen=True)
class ArmObservation:
    """What the controller measures each step (sim: from MjData; rig: servos + kinematic copy).

    Attributes:
        q: ``(n,)`` joint angles [rad].
        dq: ``(n,)`` joint velocities [rad/s].
        ee_pos: ``(3,)`` end effector in the base frame [m].
        goal_offset: ``(3,)`` goal minus end effector in the base frame [m].
        obst_dist: ``(L,)`` nearest-obstacle distance per link [m].
        obst_dir: ``(L, 3)`` unit direction to it per link, base frame.
        obst_point: ``(L, 3)`` the link's point nearest to it, base frame [m] (needed by
            models with ``link_points``; None where the caller does not measure it).
        obst_jac: ``(L, n)`` per link, the gradient of its distance with respect to the joint
            angles [m/rad] (zero rows for links out of feature range; needed by models with
            ``link_jacobian``).
    """

    q: np.ndarray
    dq: np.ndarray
    ee_pos: np.ndarray
    goal_offset: np.ndarray
    obst_dist: np.ndarray
    obst_dir: np.ndarray
    obst_point: np.ndarray | None = None
    obst_jac: np.ndarray | None = None

    @property
    def point(self) -> np.ndarray:
        """The point that must reach the goal: the end effector ``(3,)`` [m]."""
        return self.ee_pos

    @property
    def goal_error_m(self) -> float:
        """Distance from the end effector to the goal [m]."""
        return float(np.linalg.norm(self.goal_offset))

    @property
    def clearance_m(self) -> float:
        """Smallest link-obstacle distance [m] (capped at the feature range)."""
        return float(np.min(self.obst_dist)) if len(self.obst_dist) else np.inf


def arm_input_layout(n_joints: int, n_links: int, cfg: ArmFeatureConfig | None = None) -> Layout:
    """Named groups of the arm PFNN input."""
    cfg = cfg or ArmFeatureConfig()
    groups: list[tuple[str, int] | tuple[str, int, float]] = [
        ("q", n_joints),
        ("dq", n_joints),
        ("last_target", n_joints),
        ("ee_pos", 3),
        ("goal_offset", 3, 2.0),
        ("traj_past", 3 * cfg.n_samples),
        (cfg.future_group, 3 * cfg.n_samples),
        ("obst_dist", n_links, 2.0),
        ("obst_dir", 3 * n_links),
    ]
    if cfg.link_points:
        groups.append(("obst_point", 3 * n_links))
    if cfg.goal_posture:
        groups.append(("goal_posture", n_joints))
    if cfg.link_jacobian:
        groups.append(("obst_jac", n_links * n_joints))
    return Layout.of(*groups)


def arm_output_layout(n_joints: int) -> Layout:
    """Named groups of the arm PFNN output."""
    return Layout.of(("dq_target", n_joints), ("phase_delta", 1))


def arc_direction(ee: np.ndarray, goal: np.ndarray) -> tuple[np.ndarray, float]:
    """Unit direction ``(3,)`` and length [m] of the path from ``ee`` to ``goal`` (base frame).

    The path is straight in cylindrical coordinates about the base's vertical axis (azimuth,
    radius and height change linearly), so reaches to the far side swing around the base
    instead of cutting through it; for goals at the same azimuth it is the straight line.
    """
    r0 = float(np.hypot(ee[0], ee[1]))
    r1 = float(np.hypot(goal[0], goal[1]))
    if r0 < 1e-6 or r1 < 1e-6:
        d = goal - ee
        n = float(np.linalg.norm(d))
        return (d / n if n > 1e-12 else np.zeros(3)), n
    phi0 = float(np.arctan2(ee[1], ee[0]))
    dphi = wrap_angle(float(np.arctan2(goal[1], goal[0]) - phi0))
    e_r = np.array([np.cos(phi0), np.sin(phi0), 0.0])
    e_phi = np.array([-np.sin(phi0), np.cos(phi0), 0.0])
    d = (r1 - r0) * e_r + 0.5 * (r0 + r1) * dphi * e_phi + np.array([0.0, 0.0, goal[2] - ee[2]])
    n = float(np.linalg.norm(d))
    return (d / n if n > 1e-12 else np.zeros(3)), n


def future_trajectory(
    ee_pos: np.ndarray, goal_offset: np.ndarray, dt: float, cfg: ArmFeatureConfig
) -> np.ndarray:
    """Desired future end-effector points relative to now, ``(n_samples, 3)`` [m].

    Points along :func:`arc_direction` at ``nominal_speed``, never beyond the goal.
    """
    direction, length = arc_direction(ee_pos, ee_pos + goal_offset)
    if length < 1e-9:
        return np.zeros((cfg.n_samples, 3))
    t = dt * cfg.stride * np.arange(1, cfg.n_samples + 1)
    reach = np.minimum(length, cfg.nominal_speed * t)
    pts = direction[None, :] * reach[:, None]
    # the last points land on the goal, not on the tangent's extension
    at_goal = cfg.nominal_speed * t >= length
    pts[at_goal] = goal_offset
    return pts


class ArmInputBuilder:
    """Builds input vectors step by step, keeping the end-effector history it needs.

    Args:
        n_joints: Number of actuated joints.
        n_links: Number of links with obstacle features.
        control_period_s: Control period [s].
        cfg: Trajectory sampling.
        future_fn: Desired future trajectory; required when ``cfg.guide == "field"``, default
            :func:`future_trajectory` otherwise.

    Raises:
        ConfigError: a field guide without ``future_fn``.
    """

    def __init__(
        self,
        n_joints: int,
        n_links: int,
        control_period_s: float,
        cfg: ArmFeatureConfig | None = None,
        future_fn: FutureFn | None = None,
    ) -> None:
        self.cfg = cfg or ArmFeatureConfig()
        if future_fn is None and self.cfg.guide == "field":
            raise ConfigError(
                "a 'field' guide needs its future_fn (sim.arm.guide.GuideField.future)"
            )
        self.future_fn: FutureFn = future_fn or future_trajectory
        self.n_joints = n_joints
        self.n_links = n_links
        self.dt = control_period_s
        self.layout = arm_input_layout(n_joints, n_links, self.cfg)
        self._hist_len = self.cfg.n_samples * self.cfg.stride + 1
        self._hist = np.zeros((self._hist_len, 3))
        self._count = 0
        self._last: np.ndarray | None = None
        self._goal_q: np.ndarray | None = None
        self._x = np.zeros(self.layout.size)
        self._sl = self.layout.slices()

    def reset(self) -> None:
        """Forget the history (start of an episode: the arm is taken to be at rest)."""
        self._count = 0
        self._last = None

    def set_goal_posture(self, q_goal: np.ndarray) -> None:
        """The collision-free joint angles ``(n,)`` at the goal for this reach [rad]."""
        q_goal = np.asarray(q_goal, dtype=float)
        if q_goal.shape != (self.n_joints,):
            raise ConfigError(
                f"goal posture must have {self.n_joints} joint angles, got shape {q_goal.shape}"
            )
        self._goal_q = q_goal.copy()

    def set_future_fn(self, future_fn: FutureFn) -> None:
        """A new desired future trajectory (a moved goal's guide); the history stays."""
        self.future_fn = future_fn

    def set_last_target(self, q_target: np.ndarray) -> None:
        """Record the joint targets commanded after this step (the next input holds them)."""
        self._last = np.array(q_target, dtype=float)

    def build(self, obs: ArmObservation) -> np.ndarray:
        """Input vector ``(nx,)`` for this step (a view of an internal buffer; copy to keep)."""
        if self._count == 0:
            self._hist[:] = obs.ee_pos
        else:
            self._hist = np.roll(self._hist, -1, axis=0)
            self._hist[-1] = obs.ee_pos
        self._count += 1
        c, sl, x = self.cfg, self._sl, self._x
        idx = self._hist_len - 1 - c.stride * np.arange(c.n_samples, 0, -1)
        x[sl["q"]] = obs.q
        x[sl["dq"]] = obs.dq
        # at rest before the first command, the target equals the measured angle
        x[sl["last_target"]] = 0.0 if self._last is None else self._last - obs.q
        x[sl["ee_pos"]] = obs.ee_pos
        x[sl["goal_offset"]] = obs.goal_offset
        x[sl["traj_past"]] = (self._hist[idx] - obs.ee_pos).ravel()
        x[sl[c.future_group]] = self.future_fn(obs.ee_pos, obs.goal_offset, self.dt, c).ravel()
        x[sl["obst_dist"]] = obs.obst_dist
        x[sl["obst_dir"]] = obs.obst_dir.ravel()
        if c.link_points:
            x[sl["obst_point"]] = _measured(obs.obst_point, "obst_point", "nearest points")
        if c.goal_posture:
            if self._goal_q is None:
                raise ConfigError(
                    "this model takes a goal posture (goal_posture); call set_goal_posture first"
                )
            x[sl["goal_posture"]] = self._goal_q - obs.q
        if c.link_jacobian:
            x[sl["obst_jac"]] = _measured(obs.obst_jac, "obst_jac", "distance gradients")
        return x


def _measured(value: np.ndarray | None, group: str, what: str) -> np.ndarray:
    """An optional observation field that the model's input needs, flattened."""
    if value is None:
        raise ConfigError(f"this model takes the links' {what} ({group}); the observation has none")
    return np.asarray(value).ravel()


class Network(Protocol):
    """What the controller needs of a PFNN runtime: raw input and phase in, raw output out."""

    def __call__(self, x: np.ndarray, phase: float | np.ndarray) -> np.ndarray: ...


class ArmPFNNController:
    """Goal-directed arm controller driven by a PFNN runtime.

    Args:
        network: A :class:`robopfnn.pfnn.runtime.PFNNRuntime` (or anything with its call signature).
        input_layout: The network's input layout; must equal :func:`arm_input_layout`.
        output_layout: The network's output layout; must equal :func:`arm_output_layout`.
        n_links: Number of links with obstacle features.
        control_period_s: Control period [s] the network was trained at.
        feature_cfg: Trajectory sampling used in training.
        cfg: Run-time limits.
        future_fn: Desired future trajectory (see :class:`ArmInputBuilder`).
    """

    def __init__(
        self,
        network: Network,
        input_layout: Layout,
        output_layout: Layout,
        n_joints: int,
        n_links: int,
        control_period_s: float,
        feature_cfg: ArmFeatureConfig | None = None,
        cfg: ArmControllerConfig | None = None,
        future_fn: FutureFn | None = None,
    ) -> None:
        self.builder = ArmInputBuilder(n_joints, n_links, control_period_s, feature_cfg, future_fn)
        if input_layout.to_json() != self.builder.layout.to_json():
            raise ModelMismatchError(
                f"model input layout {input_layout.names} (size {input_layout.size}) does not fit "
                f"the arm with {n_joints} joints and {n_links} links (expected size "
                f"{self.builder.layout.size})"
            )
        expected_out = arm_output_layout(n_joints)
        if output_layout.to_json() != expected_out.to_json():
            raise ModelMismatchError(
                f"model output layout {output_layout.names} (size {output_layout.size}) does not "
                f"fit the arm with {n_joints} joints (expected size {expected_out.size})"
            )
        self.network = network
        self.cfg = cfg or ArmControllerConfig()
        osl = output_layout.slices()
        self._dq = osl["dq_target"]
        self._dp = osl["phase_delta"]
        self.phase = 0.0

    @property
    def link_jacobian(self) -> bool:
        """Whether its observations must carry the links' distance gradients (``obst_jac``)."""
        return self.builder.cfg.link_jacobian

    def reset(self) -> None:
        """Start a new reach: phase 0, empty history."""
        self.builder.reset()
        self.phase = 0.0

    def retarget(
        self, future_fn: FutureFn | None = None, goal_posture: np.ndarray | None = None
    ) -> None:
        """Start a new reach from where the arm is, to a goal that moved: the phase starts
        again at 0 (one reach is one cycle), the end-effector history and the last target
        stay (the arm is moving). ``future_fn``: the new goal's guide, for a model with a
        field guide (a straight guide reads the goal from the observation); ``goal_posture``:
        the new goal's witness ``(n,)`` [rad], for a model that takes one."""
        if future_fn is not None and self.builder.cfg.guide == "field":
            self.builder.set_future_fn(future_fn)
        if goal_posture is not None and self.builder.cfg.goal_posture:
            self.builder.set_goal_posture(goal_posture)
        self.phase = 0.0

    def step(self, obs: ArmObservation) -> np.ndarray:
        """Joint targets ``(n,)`` [rad] for this step; advances the phase."""
        x = self.builder.build(obs)
        y = self.network(x, self.phase)
        delta = np.clip(y[self._dq], -self.cfg.max_step_rad, self.cfg.max_step_rad)
        dp = float(np.clip(y[self._dp][0], 0.0, self.cfg.max_phase_step))
        self.phase = (self.phase + dp) % TWO_PI
        q_target = np.asarray(obs.q + delta, dtype=float)
        self.builder.set_last_target(q_target)
        return q_target
