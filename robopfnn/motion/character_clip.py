"""A character's run as a labelled clip, so that the replay's retargeting can put it on a robot.

The network predicts joint positions only, and a :class:`~robopfnn.motion.clip.Clip` holds
rotations too: the replay's maps steer robot frames by each mocap joint's rotation relative to
the clip's first frame. :func:`joint_rotations` estimates those relative rotations from the
positions: for each joint, the rotation that best turns the vectors to its neighbours (its
children and its parent, where they are body joints) on the first frame onto the same vectors
now (Kabsch, weighted equally); a joint with one neighbour takes the shortest rotation between
the two directions (its twist about that bone is not seen).

Coordinates: the character's world is z up; a clip is Y up (``(x, y, z) -> (x, z, -y)``, a
proper rotation), metres, the floor at 0.
"""

from __future__ import annotations

import numpy as np

from robopfnn.motion.character_run import CharacterRun
from robopfnn.motion.character_spec import CharacterSpec
from robopfnn.motion.clip import Clip

_TO_CLIP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
"""The character's world (z up) to a clip's axes (Y up)."""
_MIN_BONE_M = 1e-4


def _shortest(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotations ``(T, 3, 3)`` turning unit vectors ``a`` onto ``b`` ``(T, 3)`` the short way."""
    v = np.cross(a, b)
    c = np.einsum("ti,ti->t", a, b)
    k = np.zeros((len(a), 3, 3))
    k[:, 0, 1], k[:, 0, 2], k[:, 1, 2] = -v[:, 2], v[:, 1], -v[:, 0]
    k -= np.transpose(k, (0, 2, 1))
    scale = np.where(c > -1 + 1e-9, 1.0 / (1.0 + c), 0.0)
    return np.eye(3) + k + np.einsum("tij,tjk->tik", k, k) * scale[:, None, None]


def _kabsch(ref: np.ndarray, now: np.ndarray) -> np.ndarray:
    """Rotations ``(T, 3, 3)`` best turning ``ref`` ``(N, 3)`` onto each ``now[t]`` ``(N, 3)``."""
    h = np.einsum("ni,tnj->tij", ref, now)
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(np.einsum("tji,tkj->tik", vt, u)))
    fix = np.ones((len(h), 3))
    fix[:, 2] = d
    return np.asarray(np.einsum("tji,tj,tkj->tik", vt, fix, u))


def joint_rotations(positions: np.ndarray, parents: np.ndarray, body: np.ndarray) -> np.ndarray:
    """World rotations ``(T, J, 3, 3)`` of each joint relative to frame 0 (identity there),
    from positions ``(T, J, 3)`` (see the module docstring). Joints outside ``body`` and
    joints without a neighbour keep the identity."""
    t, j = positions.shape[:2]
    out = np.tile(np.eye(3), (t, j, 1, 1))
    inside = set(np.asarray(body).tolist())
    for k in inside:
        near = [c for c in range(j) if parents[c] == k and c in inside]
        if parents[k] in inside:
            near.append(int(parents[k]))
        vec = positions[:, near] - positions[:, k : k + 1]  # (T, N, 3)
        keep = np.linalg.norm(vec[0], axis=1) > _MIN_BONE_M
        vec = vec[:, keep]
        if vec.shape[1] == 0:
            continue
        unit = vec / np.maximum(np.linalg.norm(vec, axis=2, keepdims=True), 1e-12)
        if unit.shape[1] == 1:
            out[:, k] = _shortest(np.broadcast_to(unit[0, 0], (t, 3)), unit[:, 0])
        else:
            out[:, k] = _kabsch(unit[0], unit)
    return out


def run_clip(run: CharacterRun, spec: CharacterSpec) -> Clip:
    """The character's run as a clip of its skeleton (contacts where predicted > 0.5; its
    bones named in ``meta["bones"]``, since predicted bones stretch)."""
    pos = run.joints @ _TO_CLIP.T
    body = spec.body_joints
    root = int(body[0]) if len(body) else 0
    root_pos = pos[:, root].copy()
    root_pos[:, 1] = 0.0
    yaw = run.root[:, 2]
    forward = np.stack([np.cos(yaw), np.sin(yaw), np.zeros_like(yaw)], axis=1) @ _TO_CLIP.T
    return Clip(
        fps=spec.fps,
        joint_names=spec.joint_names,
        parents=spec.parents.copy(),
        positions=pos,
        rotations=joint_rotations(pos, spec.parents, body),
        root_position=root_pos,
        root_forward=forward,
        contacts=run.contacts > 0.5,
        contact_names=tuple(spec.joint_names[k] for k in spec.contact_joints),
        phase=np.mod(run.phase, 2 * np.pi),
        skeleton=spec.skeleton,
        source="character",
        meta={
            "root_joint": spec.joint_names[root],
            "label": "character (PFNN)",
            "bones": [[int(spec.parents[j]), int(j)] for j in spec.bones],
        },
    )
