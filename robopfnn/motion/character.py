"""A kinematic character: a PFNN trained on mocap, steered by commands. numpy only, no physics.

The loop of the original PFNN demo (Holden, Komura & Saito 2017), once per frame:

1. the command moves the blend's target (:class:`robopfnn.command.trajectory.CommandTrajectory`),
   which lays out a desired future trajectory in the root frame;
2. the future samples the network gets are the desired trajectory, corrected by the network's
   own last prediction of the future by the share ``correct`` (the demo corrects fully: each
   step between samples blends the predicted step into the desired one by
   ``blend_shares(n, bias_pos)``, each facing by ``blend_shares(n, bias_dir)``; the default
   takes the desired trajectory alone, see :class:`CharacterConfig`), the past samples are
   where the root was, and the labels (gait, style) of the current and future samples move
   towards the command's by ``label_smooth`` per frame (the demo's 0.1);
3. the network (:class:`robopfnn.pfnn.runtime.PFNNRuntime`, any mode) predicts the next pose,
   the root motion, the phase increment, the contacts and the next future trajectory;
4. the root moves by the predicted root motion, the phase advances by the predicted increment,
   the predicted future is kept for step 2 of the next frame, and the pose fed back is the
   predicted one blended (``joint_smooth``, the demo's 0.5) with the last pose carried on by
   the predicted velocities;
5. the pose shown (:meth:`Character.world_joints`) has the mocap's bone lengths and holds each
   foot where it landed while the network calls it down, by the demo's foot IK
   (:mod:`robopfnn.motion.foot_lock`; ``keep_bones=False``, ``foot_lock=None``: as
   predicted); the network is fed its own prediction.

World frame: metres, z up, the floor at ``z = 0``; the root's heading ``yaw`` [rad] about z.
The root frame (the network's) is x forward, y left, z up, its origin on the floor under the
root. Joints outside the body (:attr:`CharacterSpec.body_joints`) are fed their training mean.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from robopfnn.command.command import Command
from robopfnn.command.trajectory import BlendConfig, CommandTrajectory, blend_shares
from robopfnn.errors import ConfigError
from robopfnn.geometry import TWO_PI
from robopfnn.motion.character_spec import CharacterSpec, character_spec
from robopfnn.motion.foot_lock import FootLock, FootLockConfig, keep_bone_lengths
from robopfnn.motion.trajectory import normalize, to_local
from robopfnn.pfnn.modelfile import PFNNModel
from robopfnn.pfnn.runtime import Mode, PFNNRuntime


@dataclass(frozen=True)
class CharacterConfig:
    """How the character runs.

    Attributes:
        mode: The runtime's phase-function mode (``cubic``, ``linear``, ``constant``).
        blend: The command blend (smoothing shares, biases of the future samples).
        joint_smooth: Share of the predicted pose in the pose fed back (1: the prediction).
        label_smooth: Share of the way the labels move to the command's per frame.
        correct: Share of the network's predicted future in the steps between the future
            samples the network gets (1: the demo, each step blended from the predicted one
            into the desired one by ``blend_shares``; 0: the desired trajectory alone). 0 by
            default: on validation timelines the shipped characters follow speed commands
            worse the more their own prediction steers (docs/characters.md).
        foot_lock: The shown pose's foot IK (None: feet shown as predicted).
        keep_bones: Show every bone at the mocap's length (along the network's direction).
    """

    mode: Mode = "cubic"
    blend: BlendConfig = field(default_factory=BlendConfig)
    joint_smooth: float = 0.5
    label_smooth: float = 0.1
    correct: float = 0.0
    foot_lock: FootLockConfig | None = field(default_factory=FootLockConfig)
    keep_bones: bool = True

    def __post_init__(self) -> None:
        if not (0 < self.joint_smooth <= 1 and 0 < self.label_smooth <= 1):
            raise ConfigError("joint_smooth and label_smooth must lie in (0, 1]")
        if not 0 <= self.correct <= 1:
            raise ConfigError("correct must lie in [0, 1]")


RUNTIME_FIELDS = ("joint_smooth", "label_smooth", "correct")
"""The :class:`CharacterConfig` fields a model may choose for itself (its ``runtime``)."""


def _rot(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s], [s, c]])


class Character:
    """A PFNN character on the floor (see the module docstring for one frame's loop).

    Args:
        model: A model trained on mocap (:func:`~robopfnn.motion.character_spec.character_spec`
            must accept it).
        cfg: Settings (default: those chosen for the model, :attr:`CharacterSpec.runtime`,
            over :class:`CharacterConfig`'s).
        spec: The model's spec (default: read from the model).

    Attributes after each :meth:`step` (and :meth:`reset`): ``root_xy`` ``(2,)`` [m], ``yaw``
    [rad], ``phase`` [rad], ``pose`` / ``vel`` ``(J, 3)`` in the root frame [m, m/s],
    ``contacts`` ``(K,)`` (predicted, about 0..1), ``future_pos`` / ``future_dir`` ``(n, 2)``
    (the predicted future in the root frame), ``last_motion`` ``(3,)`` (the root motion taken:
    forward, left [m], turn [rad]), ``last_phase_delta`` [rad].
    """

    def __init__(
        self,
        model: PFNNModel,
        cfg: CharacterConfig | None = None,
        spec: CharacterSpec | None = None,
    ) -> None:
        self.spec = s = spec or character_spec(model)
        chosen: dict[str, Any] = {k: v for k, v in s.runtime.items() if k in RUNTIME_FIELDS}
        self.cfg = cfg or CharacterConfig(**chosen)
        self.runtime = PFNNRuntime(model, self.cfg.mode)
        self._in, self._out = model.input_layout.slices(), model.output_layout.slices()
        self._x = np.asarray(model.Xmean, dtype=np.float64).copy()
        j = len(s.joint_names)
        self._mean_pose = self._x[self._in["joint_pos"]].reshape(j, 3).copy()
        self._rest_pose = self._mean_pose if s.rest_pose_m is None else s.rest_pose_m.copy()
        self._mean_vel = self._x[self._in["joint_vel"]].reshape(j, 3).copy()
        self._outside = np.setdiff1d(np.arange(j), s.body_joints)
        self.trajectory = CommandTrajectory(s.n_future, s.sample_dt, 1.0 / s.fps, self.cfg.blend)
        self._share_pos = blend_shares(s.n_future, self.cfg.blend.bias_pos)
        self._share_dir = blend_shares(s.n_future, self.cfg.blend.bias_dir)
        self._hist_len = int(-s.offsets.min()) + 1
        lock = self.cfg.foot_lock
        self._lock = None if lock is None else FootLock(s.parents, s.contact_joints,
                                                        s.bone_lengths_m, s.fps, lock)  # fmt: skip
        self.reset()

    def reset(self, xy: tuple[float, float] = (0.0, 0.0), yaw: float = 0.0) -> None:
        """Stand at ``xy`` [m] facing ``yaw`` [rad] in the mocap's standing pose (its mean
        where the model has none), phase 0, its labels the mocap's most frequent names."""
        s, n = self.spec, self._hist_len
        self.root_xy, self.yaw, self.phase = np.asarray(xy, dtype=float), float(yaw), 0.0
        self.pose, self.vel = self._rest_pose.copy(), np.zeros_like(self._mean_pose)
        self.contacts = np.zeros(len(s.contact_joints))
        self.future_pos = np.zeros((s.n_future, 2))
        self.future_dir = np.tile([1.0, 0.0], (s.n_future, 1))
        self.last_motion, self.last_phase_delta = np.zeros(3), 0.0
        self._hist_xy = np.tile(self.root_xy, (n, 1))
        self._hist_yaw = np.full(n, self.yaw)
        self.trajectory.reset()
        self.labels = {k: self._one_hot(k, s.label_default[k]) for k in s.vocab}
        self._hist_labels = {k: np.tile(v, (n, 1)) for k, v in self.labels.items()}
        if self._lock is not None:
            self._lock.reset()
        self._shown = self.network_joints()

    def _one_hot(self, kind: str, name: str | None) -> np.ndarray:
        out = np.zeros(len(self.spec.vocab[kind]))
        if name is not None:
            out[self.spec.vocab[kind].index(name)] = 1.0
        return out

    def _label_vector(self, kind: str, cmd: Command) -> np.ndarray:
        return self._one_hot(kind, self._label_name(kind, cmd))

    # one frame ---------------------------------------------------------------------------

    def step(self, cmd: Command) -> None:
        """Advance one frame (``1 / fps`` s) under ``cmd``."""
        self.trajectory.set_command(cmd)
        for kind in self.labels:
            want = self._label_vector(kind, cmd)
            self.labels[kind] += self.cfg.label_smooth * (want - self.labels[kind])
        fut_pos, fut_dir = self.blended_future()
        y = self.runtime(self._input(fut_pos, fut_dir), self.phase).astype(np.float64)
        self._advance(y)

    def _label_name(self, kind: str, cmd: Command) -> str | None:
        """The command's style where this kind has it; else the gait of the target speed
        (for ``gait``, by the labeller's thresholds; for another gait kind, the moving name
        whose mocap speed is nearest, the default when slower than the first threshold); else
        none where the network learnt the kind unset (all zeros), else the kind's default."""
        names = self.spec.vocab[kind]
        if cmd.style in names:
            return str(cmd.style)
        gait_names, speeds = self.spec.gaits
        speed = float(np.hypot(*self.trajectory.target[:2]))
        if kind == "gait":
            name = gait_names[int(np.searchsorted(speeds, speed, side="right"))]
            if name in names:
                return name
        per = self.spec.label_speeds.get(kind)
        if per and speeds and speed >= speeds[0]:
            moving = {n: v for n, v in per.items() if v >= speeds[0] and n in names}
            if moving:
                return min(moving, key=lambda n: abs(moving[n] - speed))
        if kind in self.spec.label_unset:
            return None
        return self.spec.label_default[kind]

    def blended_future(self) -> tuple[np.ndarray, np.ndarray]:
        """The future samples the network gets: points ``(n, 2)`` [m] and unit facings
        ``(n, 2)`` in the root frame (see the module docstring, step 2)."""
        want_pos, want_dir = self.trajectory.future()
        c = self.cfg.correct
        if c == 0:
            return want_pos, want_dir
        sp = 1.0 - c * (1.0 - self._share_pos[:, None])
        sd = 1.0 - c * (1.0 - self._share_dir[:, None])
        step_pred = np.diff(self.future_pos, axis=0, prepend=np.zeros((1, 2)))
        step_want = np.diff(want_pos, axis=0, prepend=np.zeros((1, 2)))
        pos = np.cumsum((1.0 - sp) * step_pred + sp * step_want, axis=0)
        return pos, normalize((1.0 - sd) * self.future_dir + sd * want_dir)

    def _input(self, fut_pos: np.ndarray, fut_dir: np.ndarray) -> np.ndarray:
        s, x = self.spec, self._x
        past = s.offsets[s.offsets <= 0]
        idx = self._hist_len - 1 + past
        heading = np.array([np.cos(self.yaw), np.sin(self.yaw)])
        hist_dir = np.stack([np.cos(self._hist_yaw[idx]), np.sin(self._hist_yaw[idx])], axis=1)
        pos = np.concatenate([to_local(self._hist_xy[idx] - self.root_xy, heading), fut_pos])
        dirs = np.concatenate([to_local(hist_dir, heading), fut_dir])
        x[self._in["traj_pos"]] = pos.ravel()
        x[self._in["traj_dir"]] = dirs.ravel()
        n_future = len(s.offsets) - len(past)
        for kind, now in self.labels.items():
            per = np.concatenate([self._hist_labels[kind][idx], np.tile(now, (n_future, 1))])
            x[self._in[f"traj_{kind}"]] = per.ravel()
        pose, vel = self.pose.copy(), self.vel.copy()
        pose[self._outside], vel[self._outside] = (self._mean_pose[self._outside],
                                                   self._mean_vel[self._outside])  # fmt: skip
        x[self._in["joint_pos"]] = pose.ravel()
        x[self._in["joint_vel"]] = vel.ravel()
        return x

    def _advance(self, y: np.ndarray) -> None:
        """Root motion, phase, pose, contacts and future trajectory of one prediction."""
        out, j = self._out, len(self.spec.joint_names)
        motion = y[out["root_motion"]]
        self.root_xy = self.root_xy + _rot(self.yaw) @ motion[:2]
        self.yaw += float(motion[2])
        self.last_motion = motion
        self.last_phase_delta = float(np.clip(y[out["phase_delta"]][0], 0.0, np.pi))
        self.phase = float(np.mod(self.phase + self.last_phase_delta, TWO_PI))
        pos_next = y[out["joint_pos_next"]].reshape(j, 3)
        vel_next = y[out["joint_vel_next"]].reshape(j, 3)
        carried = self.pose - np.array([motion[0], motion[1], 0.0])  # into the new frame
        carried[:, :2] = carried[:, :2] @ _rot(float(motion[2]))  # rotate by -turn
        carried += vel_next / self.spec.fps
        a = self.cfg.joint_smooth
        self.pose = a * pos_next + (1.0 - a) * carried
        self.vel = vel_next
        self.contacts = y[out["contacts"]]
        self.future_pos = y[out["traj_next_pos"]].reshape(-1, 2)
        self.future_dir = normalize(y[out["traj_next_dir"]].reshape(-1, 2))
        self._push_history()
        shown = self.network_joints()
        if self.cfg.keep_bones:
            sp = self.spec
            shown = keep_bone_lengths(shown, sp.parents, sp.bone_lengths_m, sp.bones)
        self._shown = shown if self._lock is None else self._lock(shown, self.contacts)

    def _push_history(self) -> None:
        self._hist_xy = np.roll(self._hist_xy, -1, axis=0)
        self._hist_xy[-1] = self.root_xy
        self._hist_yaw = np.roll(self._hist_yaw, -1)
        self._hist_yaw[-1] = self.yaw
        for kind, now in self.labels.items():
            h = np.roll(self._hist_labels[kind], -1, axis=0)
            h[-1] = now
            self._hist_labels[kind] = h

    # views --------------------------------------------------------------------------------

    def world_joints(self) -> np.ndarray:
        """Joint positions shown in the world ``(J, 3)`` [m]: the network's, the stance feet
        held by the foot IK (see the module docstring, step 5)."""
        return self._shown.copy()

    def network_joints(self) -> np.ndarray:
        """The network's joint positions in the world ``(J, 3)`` [m]."""
        out = self.pose.copy()
        out[:, :2] = self.pose[:, :2] @ _rot(self.yaw).T + self.root_xy
        return out

    def world_future(self) -> np.ndarray:
        """The predicted future trajectory on the floor in the world ``(n, 2)`` [m]."""
        return np.asarray(self.future_pos @ _rot(self.yaw).T + self.root_xy)
