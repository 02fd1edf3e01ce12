"""From a labelled mocap clip to per-frame poses of the robot frames a map drives.

The clip (Y up, metres, floor at 0, :class:`robopfnn.motion.clip.Clip`) is turned into the
robot's world frame (Z up, facing +x) by a heading rotation ``M(t)`` whose rows are the
subject's forward, left and up directions (the clip's ``root_forward``; with ``heading =
"initial"`` the first frame's, so a walk keeps its path). Then, as in GMR:

- every target is placed from an anchor: ``p_k = p_anchor + s_k M (h_k - h_anchor)``, where
  the anchor is where the robot's anchor frame sits on the root target, and ``s_k`` is the
  robot's chain length from anchor frame to target frame (at home) over the mocap's (median
  bone lengths), so a stretched human arm becomes a stretched robot arm;
- the root moves by the mocap root's motion scaled by the mean scale of the locked (foot)
  targets, from the robot's home pose;
- orientations keep the rotation from the first frame: ``R_k = M R_h(t) R_h(0)^T M0^T
  R_home,k``, so the robot's home orientation stands for the subject's first pose;
- locked (foot) targets are placed horizontally from their anchor but vertically from the
  ground: ``z_k = z_home,k + s_k (y_k - y_stance,k)``, where ``y_stance,k`` is the lowest
  height of that mocap joint in stance (the 10th percentile over its contact frames, not a
  constant), so a foot stands at its home height when planted and lifts by the scaled lift
  of the subject's, whatever the robot's stance height against the scaled subject's (a
  crouched robot under a scaled straight leg would otherwise swing its feet high);
- stance feet are locked: in every contact run of the clip's contact detector
  (:mod:`robopfnn.motion.contacts`), a locked target holds where it touched down, at its home
  height, and fades back into the free target over 0.1 s after lift-off; a ``lock = "pose"``
  target also holds its orientation flat (the home tilt, turned to the heading it touched
  down with), fading the same way.
"""

from __future__ import annotations

from dataclasses import dataclass

import mink
import numpy as np

from robopfnn.motion.clip import UP_AXIS, Clip
from robopfnn.motion.contacts import ContactConfig, fit_ground
from sim.replay.maps import RetargetMap, Target
from sim.replay.robot_frames import RobotFrames

_UP = np.eye(3)[UP_AXIS]

RELEASE_S = 0.1
"""Time over which a released stance lock fades into the free target [s]."""


@dataclass(frozen=True)
class TargetTrajectory:
    """Robot-frame targets for every clip frame, in the robot's world frame [m].

    Attributes:
        fps: Frames per second of the clip.
        targets: The map's targets, in order (``targets[k]`` drives column ``k``).
        positions: ``(F, K, 3)`` target positions.
        rotations: ``(F, K, 3, 3)`` target orientations.
        root_position: ``(F, 3)`` root frame position.
        root_rotation: ``(F, 3, 3)`` root frame orientation.
        locked: ``(F, K)`` bool, the target is a foot in stance.
        scales: ``(K,)`` position scale of each target [-].
        root_scale: Scale of the root's motion [-].
        stance_heights_m: ``(K,)`` height of each locked target's mocap joint in stance, in
            the clip [m] (NaN for targets that never lock).
    """

    fps: float
    targets: tuple[Target, ...]
    positions: np.ndarray
    rotations: np.ndarray
    root_position: np.ndarray
    root_rotation: np.ndarray
    locked: np.ndarray
    scales: np.ndarray
    root_scale: float
    stance_heights_m: np.ndarray

    @property
    def n_frames(self) -> int:
        return int(self.positions.shape[0])


def heading_matrices(clip: Clip, per_frame: bool) -> np.ndarray:
    """Rotations ``(F, 3, 3)`` taking clip vectors (Y up) to the robot world (Z up, +x forward).

    Rows are the subject's forward, left (``up x forward``) and up directions.
    """
    fwd = clip.root_forward.copy()
    fwd[:, UP_AXIS] = 0.0
    fwd /= np.maximum(np.linalg.norm(fwd, axis=1, keepdims=True), 1e-12)
    if not per_frame:
        fwd[:] = fwd[0]
    left = np.cross(np.broadcast_to(_UP, fwd.shape), fwd)
    up = np.broadcast_to(_UP, fwd.shape)
    return np.stack([fwd, left, up], axis=1)


def bone_path_length(parents: np.ndarray, bones: np.ndarray, a: int, b: int) -> float:
    """Length along the skeleton tree between joints ``a`` and ``b`` (sum of ``bones``, the
    length of each joint's bone to its parent)."""

    def up(j: int) -> list[int]:
        out = [j]
        while parents[out[-1]] >= 0:
            out.append(int(parents[out[-1]]))
        return out

    pa, pb = up(a), up(b)
    common = next(j for j in pa if j in pb)
    return float(sum(bones[j] for j in pa[: pa.index(common)])
                 + sum(bones[j] for j in pb[: pb.index(common)]))  # fmt: skip


def build_targets(
    clip: Clip, rmap: RetargetMap, frames: RobotFrames, contacts: ContactConfig | None = None
) -> TargetTrajectory:
    """Targets for every frame of ``clip`` (see the module docstring).

    Args:
        clip: Labelled clip whose joints include :meth:`RetargetMap.mocap_joints`.
        rmap: The map.
        frames: The robot's frames at home.
        contacts: Thresholds for the ground fit.
    """
    idx = {n: i for i, n in enumerate(clip.joint_names)}
    bones = _bone_lengths(clip)
    m = heading_matrices(clip, rmap.heading == "per_frame")  # (F, 3, 3)
    scales = _target_scales(clip, rmap, frames, idx, bones)
    locked_cols = [k for k, t in enumerate(rmap.targets) if t.contact is not None]
    root_scale = float(np.mean(scales[locked_cols])) if locked_cols else 1.0
    root_pos, root_rot = _root_trajectory(clip, rmap, frames, idx, m, root_scale)
    tpos, trot = _free_targets(clip, rmap, frames, idx, m, scales, root_pos, root_rot)
    locked = _stance_flags(clip, rmap, locked_cols)
    stance_h = _ground_locked(clip, rmap, frames, idx, scales, locked, locked_cols, tpos,
                              contacts)  # fmt: skip
    for k, t in enumerate(rmap.targets):
        if t.contact is not None and t.lock == "pose":
            home_rot = frames.pose(t.frame, t.frame_type).rotation
            _lock_flat(trot[:, k], locked[:, k], home_rot, clip.fps)
    return TargetTrajectory(
        fps=clip.fps, targets=rmap.targets, positions=tpos, rotations=trot,
        root_position=root_pos, root_rotation=root_rot, locked=locked, scales=scales,
        root_scale=root_scale, stance_heights_m=stance_h,
    )  # fmt: skip


def _bone_lengths(clip: Clip) -> np.ndarray:
    """``(J,)`` median length [m] of each joint's bone to its parent over the clip (0 for
    roots)."""
    pos = clip.positions
    bones = np.median(np.linalg.norm(pos - pos[:, np.maximum(clip.parents, 0)], axis=-1), axis=0)
    bones[clip.parents < 0] = 0.0
    return bones


def _target_scales(
    clip: Clip, rmap: RetargetMap, frames: RobotFrames, idx: dict[str, int], bones: np.ndarray
) -> np.ndarray:
    """``(K,)`` position scale of each target [-]: its own ``scale``, else the robot's chain
    length over the mocap's from its anchor, or with a ``workspace`` the workspace radius over
    the longest mocap chain of all targets (one scale for all)."""
    scales = np.empty(len(rmap.targets))
    for k, t in enumerate(rmap.targets):
        anchor, anchor_frame = rmap.anchor_of(t)
        mocap_len = bone_path_length(clip.parents, bones, idx[anchor], idx[t.mocap])
        robot_len = frames.chain_length(anchor_frame, t.frame, t.frame_type)
        scales[k] = t.scale if t.scale is not None else robot_len / max(mocap_len, 1e-9)
    if rmap.workspace is not None:
        longest = max(bone_path_length(clip.parents, bones, idx[rmap.anchor_of(t)[0]],
                                       idx[t.mocap]) for t in rmap.targets)  # fmt: skip
        uniform = rmap.workspace[1] / max(longest, 1e-9)
        scales = np.array([t.scale if t.scale is not None else uniform for t in rmap.targets])
    return scales


def _root_trajectory(
    clip: Clip,
    rmap: RetargetMap,
    frames: RobotFrames,
    idx: dict[str, int],
    m: np.ndarray,
    root_scale: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Root frame position ``(F, 3)`` [m] and orientation ``(F, 3, 3)``: the home pose moved
    by the mocap root's motion scaled by ``root_scale`` and turned by its rotation since frame
    0, seen through the heading rotations ``m`` ``(F, 3, 3)`` (fixed at home for a fixed base).
    """
    root = rmap.root
    r_h = clip.rotations[:, idx[root.mocap]]
    root_home = frames.pose(root.frame, "body")
    m0 = m[0]
    # the rotation of the subject since frame 0, seen in the robot world
    turn_root = m @ r_h @ (m0 @ r_h[0]).T  # (F, 3, 3)
    root_rot = turn_root @ root_home.rotation
    h_root = clip.positions[:, idx[root.mocap]]
    ref = h_root[0].copy()
    ref[UP_AXIS] = float(np.median(h_root[:, UP_AXIS]))
    root_pos = root_home.translation + root_scale * np.einsum("ij,fj->fi", m0, h_root - ref)
    if not frames.floating:
        root_pos[:] = root_home.translation
        root_rot[:] = root_home.rotation
    return root_pos, root_rot


def _free_targets(
    clip: Clip,
    rmap: RetargetMap,
    frames: RobotFrames,
    idx: dict[str, int],
    m: np.ndarray,
    scales: np.ndarray,
    root_pos: np.ndarray,
    root_rot: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Target positions ``(F, K, 3)`` [m] and orientations ``(F, K, 3, 3)`` before any stance
    lock: each placed from its anchor by its scaled mocap offset, turned by its rotation since
    frame 0 (``m``: ``(F, 3, 3)`` heading rotations; ``root_pos``/``root_rot``: the root
    frame's ``(F, 3)``/``(F, 3, 3)`` trajectory)."""
    pos = clip.positions
    f = clip.n_frames
    m0 = m[0]
    root = rmap.root
    k_n = len(rmap.targets)
    tpos = np.empty((f, k_n, 3))
    trot = np.empty((f, k_n, 3, 3))
    for k, t in enumerate(rmap.targets):
        anchor, anchor_frame = rmap.anchor_of(t)
        if rmap.workspace is not None and anchor == root.mocap:
            p_anchor = np.broadcast_to(np.array(rmap.workspace[0]), (f, 3))
        else:
            offset = frames.offset_in(root.frame, anchor_frame)  # (3,) in the root frame
            p_anchor = root_pos + np.einsum("fij,j->fi", root_rot, offset)
        rel = pos[:, idx[t.mocap]] - pos[:, idx[anchor]]  # (F, 3) clip vectors -> robot world
        tpos[:, k] = p_anchor + scales[k] * np.einsum("fij,fj->fi", m, rel)
        r_k = clip.rotations[:, idx[t.mocap]]
        trot[:, k] = m @ r_k @ (m0 @ r_k[0]).T @ frames.pose(t.frame, t.frame_type).rotation
    return tpos, trot


def _stance_flags(clip: Clip, rmap: RetargetMap, locked_cols: list[int]) -> np.ndarray:
    """``(F, K)`` bool: target ``k`` (one of ``locked_cols``) is in stance, from the clip's
    contact column its ``contact`` names."""
    locked = np.zeros((clip.n_frames, len(rmap.targets)), dtype=bool)
    cidx = {n: i for i, n in enumerate(clip.contact_names)}
    for k in locked_cols:
        name = rmap.targets[k].contact
        assert name is not None
        locked[:, k] = clip.contacts[:, cidx[name]]
    return locked


def _ground_locked(
    clip: Clip,
    rmap: RetargetMap,
    frames: RobotFrames,
    idx: dict[str, int],
    scales: np.ndarray,
    locked: np.ndarray,
    locked_cols: list[int],
    tpos: np.ndarray,
    contacts: ContactConfig | None,
) -> np.ndarray:
    """Place the locked targets' heights from the ground and hold them in stance, in place in
    ``tpos`` ``(F, K, 3)`` [m]; returns the ``(K,)`` stance heights [m] of their mocap joints
    (NaN for targets that never lock)."""
    pos = clip.positions
    home_z = [frames.pose(t.frame, t.frame_type).translation[2] for t in rmap.targets]
    stance_h = np.full(len(rmap.targets), np.nan)
    for k in locked_cols:  # heights from the ground: the stance height is home height
        y = pos[:, idx[rmap.targets[k].mocap], UP_AXIS]
        stance_h[k] = _stance_height(pos, idx[rmap.targets[k].mocap], locked[:, k], clip.fps,
                                     contacts)  # fmt: skip
        tpos[:, k, 2] = home_z[k] + scales[k] * (y - stance_h[k])
    _lock_stance(tpos, locked, home_z, clip.fps)
    return stance_h


def _stance_height(positions: np.ndarray, joint: int, stance: np.ndarray, fps: float,
                   contacts: ContactConfig | None) -> float:  # fmt: skip
    """Height [m] of a mocap joint when its foot is planted: the 10th percentile over the
    stance frames (the lowest foot point, not a constant), or the motion pipeline's ground
    fit of that joint alone when the clip has too few."""
    h = positions[stance, joint, UP_AXIS]
    if h.size >= 3:
        return float(np.percentile(h, 10))
    return fit_ground(positions, [joint], fps, up_axis=UP_AXIS, config=contacts)


def _lock_stance(tpos: np.ndarray, locked: np.ndarray, home_z: list[float], fps: float) -> None:
    """Hold each locked target where it touched down, at home height; after lift-off the
    held offset fades out over :data:`RELEASE_S`, so the target never jumps."""
    fade = max(1, round(RELEASE_S * fps))
    for k in range(locked.shape[1]):
        flags = locked[:, k].astype(np.int8)
        if not flags.any():
            continue
        edges = np.flatnonzero(np.diff(np.concatenate([[0], flags, [0]])))
        free = tpos[:, k].copy()
        for s, e in zip(edges[::2], edges[1::2], strict=True):
            held = np.array([free[s, 0], free[s, 1], home_z[k]])
            tpos[s:e, k] = held
            after = np.arange(e, min(e + fade, len(tpos)))
            after = after[~locked[after, k]]
            w = (1.0 - (after - e + 1) / (fade + 1))[:, None]
            tpos[after, k] = free[after] + w * (held - free[e - 1])


def flat_rotation(rot: np.ndarray, home_rot: np.ndarray) -> np.ndarray:
    """``home_rot`` turned about the vertical to the heading of ``rot`` (both (3, 3)): the
    orientation of a foot set flat where ``rot`` points."""
    turn = rot @ home_rot.T
    yaw = np.arctan2(turn[1, 0] - turn[0, 1], turn[0, 0] + turn[1, 1])
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ home_rot


def _lock_flat(rot: np.ndarray, locked: np.ndarray, home_rot: np.ndarray, fps: float) -> None:
    """Hold ``rot`` ``(F, 3, 3)`` flat over each run of ``locked`` (the heading at touchdown)
    and fade back to the free orientation over :data:`RELEASE_S` after lift-off."""
    fade = max(1, round(RELEASE_S * fps))
    flags = locked.astype(np.int8)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], flags, [0]])))
    free = rot.copy()
    for s, e in zip(edges[::2], edges[1::2], strict=True):
        held = flat_rotation(free[s], home_rot)
        rot[s:e] = held
        held_so3 = mink.SO3.from_matrix(held)
        for i in range(e, min(e + fade, len(rot))):
            if locked[i]:
                break
            w = (i - e + 1) / (fade + 1)  # 0 at lift-off, 1 once faded
            delta = (held_so3.inverse() @ mink.SO3.from_matrix(free[i])).log()
            rot[i] = (held_so3 @ mink.SO3.exp(w * delta)).as_matrix()
