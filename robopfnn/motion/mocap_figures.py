"""What a kinematic character is judged by, measured on its own mocap. Pure numpy.

A PFNN trained on mocap predicts joint positions, so its bones can stretch and its feet can
slide; both are measured against the clips it learnt from. :func:`character_reference` takes
those figures when a dataset is built, and the dataset carries them (``meta["character"]``)
into the model file, so that a model runs and is judged without its clips:

- ``parents`` ``(J,)`` and ``bone_lengths_m`` ``(J,)``: the skeleton and the median length of
  each joint's bone to its parent [m] (0 for a root);
- ``body_joints``: the labelled root joint and its descendants, the joints that move with the
  body (a BVH may hang its skeleton under a joint fixed in the world, as the Bandai files do:
  such a joint's root-frame position says where the clip started, not how the body moves);
- ``contact_joints``: the joint index of each contact column (its foot);
- ``mocap_foot_sliding_median_m_per_frame``: :func:`foot_sliding` of the clips' own contacts;
- ``joint_pos_lo_m`` / ``joint_pos_hi_m`` ``(J, 3)``: the range of every joint in the root
  frame over the rows;
- ``command_ranges``: the root velocities the clips move at (forward, backward, sideways, turn,
  95th percentiles of a one-second average), the range a character is steered within;
- ``label_default``: the most frequent name of each label kind; ``gait_thresholds_mps``: the
  labeller's speeds between consecutive gaits (a character picks its gait by them);
- ``rest_pose_m`` ``(J, 3)``: the mean root-frame pose of the rows that stand still (the
  whole trajectory window within a few centimetres of the root), where a character starts;
  the mean of all rows where none does;
- ``label_speeds_mps``: for the gait kinds among the labels (:data:`GAIT_KINDS`), the median
  root speed of each name's frames [m/s] (a character picks the gait nearest the commanded
  speed by them).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from robopfnn.motion.clip import Clip, ground
from robopfnn.motion.styles import GaitConfig
from robopfnn.motion.trajectory import normalize, root_motion

GAIT_KINDS = ("gait", "footfall")
"""Label kinds whose names are gaits, which follow the speed where no style is asked for."""
RANGE_PERCENTILE = 95.0
"""Percentile of the clips' velocities taken as a character's command range."""


def bone_lengths(positions: np.ndarray, parents: np.ndarray) -> np.ndarray:
    """Length of each joint's bone to its parent, ``(..., J)`` [m] (0 for roots).

    Args:
        positions: Joint positions ``(..., J, 3)`` [m].
        parents: Parent index of each joint ``(J,)``, -1 for roots.
    """
    par = np.where(parents < 0, np.arange(len(parents)), parents)
    return np.linalg.norm(positions - positions[..., par, :], axis=-1)


def foot_sliding(feet_xy: np.ndarray, contacts: np.ndarray) -> np.ndarray:
    """Horizontal travel of each foot from frame to frame while it is down on both [m/frame].

    Args:
        feet_xy: Horizontal foot positions ``(F, K, 2)`` [m].
        contacts: Contacts ``(F, K)`` (bool, or > 0.5 for a predicted probability).

    Returns:
        The travel on every frame pair ``(t, t + 1)`` with the foot down on both, ``(N,)``.
    """
    down = np.asarray(contacts) > 0.5
    both = down[:-1] & down[1:]
    step = np.linalg.norm(np.diff(feet_xy, axis=0), axis=-1)
    return np.asarray(step[both])


def clip_foot_sliding(clip: Clip) -> np.ndarray:
    """:func:`foot_sliding` of a clip's contact joints on its labelled contacts ``(N,)``."""
    idx = [clip.joint_names.index(n) for n in clip.contact_names]
    return foot_sliding(ground(clip.positions[:, idx]), clip.contacts)


def _clip_velocity(clip: Clip) -> np.ndarray:
    """Root velocity ``(F - 1, 3)`` (forward, left [m/s], turn [rad/s]), averaged over 1 s."""
    gpos, gdir = ground(clip.root_position), normalize(ground(clip.root_forward))
    v = root_motion(gpos, gdir, np.arange(clip.n_frames - 1)) * clip.fps
    n = max(1, min(len(v), round(clip.fps)))
    k = np.ones(n) / n
    return np.stack([np.convolve(v[:, i], k, mode="valid") for i in range(3)], axis=1)


def command_ranges(clips: Sequence[Clip]) -> dict[str, float]:
    """The clips' speeds as :class:`~robopfnn.command.command.CommandRanges` fields."""
    v = np.concatenate([_clip_velocity(c) for c in clips if c.n_frames > 1])
    p = RANGE_PERCENTILE
    return {
        "max_vx": float(max(np.percentile(v[:, 0], p), 0.05)),
        "max_vx_back": float(max(-np.percentile(v[:, 0], 100 - p), 0.0)),
        "max_vy": float(np.percentile(np.abs(v[:, 1]), p)),
        "max_yaw_rate": float(max(np.percentile(np.abs(v[:, 2]), p), 0.05)),
    }


def body_joints(clip: Clip) -> list[int]:
    """Indices of the clip's labelled root joint (``meta["root_joint"]``) and its descendants;
    every joint where the clip names no root."""
    name = clip.meta.get("root_joint")
    if name not in clip.joint_names:
        return list(range(clip.n_joints))
    inside = np.zeros(clip.n_joints, bool)
    inside[clip.joint_names.index(name)] = True
    for j, p in enumerate(clip.parents):  # parents come before their children
        if p >= 0 and inside[p]:
            inside[j] = True
    return np.flatnonzero(inside).tolist()


def character_reference(
    clips: Sequence[Clip],
    joint_pos: np.ndarray,
    vocab: dict[str, tuple[str, ...]],
    still: np.ndarray | None = None,
) -> dict[str, Any]:
    """The figures of the module docstring, JSON-able.

    Args:
        clips: The clips a dataset is built from (one skeleton).
        joint_pos: The rows' root-frame joint positions ``(N, J, 3)`` [m].
        vocab: The vocabulary of each label kind one-hot in the rows.
        still: Which rows stand still ``(N,)`` (None: none known).
    """
    rest = joint_pos[still] if still is not None and np.any(still) else joint_pos
    first = clips[0]
    lengths = np.concatenate([bone_lengths(c.positions, c.parents) for c in clips])
    sliding = np.concatenate([clip_foot_sliding(c) for c in clips])
    default = {}
    for kind, names in vocab.items():
        counts = dict.fromkeys(names, 0)
        for c in clips:
            ids = np.bincount(c.labels[kind], minlength=len(c.label_names[kind]))
            for name, n in zip(c.label_names[kind], ids, strict=True):
                counts[name] += int(n)
        default[kind] = max(counts, key=lambda k: counts[k])
    gaits = GaitConfig()
    thresholds = gaits.quadruped if first.skeleton == "quadruped" else gaits.biped
    return {
        "parents": first.parents.tolist(),
        "body_joints": body_joints(first),
        "bone_lengths_m": np.median(lengths, axis=0).round(5).tolist(),
        "contact_joints": [first.joint_names.index(n) for n in first.contact_names],
        "mocap_foot_sliding_median_m_per_frame": float(np.median(sliding))
        if sliding.size
        else None,
        "joint_pos_lo_m": joint_pos.min(axis=0).round(4).tolist(),
        "joint_pos_hi_m": joint_pos.max(axis=0).round(4).tolist(),
        "rest_pose_m": rest.mean(axis=0).round(4).tolist(),
        "command_ranges": command_ranges(clips),
        "label_default": default,
        "gait_thresholds_mps": list(thresholds),
        "label_speeds_mps": label_speeds(clips, [k for k in vocab if k in GAIT_KINDS]),
    }


def label_speeds(clips: Sequence[Clip], kinds: Sequence[str]) -> dict[str, dict[str, float]]:
    """The median one-second root speed of each name's frames per label kind [m/s]."""
    out: dict[str, dict[str, float]] = {}
    for kind in kinds:
        per: dict[str, list[np.ndarray]] = {}
        for c in clips:
            if c.n_frames < 2:
                continue
            v = np.hypot(*_clip_velocity(c)[:, :2].T)
            start = (c.n_frames - len(v)) // 2  # each average's middle frame
            ids = c.labels[kind][start : start + len(v)]
            for i, name in enumerate(c.label_names[kind]):
                per.setdefault(name, []).append(v[ids == i])
        out[kind] = {n: round(float(np.median(np.concatenate(a))), 4)
                     for n, a in per.items() if sum(x.size for x in a)}  # fmt: skip
    return out
