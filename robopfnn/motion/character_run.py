"""A character steered through a command source, and what its run is judged by. numpy only.

:func:`run_character` polls the source once per frame and steps the
:class:`~robopfnn.motion.character.Character`, recording a :class:`CharacterRun`.
:func:`judge_run` measures it against its own mocap (the figures its model carries):

- ``foot_sliding_median_m_per_frame``: horizontal travel of each contact joint as shown (the
  foot IK holding stance feet, :mod:`robopfnn.motion.foot_lock`) between frames the network
  calls it down on both, beside ``mocap_foot_sliding_median_m_per_frame``, the same on the
  training clips' labelled contacts, and ``foot_sliding_network_median_m_per_frame``, the same
  of the network's own joints (without the foot IK);
- ``bone_length_error_max_m`` / ``_median_m``: ``|bone - mocap bone|`` over every body bone and
  frame of the network's joints (it predicts joint positions, so bones can stretch), and
  ``bone_length_error_shown_max_m`` of the pose shown (the bones kept at the mocap's length,
  :mod:`robopfnn.motion.foot_lock`: about zero by construction);
- ``speed_error_median_mps`` / ``yaw_rate_error_median_radps``: the root velocity over one
  second centred on each frame, in the heading's frame at its middle, against the command in
  force, leaving out ``settle_s`` after each change and the half window before it;
- ``floating_share``: the share of frames whose lowest body joint (the network's) is more than
  ``FLOAT_M`` higher than in the standing pose (a character drifting off the floor stays
  inside its joints' range, so ``diverged`` would not see it);
- ``diverged``: a joint not finite, or a body joint further than ``margin_m`` outside the range
  the mocap's joints take in the root frame (``joint_beyond_range_max_m``: the furthest any
  went beyond that margin; ``frames_out_of_range``: on how many frames).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from robopfnn.command.command import STOP
from robopfnn.command.sources import CommandSource
from robopfnn.motion.character import Character
from robopfnn.motion.character_spec import CharacterSpec
from robopfnn.motion.mocap_figures import bone_lengths, foot_sliding

SETTLE_S = 1.0
"""Time after a command change that the command errors leave out [s]."""
WINDOW_S = 1.0
"""Span of the velocity the command errors measure [s] (about a walk's cycle)."""
FLOAT_M = 0.15
"""How far above its standing height the lowest body joint counts as floating [m]."""
DIVERGE_MARGIN_M = 0.1
"""How far a joint may leave the mocap's range (root frame) before the run counts diverged [m]."""


@dataclass
class CharacterRun:
    """What a character did, frame by frame (``T`` frames, ``1 / fps`` apart).

    Attributes:
        dt: Frame period [s].
        t: Time of each frame ``(T,)`` [s].
        commanded: The command's ``(vx, vy, yaw_rate)`` ``(T, 3)``.
        root: Root ``(x, y, yaw)`` after each frame ``(T, 3)`` [m, m, rad], yaw unwrapped.
        joints: World joint positions shown ``(T, J, 3)`` [m]; ``network``: the network's
            (without the foot IK); ``local``: the network's in the root frame.
        contacts: Predicted contacts ``(T, K)``; ``phase``: ``(T,)`` [rad].
        changes: Times the command changed [s].
    """

    dt: float
    t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    commanded: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    root: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    joints: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 3)))
    network: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 3)))
    local: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 3)))
    contacts: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    phase: np.ndarray = field(default_factory=lambda: np.zeros(0))
    changes: list[float] = field(default_factory=list)


FrameHook = Callable[[Character], None]


def run_character(
    character: Character,
    source: CommandSource,
    seconds: float,
    on_frame: FrameHook | None = None,
    keep_going: Callable[[], bool] | None = None,
) -> CharacterRun:
    """Steer ``character`` by ``source`` for ``seconds`` [s] or until the source ends;
    ``on_frame`` sees the character after every frame (a video recorder, a viewer), and
    ``keep_going`` (asked after it) may end the run early (a window closed). A reset the
    source asks for (the keyboard's R) puts the character back where it started."""
    dt = 1.0 / character.spec.fps
    t_s, cmds, roots, joints, local, contacts, phase = [], [], [], [], [], [], []
    network = []
    changes: list[float] = []
    last = None
    x0, y0, yaw0 = float(character.root_xy[0]), float(character.root_xy[1]), character.yaw
    for i in range(max(1, round(seconds / dt))):
        t = i * dt
        if source.finished(t) or (keep_going is not None and i and not keep_going()):
            break
        if source.take_reset():
            character.reset((x0, y0), yaw0)
        cmd = source.poll(t) or last or STOP  # a silent source: the last command holds
        if last is not None and cmd != last:
            changes.append(t)
        last = cmd
        character.step(cmd)
        t_s.append(t)
        cmds.append(cmd.velocity)
        roots.append((*character.root_xy, character.yaw))
        joints.append(character.world_joints())
        network.append(character.network_joints())
        local.append(character.pose.copy())
        contacts.append(character.contacts.copy())
        phase.append(character.phase)
        if on_frame is not None:
            on_frame(character)
    root = np.asarray(roots, dtype=float).reshape(-1, 3)
    root[:, 2] = np.unwrap(root[:, 2])
    j, k = len(character.spec.joint_names), len(character.spec.contact_joints)
    return CharacterRun(
        dt=dt,
        t=np.asarray(t_s, dtype=float),
        commanded=np.asarray(cmds, dtype=float).reshape(-1, 3),
        root=root,
        joints=np.asarray(joints, dtype=float).reshape(-1, j, 3),
        network=np.asarray(network, dtype=float).reshape(-1, j, 3),
        local=np.asarray(local, dtype=float).reshape(-1, j, 3),
        contacts=np.asarray(contacts, dtype=float).reshape(-1, k),
        phase=np.asarray(phase, dtype=float),
        changes=changes,
    )


def measured_velocity(
    run: CharacterRun, window_s: float = WINDOW_S
) -> tuple[np.ndarray, np.ndarray]:
    """Root velocity over ``window_s`` centred on each frame ``(T, 3)`` (forward, left [m/s],
    turn [rad/s]) in the heading's frame at the middle, and which frames have a whole window."""
    n, h = len(run.t), max(1, round(0.5 * window_s / run.dt))
    out, ok = np.full((n, 3), np.nan), np.zeros(n, bool)
    if n <= 2 * h:
        return out, ok
    i = np.arange(h, n - h)
    d = run.root[i + h] - run.root[i - h]
    c, s = np.cos(run.root[i, 2]), np.sin(run.root[i, 2])
    span = 2 * h * run.dt
    out[i] = np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], d[:, 2]], 1) / span
    ok[i] = True
    return out, ok


def judged_frames(
    run: CharacterRun, window_s: float = WINDOW_S, settle_s: float = SETTLE_S
) -> np.ndarray:
    """Frames the command errors count ``(T,)`` (see the module docstring)."""
    _, keep = measured_velocity(run, window_s)
    for c in run.changes:
        keep &= ~((run.t > c - 0.5 * window_s) & (run.t <= c + settle_s))
    return keep


def _median(a: np.ndarray) -> float | None:
    return float(np.median(a)) if a.size else None


def judge_run(
    run: CharacterRun, spec: CharacterSpec, margin_m: float = DIVERGE_MARGIN_M
) -> dict[str, Any]:
    """The figures of the module docstring, JSON-able (None where nothing was measured)."""
    feet = run.joints[:, spec.contact_joints, :2]
    sliding = foot_sliding(feet, run.contacts)
    raw = run.network[:, spec.contact_joints, :2] if len(run.network) else feet
    raw_sliding = foot_sliding(raw, run.contacts)
    bones = spec.bones
    net = run.network if len(run.network) else run.joints
    err = np.abs(bone_lengths(net, spec.parents)[:, bones] - spec.bone_lengths_m[bones])
    shown_err = np.abs(bone_lengths(run.joints, spec.parents)[:, bones]
                       - spec.bone_lengths_m[bones])  # fmt: skip
    vel, _ = measured_velocity(run)
    keep = judged_frames(run)
    speed_err = np.linalg.norm(vel[keep, :2] - run.commanded[keep, :2], axis=1)
    yaw_err = np.abs(vel[keep, 2] - run.commanded[keep, 2])
    body = run.local[:, spec.body_joints]
    lo, hi = (
        spec.joint_lo_m[spec.body_joints] - margin_m,
        spec.joint_hi_m[spec.body_joints] + margin_m,
    )
    beyond = np.maximum(lo - body, body - hi).max(axis=(1, 2)) if body.size else np.zeros(0)
    outside = beyond > 0
    rest = spec.rest_pose_m if spec.rest_pose_m is not None else spec.joint_lo_m
    lowest = net[:, spec.body_joints, 2].min(axis=1) if body.size else np.zeros(0)
    floor_z = float(rest[spec.body_joints, 2].min()) if body.size else 0.0
    finite = bool(np.all(np.isfinite(run.joints)) and np.all(np.isfinite(net)))
    return {
        "foot_sliding_median_m_per_frame": _median(sliding),
        "mocap_foot_sliding_median_m_per_frame": spec.mocap_sliding_m,
        "foot_sliding_network_median_m_per_frame": _median(raw_sliding),
        "bone_length_error_max_m": float(err.max()) if err.size and finite else None,
        "bone_length_error_median_m": _median(err) if finite else None,
        "bone_length_error_shown_max_m": float(shown_err.max())
        if shown_err.size and finite
        else None,
        "speed_error_median_mps": _median(speed_err),
        "yaw_rate_error_median_radps": _median(yaw_err),
        "judged_frames": int(keep.sum()),
        "frames_out_of_range": int(outside.sum()),
        "joint_beyond_range_max_m": float(max(beyond.max(initial=0.0), 0.0)) if finite else None,
        "floating_share": float(np.mean(lowest > floor_z + FLOAT_M)) if lowest.size else 0.0,
        "diverged": bool(not finite or outside.any()),
        "contact_fraction": np.mean(run.contacts > 0.5, axis=0).round(3).tolist(),
        "distance_m": float(np.sum(np.linalg.norm(np.diff(run.root[:, :2], axis=0), axis=1))),
        "seconds": float(len(run.t) * run.dt),
        "frames": len(run.t),
        "command_changes": len(run.changes),
    }
