"""Where a foot meets the floor: its contact points, heel and toe, in the foot's own frame.

A mocap foot is a chain of joints: the ankle (the top joint of a
:class:`~robopfnn.motion.contacts.FootGroup`, e.g. Bandai's ``Foot_L``, the dog's ``LeftHand``)
and the joints below it (toes, End Sites). None of them is a heel: the ankle sits several
centimetres above the floor and moves fast while the foot rolls onto the floor at heel strike,
when the heel, not the ankle, is the still point. So each foot gets

- **toe points**: the joints below the ankle (the toe joint, and the End Site where it lies
  apart from the toe joint), as they are;
- a **heel point**, rigid in the ankle's frame: the ankle moved down onto the sole and back
  along the foot, ``heel = ankle + R_ankle (d h - f b)`` with

  - ``d`` the world down direction in the ankle's frame and ``h`` the ankle's height above
    the lowest toe point, both medians over the frames in which the foot stands flat (every
    foot joint within ``flat_height`` of its own planted height and still); where the clip
    has fewer than ``min_flat_frames`` such frames, the frames of the lowest ankle;
  - ``f`` the unit ankle-to-toe direction in the sole plane (perpendicular to ``d``) and
    ``b = heel_back * |ankle-to-toe in the sole plane|``: the human heel's contact lies
    behind the ankle by about 0.3 (pad centre) to 0.5 (back edge, first down at heel strike)
    of the ankle-to-ball distance; 0.4 is used. A dog's paw, nearly vertical, gets its heel
    point just behind and below the wrist or hock, on the pads.

Everything is in the units of the positions and derived from the clip itself, so the same
rule serves a human, a dog, or a skeleton not seen before.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

HEEL_BACK = 0.4
"""Heel contact behind the ankle, as a fraction of the ankle-to-toe distance on the sole."""

SAME_POINT_M = 1e-3
"""Joints closer than this [m] (median over the clip) are one contact point."""

MIN_FLAT_FRAMES = 3
"""Fewest flat-stance frames the heel is placed from; fewer: the lowest-ankle frames."""


@dataclass(frozen=True)
class FootPoints:
    """The contact points of one foot.

    Attributes:
        name: The foot (its ankle joint's name, also its contact column's name).
        ankle: Index of the ankle joint.
        toes: Indices of the toe points (joints below the ankle, duplicates dropped).
        heel_offset: Heel point in the ankle's frame ``(3,)`` [units of the positions].
        point_names: Names of the points in :func:`point_positions` order: ``<foot>_heel``,
            then the toe joints' names.
    """

    name: str
    ankle: int
    toes: tuple[int, ...]
    heel_offset: np.ndarray
    point_names: tuple[str, ...]

    @property
    def n_points(self) -> int:
        """Number of contact points (heel and toes)."""
        return 1 + len(self.toes)


def point_speed(positions: np.ndarray, fps: float) -> np.ndarray:
    """Speed [units/s] of points ``(F, P, 3)`` -> ``(F, P)`` by central differences."""
    if len(positions) < 2:
        return np.zeros(positions.shape[:2])
    return np.linalg.norm(np.gradient(positions, axis=0), axis=-1) * fps


def still_speed(positions: np.ndarray, fps: float) -> np.ndarray:
    """The lesser of the speeds [units/s] into and out of each frame, ``(F, P, 3)`` ->
    ``(F, P)``: a point that arrives and stops, or stands and leaves, is still at that frame
    (a central difference would smear the touchdown and the lift-off by half a frame)."""
    if len(positions) < 2:
        return np.zeros(positions.shape[:2])
    step = np.linalg.norm(np.diff(positions, axis=0), axis=-1) * fps  # (F-1, P)
    into = np.concatenate([step[:1], step])
    out = np.concatenate([step, step[-1:]])
    return np.minimum(into, out)


def distinct_points(positions: np.ndarray, joints: tuple[int, ...], tol: float) -> tuple[int, ...]:
    """``joints`` without those lying within ``tol`` (median distance) of an earlier one."""
    keep: list[int] = []
    for j in joints:
        if all(np.median(np.linalg.norm(positions[:, j] - positions[:, k], axis=-1)) > tol
               for k in keep):  # fmt: skip
            keep.append(j)
    return tuple(keep)


def flat_frames(
    heights: np.ndarray, speeds: np.ndarray, height_tol: float, speed_tol: float, min_frames: int
) -> np.ndarray:
    """Frames ``(N,)`` in which a foot stands flat, from its joints' heights and speeds ``(F, P)``.

    Flat: every joint within ``height_tol`` of its own 5th-percentile height and slower than
    ``speed_tol``. Fewer than ``min_frames`` such frames: the ``min_frames`` frames (at least
    5 % of the clip) with the lowest first joint (the ankle).
    """
    planted = np.percentile(heights, 5, axis=0)
    flat = np.all((heights - planted < height_tol) & (speeds < speed_tol), axis=1)
    if np.count_nonzero(flat) >= min_frames:
        return np.flatnonzero(flat)
    n = min(len(heights), max(min_frames, len(heights) // 20))
    return np.argsort(heights[:, 0], kind="stable")[:n]


def heel_offset(
    ankle_pos: np.ndarray,
    ankle_rot: np.ndarray,
    toe_pos: np.ndarray,
    up: np.ndarray,
    heel_back: float = HEEL_BACK,
) -> np.ndarray:
    """Heel point in the ankle's frame ``(3,)`` from flat-stance frames (module docstring).

    Args:
        ankle_pos: Ankle positions ``(N, 3)`` over flat-stance frames.
        ankle_rot: Ankle world rotations ``(N, 3, 3)`` (local to world).
        toe_pos: Lowest toe point's positions ``(N, 3)``.
        up: Unit world up ``(3,)``.
        heel_back: Heel behind the ankle, fraction of the ankle-to-toe distance on the sole.
    """
    down = np.einsum("nji,j->ni", ankle_rot, -up)  # R^T (-up), ankle frame
    d = np.median(down, axis=0)
    d /= np.linalg.norm(d)
    h = float(np.median((ankle_pos - toe_pos) @ up))
    to_toe = np.median(np.einsum("nji,nj->ni", ankle_rot, toe_pos - ankle_pos), axis=0)
    along = to_toe - (to_toe @ d) * d
    length = float(np.linalg.norm(along))
    f = along / length if length > 0 else np.zeros(3)
    return d * max(h, 0.0) - f * heel_back * length


def foot_points(
    positions: np.ndarray,
    rotations: np.ndarray,
    names: Sequence[str],
    joints: Sequence[int],
    fps: float,
    height_tol: float,
    speed_tol: float,
    up_axis: int = 1,
) -> FootPoints:
    """Contact points of one foot: its ankle ``joints[0]``, toes ``joints[1:]`` and a heel.

    Args:
        positions: World joint positions ``(F, J, 3)`` [m].
        rotations: World joint rotations ``(F, J, 3, 3)`` (local to world).
        names: Joint names ``(J,)``.
        joints: The foot's joints, ankle first.
        fps: Frame rate [1/s].
        height_tol: Height above its planted height a joint of a flat foot may have [m].
        speed_tol: Speed below which a joint counts as still [m/s].
        up_axis: Index of the vertical axis.
    """
    ankle = int(joints[0])
    toes = distinct_points(positions, tuple(int(j) for j in joints[1:]), SAME_POINT_M)
    toes = toes or (ankle,)
    pts = positions[:, [ankle, *toes]]
    h = pts[..., up_axis]
    rows = flat_frames(h, point_speed(pts, fps), height_tol, speed_tol, MIN_FLAT_FRAMES)
    low_toe = toes[int(np.argmin(np.percentile(h[:, 1:], 5, axis=0)))]
    up = np.eye(3)[up_axis]
    off = heel_offset(positions[rows, ankle], rotations[rows, ankle], positions[rows, low_toe], up)
    return FootPoints(
        name=names[ankle],
        ankle=ankle,
        toes=toes,
        heel_offset=off,
        point_names=(f"{names[ankle]}_heel", *(names[j] for j in toes)),
    )


def point_positions(positions: np.ndarray, rotations: np.ndarray, fp: FootPoints) -> np.ndarray:
    """World positions ``(F, P, 3)`` of a foot's contact points: the heel, then the toes."""
    heel = positions[:, fp.ankle] + rotations[:, fp.ankle] @ fp.heel_offset
    return np.concatenate([heel[:, None], positions[:, list(fp.toes)]], axis=1)
