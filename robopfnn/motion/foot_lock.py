"""The pose a character shows: bones at the mocap's lengths, feet that stay where they land.

:func:`keep_bone_lengths` first puts every bone back to the mocap's median length along the
direction the network gave it, from the root outwards (the network predicts joint positions,
so its bones stretch a little from frame to frame).

A network's predicted foot drifts a little while it calls the foot down. As in the demo, each
foot whose predicted contact rises above ``on`` is locked where it is on that frame; while it
stays above ``off`` the shown foot is held there, and once it falls below, the shown foot
fades back to the predicted one over ``release_s``. The leg reaches the held foot by two-bone
IK: hip and the bone lengths of thigh and shin (the mocap's medians) fixed, the knee in the
plane of hip, held foot and predicted knee (so it bends the way the network bent it), and the
joints below the foot (toes, end sites) moved with it. A leg too short for the held foot
stretches straight towards it.

Only what is shown changes (:meth:`robopfnn.motion.character.Character.world_joints`); the
network is fed its own prediction, as the demo does. numpy only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robopfnn.errors import ConfigError


@dataclass(frozen=True)
class FootLockConfig:
    """Attributes:
    on: Predicted contact above which a free foot locks [-].
    off: Predicted contact below which a locked foot is released [-].
    release_s: Time the shown foot takes to rejoin the predicted one after a release [s].
    """

    on: float = 0.5
    off: float = 0.4
    release_s: float = 0.1

    def __post_init__(self) -> None:
        if not 0 < self.off <= self.on < 1:
            raise ConfigError("FootLockConfig needs 0 < off <= on < 1")
        if self.release_s < 0:
            raise ConfigError("FootLockConfig.release_s must be >= 0")


def keep_bone_lengths(
    joints: np.ndarray, parents: np.ndarray, lengths: np.ndarray, bones: np.ndarray
) -> np.ndarray:
    """``joints`` ``(J, 3)`` with each bone of ``bones`` (child joint indices, parents listed
    before children) at ``lengths[child]`` along its own direction; a joint below a moved one
    moves with it."""
    out = np.array(joints, dtype=float, copy=True)
    keep = set(np.asarray(bones).tolist())
    for j, p in enumerate(np.asarray(parents).tolist()):
        if p < 0:
            continue
        v = joints[j] - joints[p]
        n = float(np.linalg.norm(v))
        if j in keep and n > 1e-9:
            out[j] = out[p] + lengths[j] * v / n
        else:  # no bone to keep: where the parent's correction carries it
            out[j] = joints[j] + out[p] - joints[p]
    return out


def two_bone_ik(
    hip: np.ndarray, knee: np.ndarray, target: np.ndarray, thigh: float, shin: float
) -> tuple[np.ndarray, np.ndarray]:
    """Knee and foot ``(3,)`` of a leg from ``hip`` reaching ``target`` with bones ``thigh``
    and ``shin`` [m], the knee on the side of the given ``knee`` (see the module docstring)."""
    d = target - hip
    dist = float(np.linalg.norm(d))
    reach = thigh + shin
    if dist < 1e-9:
        return knee.copy(), target.copy()
    axis = d / dist
    if dist >= reach * (1 - 1e-9):  # too far (or straight): the leg points at the target
        return hip + thigh * axis, hip + reach * axis
    dist = max(dist, abs(thigh - shin) + 1e-9)
    along = (thigh**2 - shin**2 + dist**2) / (2 * dist)
    height = float(np.sqrt(max(thigh**2 - along**2, 0.0)))
    side = (knee - hip) - np.dot(knee - hip, axis) * axis
    n = float(np.linalg.norm(side))
    if n < 1e-9:  # the predicted knee lies on the line: bend forward in the horizontal
        side = np.cross(axis, np.array([0.0, 0.0, 1.0]))
        side = np.cross(side, axis)
        n = float(np.linalg.norm(side)) or 1.0
    return hip + along * axis + height * side / n, hip + dist * axis


class FootLock:
    """Holds a character's stance feet (see the module docstring).

    Args:
        parents: Parent index of each joint ``(J,)``.
        feet: The foot (contact) joints ``(K,)``, in the contact outputs' order.
        bone_lengths: The mocap's bone length of each joint to its parent ``(J,)`` [m].
        fps: Frames per second.
        cfg: Settings.
    """

    def __init__(
        self,
        parents: np.ndarray,
        feet: np.ndarray,
        bone_lengths: np.ndarray,
        fps: float,
        cfg: FootLockConfig | None = None,
    ) -> None:
        self.cfg = cfg or FootLockConfig()
        self.parents = np.asarray(parents, dtype=np.int64)
        self.feet = [int(f) for f in feet]
        self.lengths = np.asarray(bone_lengths, dtype=float)
        self._fade_frames = max(1, round(self.cfg.release_s * fps))
        self._chains = [self._chain(f) for f in self.feet]
        self._below = [self._descendants(f) for f in self.feet]
        self.reset()

    def _chain(self, foot: int) -> tuple[int, int] | None:
        knee = int(self.parents[foot])
        hip = int(self.parents[knee]) if knee >= 0 else -1
        return (hip, knee) if hip >= 0 else None

    def _descendants(self, j: int) -> list[int]:
        out, frontier = [], [j]
        while frontier:
            kids = [c for c in range(len(self.parents)) if self.parents[c] in frontier]
            out += kids
            frontier = kids
        return out

    def reset(self) -> None:
        """Free every foot."""
        self.locked: list[np.ndarray | None] = [None] * len(self.feet)
        self._fading: list[tuple[np.ndarray, int] | None] = [None] * len(self.feet)

    def __call__(self, joints: np.ndarray, contacts: np.ndarray) -> np.ndarray:
        """The shown joints ``(J, 3)`` for predicted world ``joints`` and ``contacts`` ``(K,)``."""
        out = np.array(joints, dtype=float, copy=True)
        for k, foot in enumerate(self.feet):
            target = self._target(k, out[foot], float(contacts[k]))
            if target is not None:
                self._place(out, k, target)
        return out

    def _target(self, k: int, predicted: np.ndarray, contact: float) -> np.ndarray | None:
        """Where foot ``k`` is shown this frame (None: as predicted); updates its lock."""
        c = self.cfg
        held = self.locked[k]
        if held is None and contact > c.on:
            self.locked[k] = held = predicted.copy()
            self._fading[k] = None
        elif held is not None and contact < c.off:
            self._fading[k] = (held, self._fade_frames)
            self.locked[k] = held = None
        if held is not None:
            return held
        fade = self._fading[k]
        if fade is None:
            return None
        start, left = fade
        self._fading[k] = (start, left - 1) if left > 1 else None
        w = (left - 1) / self._fade_frames
        return w * start + (1 - w) * predicted

    def _place(self, out: np.ndarray, k: int, target: np.ndarray) -> None:
        foot, chain = self.feet[k], self._chains[k]
        before = out[foot].copy()
        if chain is None:
            out[foot] = target
        else:
            hip, knee = chain
            out[knee], out[foot] = two_bone_ik(out[hip], out[knee], target,
                                               self.lengths[knee], self.lengths[foot])  # fmt: skip
        out[self._below[k]] += out[foot] - before
