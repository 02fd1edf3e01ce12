"""Foot contacts and the ground fit, from the feet's contact points.

Ground fit (documented, used by labelling): the floor is the **10th percentile of the height
of the lowest foot point over the frames in which that point is nearly still** (speed below
``ContactConfig.still_m_s``): planted feet define the floor, a kick or a jump does not, and a
low percentile rather than the median keeps the floor on the lowest level where the subject
also stood on something higher (one dog clip climbs onto a 0.75 m box); if no point is ever
still, the 5th percentile of the lowest point is used. Clips are shifted so the
floor is at height 0.

Contacts (:func:`detect_contacts`) are labelled per **contact point** of each foot: its heel
and its toes (:mod:`robopfnn.motion.foot_points`), not its ankle, which sits high and moves
fast while the foot rolls onto the floor at heel strike. A point touches down when it is
within ``height_on`` of its planted height (a toe's 5th-percentile height; the heel's is the
lowest toe's) and slower than ``speed_on``, and stays down until it rises above
``height_off`` or moves faster than ``speed_off`` (hysteresis: the ``off`` thresholds are
``release`` times the ``on`` ones, so a point hovering at the edge does not chatter). A
point's speed at a frame is the lesser of its speeds into and out of that frame, so a
touchdown or a lift-off is not smeared over the frames around it. A foot is in stance when
any of its points is in contact; stance or flight runs shorter than ``min_run_s`` are removed.

The thresholds come from the body's size, not from one data set: heights are fractions of
the leg length (the leg's bones up to the hips or chest plus the ankle's height), speeds
fractions of ``sqrt(g * leg)`` (bodies of different size walk alike at equal Froude number),
so a human (leg about 0.94 m: touchdown within 3.8 cm and 0.37 m/s) and a dog (about 0.62 m:
2.5 cm, 0.29 m/s) are labelled by one rule. At a fast gait a planted mocap paw slips, so a
point may also touch down while slower than ``slip`` times the body's horizontal speed.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from robopfnn.errors import ConfigError
from robopfnn.motion.foot_points import (
    FootPoints,
    foot_points,
    point_positions,
    point_speed,
    still_speed,
)
from robopfnn.motion.trajectory import gaussian_smooth

_LEFT = re.compile(r"Left|left|LEFT|^L(?=[A-Z_.\-])|^l(?=[_.\-])|[_.\-][Ll]$|(?<=[a-z])L$")
_RIGHT = re.compile(r"Right|right|RIGHT|^R(?=[A-Z_.\-])|^r(?=[_.\-])|[_.\-][Rr]$|(?<=[a-z])R$")
_HIND = re.compile(r"foot|toe|ankle|heel", re.IGNORECASE)
_FRONT = re.compile(r"hand|wrist|finger|paw", re.IGNORECASE)


GRAVITY_M_S2 = 9.81
"""Standard gravity [m/s^2]: speeds scale with ``sqrt(g * leg)`` (the Froude number)."""


@dataclass(frozen=True)
class ContactConfig:
    """Contact thresholds, relative to the body's size (see the module docstring).

    Attributes:
        height: Height above a point's planted height at which it touches down, as a
            fraction of the leg length.
        speed: Speed below which a point touches down, as a fraction of ``sqrt(g * leg)``.
        release: Hysteresis: a point in contact leaves it only above ``release`` times the
            height or the speed it touched down under (>= 1).
        slip: A point also touches down while slower than this fraction of the body's
            horizontal speed: at a fast gait a planted paw's mocap point slips (at 3 m/s the
            shared dog's forepaw tips move at 1-2 m/s on the floor), while a swinging foot
            moves faster than the body.
        min_run_s: Contact or flight runs of a foot shorter than this are removed [s].
        still_m_s: Speed below which a foot point counts as still for the ground fit [m/s]
            (the fit runs before the skeleton's size is known).
    """

    height: float = 0.04
    speed: float = 0.12
    release: float = 1.5
    slip: float = 0.35
    min_run_s: float = 0.06
    still_m_s: float = 0.45

    def __post_init__(self) -> None:
        if self.slip < 0:
            raise ConfigError("ContactConfig.slip must be >= 0")
        for name in ("height", "speed", "still_m_s"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"ContactConfig.{name} must be > 0")
        if not self.release >= 1:
            raise ConfigError("ContactConfig.release must be >= 1")
        if self.min_run_s < 0:
            raise ConfigError("ContactConfig.min_run_s must be >= 0")

    def thresholds(self, leg_m: float) -> Thresholds:
        """The thresholds in metres and seconds for a body whose legs are ``leg_m`` long."""
        h = self.height * leg_m
        v = self.speed * float(np.sqrt(GRAVITY_M_S2 * leg_m))
        return Thresholds(h, v, h * self.release, v * self.release)


@dataclass(frozen=True)
class Thresholds:
    """Contact thresholds of one body: touch down below both ``*_on``, lift off above either
    ``*_off``.

    Attributes:
        height_on_m: Height above the planted height to touch down under [m].
        speed_on_m_s: Speed to touch down under [m/s].
        height_off_m: Height above the planted height to lift off over [m].
        speed_off_m_s: Speed to lift off over [m/s].
    """

    height_on_m: float
    speed_on_m_s: float
    height_off_m: float
    speed_off_m_s: float


@dataclass(frozen=True)
class FootGroup:
    """The joints of one foot: ``name`` (its main joint) and ``joints`` (indices)."""

    name: str
    joints: tuple[int, ...]


def side_of(name: str) -> str | None:
    """``"left"``, ``"right"`` or ``None`` from a joint name's usual side markers."""
    if _LEFT.search(name):
        return "left"
    if _RIGHT.search(name):
        return "right"
    return None


def _descendants(parents: np.ndarray, j: int) -> list[int]:
    out = [j]
    for k in range(j + 1, len(parents)):
        if parents[k] in out:
            out.append(k)
    return out


def foot_groups(names: Sequence[str], parents: np.ndarray, skeleton: str) -> list[FootGroup]:
    """The feet of a skeleton, found by name, in the order contacts are stored.

    Biped: ``[left, right]`` from joints named foot/toe/ankle/heel. Quadruped: ``[left front,
    right front, left hind, right hind]``, front feet named hand/wrist/paw (the dog's forepaws
    are ``LeftHand``), hind feet named foot/toe. A group is the topmost such joint and all
    joints below it (toes, End Sites).
    """
    if skeleton == "biped":
        wanted = [("left", _HIND), ("right", _HIND)]
    elif skeleton == "quadruped":
        wanted = [("left", _FRONT), ("right", _FRONT), ("left", _HIND), ("right", _HIND)]
    else:
        raise ConfigError(f"no feet for skeleton {skeleton!r}")
    groups = []
    for side, pattern in wanted:
        top = next(
            (
                j
                for j, n in enumerate(names)
                if pattern.search(n) and side_of(n) == side and not n.endswith("_end")
            ),
            None,
        )
        if top is None:
            raise ConfigError(
                f"cannot find the {side} {pattern.pattern.split('|')[0]} of a {skeleton} among "
                f"joints {', '.join(names)}"
            )
        groups.append(FootGroup(names[top], tuple(_descendants(parents, top))))
    return groups


def fit_ground(
    positions: np.ndarray,
    foot_joints: Sequence[int],
    fps: float,
    up_axis: int = 1,
    config: ContactConfig | None = None,
) -> float:
    """Floor height [units of ``positions``] from planted feet (see the module docstring).

    Args:
        positions: World joint positions ``(F, J, 3)`` [m].
        foot_joints: Indices of all foot points.
        fps: Frame rate [1/s].
        up_axis: Index of the vertical axis.
        config: Supplies the stillness threshold.
    """
    cfg = config or ContactConfig()
    pts = positions[:, list(foot_joints)]
    h = pts[..., up_axis]  # (F, P)
    low = np.argmin(h, axis=1)
    rows = np.arange(len(h))
    lowest = h[rows, low]
    speed = point_speed(pts, fps)[rows, low]
    still = speed < cfg.still_m_s
    if np.count_nonzero(still) >= 3:
        return float(np.percentile(lowest[still], 10))
    return float(np.percentile(lowest, 5))


def remove_short_runs(flags: np.ndarray, min_len: int) -> np.ndarray:
    """Flip interior runs of equal values shorter than ``min_len`` frames ``(F,)`` bool.

    Short flight gaps are filled first, then short contacts dropped.
    """
    out = flags.astype(bool).copy()
    if min_len <= 1 or len(out) < 3:
        return out
    for value in (False, True):
        change = np.flatnonzero(np.diff(out.astype(np.int8))) + 1
        starts = np.concatenate([[0], change])
        ends = np.concatenate([change, [len(out)]])
        for s, e in zip(starts, ends, strict=True):
            if out[s] == value and e - s < min_len and s > 0 and e < len(out):
                out[s:e] = not value
    return out


def hysteresis(enter: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """Hysteresis along axis 0: on from a frame where ``enter`` holds for as long as ``keep``
    holds (``(F, ...)`` bool; ``enter`` implies ``keep``)."""
    enter = enter & keep
    f = np.arange(len(keep)).reshape((-1,) + (1,) * (keep.ndim - 1))
    last_enter = np.maximum.accumulate(np.where(enter, f, -1), axis=0)
    last_break = np.maximum.accumulate(np.where(keep, -1, f), axis=0)
    return keep & (last_enter > last_break)


def point_contacts(
    heights: np.ndarray, speeds: np.ndarray, th: Thresholds, slip_m_s: np.ndarray | float = 0.0
) -> np.ndarray:
    """Contacts ``(F, P)`` bool of points from their heights above their planted heights [m]
    and their speeds [m/s] ``(F, P)``, with hysteresis; a point may also touch down while
    slower than ``slip_m_s`` ``(F,)`` (scalar or per frame), and stay down while slower than
    ``release`` times that."""
    slip = np.broadcast_to(np.asarray(slip_m_s, dtype=np.float64), heights.shape[:1])[:, None]
    ratio = th.speed_off_m_s / th.speed_on_m_s
    enter = (heights < th.height_on_m) & (speeds < np.maximum(th.speed_on_m_s, slip))
    keep = (heights < th.height_off_m) & (speeds < np.maximum(th.speed_off_m_s, ratio * slip))
    return hysteresis(enter, keep)


def planted_heights(heights: np.ndarray) -> np.ndarray:
    """Height ``(P,)`` [m] of each contact point ``(F, P)`` (heel first) when planted: a toe's
    5th-percentile height; the heel's is the lowest toe's, as the heel is placed on the sole
    at that level (a heel's own low percentile would come from postures that put it below the
    sole's level, such as a sitting dog's hocks)."""
    planted = np.percentile(heights, 5, axis=0)
    planted[0] = planted[1:].min() if heights.shape[1] > 1 else planted[0]
    return planted


def body_speed(positions: np.ndarray, fps: float, up_axis: int = 1) -> np.ndarray:
    """Horizontal speed [m/s] ``(F,)`` of the centroid of all joints ``(F, J, 3)``, smoothed
    (Gaussian, sigma 0.1 s)."""
    centre = positions.mean(axis=1)
    centre[:, up_axis] = 0.0
    return gaussian_smooth(point_speed(centre[:, None], fps)[:, 0], 0.1 * fps)


def leg_length(parents: np.ndarray, positions: np.ndarray, ankle: int, up_axis: int = 1) -> float:
    """Length [m] of the leg above ``ankle``: its bones (median lengths) up to the first joint
    with two or more children (the hips, the chest), plus the ankle's planted height above
    the floor (positions with the floor at 0)."""
    children = np.bincount(parents[parents >= 0], minlength=len(parents))
    total = float(np.percentile(positions[:, ankle, up_axis], 5))
    j = ankle
    while parents[j] >= 0:
        p = int(parents[j])
        total += float(np.median(np.linalg.norm(positions[:, j] - positions[:, p], axis=-1)))
        j = p
        if children[j] >= 2:
            break
    return total


@dataclass(frozen=True)
class FootContacts:
    """Contacts of every foot and of each of its points.

    Attributes:
        feet: ``(F, K)`` bool, foot ``k`` in stance (any of its points in contact).
        points: The contact points of each foot.
        point_contacts: Per foot, ``(F, P_k)`` bool contacts of its points (heel first).
        leg_m: Leg length the thresholds were scaled by [m].
        thresholds: The thresholds used.
    """

    feet: np.ndarray
    points: tuple[FootPoints, ...]
    point_contacts: tuple[np.ndarray, ...]
    leg_m: float
    thresholds: Thresholds

    def heel(self, k: int) -> np.ndarray:
        """``(F,)`` bool contacts of foot ``k``'s heel point."""
        return self.point_contacts[k][:, 0]


def detect_contacts(
    positions: np.ndarray,
    rotations: np.ndarray,
    names: Sequence[str],
    parents: np.ndarray,
    groups: Sequence[FootGroup],
    fps: float,
    config: ContactConfig | None = None,
    up_axis: int = 1,
) -> FootContacts:
    """Per-point and per-foot contacts from world joint positions ``(F, J, 3)`` [m, floor at
    0] and rotations ``(F, J, 3, 3)`` (see the module docstring)."""
    cfg = config or ContactConfig()
    leg = float(np.mean([leg_length(parents, positions, g.joints[0], up_axis) for g in groups]))
    th = cfg.thresholds(leg)
    min_len = max(1, round(cfg.min_run_s * fps))
    slip = cfg.slip * body_speed(positions, fps, up_axis)
    feet = np.zeros((len(positions), len(groups)), dtype=bool)
    points, per_point = [], []
    for k, g in enumerate(groups):
        fp = foot_points(positions, rotations, names, g.joints, fps, th.height_on_m,
                         th.speed_on_m_s, up_axis)  # fmt: skip
        pts = point_positions(positions, rotations, fp)
        h = pts[..., up_axis]
        c = point_contacts(h - planted_heights(h), still_speed(pts, fps), th, slip)
        feet[:, k] = remove_short_runs(np.asarray(c.any(axis=1)), min_len)
        points.append(fp)
        per_point.append(c)
    return FootContacts(feet, tuple(points), tuple(per_point), leg, th)


def onsets(contact: np.ndarray) -> np.ndarray:
    """Frames where a contact starts (rising edges; a contact held from frame 0 is not one)."""
    c = contact.astype(np.int8)
    return np.flatnonzero(np.diff(c) == 1) + 1
