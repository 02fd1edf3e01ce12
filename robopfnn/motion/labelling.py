"""From a BVH recording to a labelled :class:`~robopfnn.motion.clip.Clip`.

Steps (each its own module): forward kinematics (:mod:`robopfnn.motion.bvh`), units to metres, the
skeleton kind (``auto``: see :func:`guess_skeleton`), the
ground fit and contacts (:mod:`robopfnn.motion.contacts`), the root trajectory (the hips
projected on the floor, facing from the hip and shoulder pairs,
:mod:`robopfnn.motion.trajectory`), the phase
(:mod:`robopfnn.motion.phase_label`) and gait/style labels (:mod:`robopfnn.motion.styles`;
for a quadruped also the gait of its footfalls, ``footfall``, :mod:`robopfnn.motion.footfalls`).
"""

from __future__ import annotations

import logging
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from robopfnn.errors import ConfigError
from robopfnn.motion.bvh import BVH, read_bvh
from robopfnn.motion.clip import UP_AXIS, Clip, mirror_pairs, with_labels
from robopfnn.motion.contacts import (
    ContactConfig,
    FootContacts,
    FootGroup,
    detect_contacts,
    fit_ground,
    foot_groups,
    onsets,
    side_of,
)
from robopfnn.motion.footfalls import footfall_gait
from robopfnn.motion.phase_label import (
    PhaseConfig,
    biped_phase,
    boundary_agreement,
    contact_phase,
    cycle_boundaries,
    quadruped_phase,
)
from robopfnn.motion.styles import GaitConfig, bandai_labels, speed_gait
from robopfnn.motion.trajectory import facing_from_pairs

log = logging.getLogger(__name__)

_TORSO_PAIR = re.compile(r"shoulder|upperarm|clavicle|upleg|upperleg|thigh|hip", re.IGNORECASE)
_HIPS = re.compile(r"^(hips?|pelvis)$", re.IGNORECASE)
_UP = np.eye(3)[UP_AXIS]


@dataclass(frozen=True)
class LabelConfig:
    """Everything labelling needs beyond the file.

    Attributes:
        scale: File units to metres (0.01 for centimetres, as in both shared data sets).
        skeleton: ``"biped"``, ``"quadruped"`` or ``"auto"``.
        facing_smooth_s: Gaussian smoothing of the facing direction, sigma [s].
        agreement_tolerance_s: Tolerance for the quadruped sine/contact boundary check [s].
        contacts: Contact thresholds.
        phase: Phase settings.
        gait: Speed-to-gait thresholds.
    """

    scale: float = 0.01
    skeleton: str = "auto"
    facing_smooth_s: float = 0.1
    agreement_tolerance_s: float = 0.1
    contacts: ContactConfig = field(default_factory=ContactConfig)
    phase: PhaseConfig = field(default_factory=PhaseConfig)
    gait: GaitConfig = field(default_factory=GaitConfig)

    def __post_init__(self) -> None:
        if not self.scale > 0:
            raise ConfigError(f"LabelConfig.scale must be > 0, got {self.scale}")
        if self.skeleton not in ("biped", "quadruped", "auto"):
            raise ConfigError(f"skeleton must be biped, quadruped or auto, got {self.skeleton!r}")


def skeleton_points(
    bvh: BVH, scale: float
) -> tuple[tuple[str, ...], np.ndarray, np.ndarray, np.ndarray]:
    """Joint names, parents, world positions [m] ``(F, J, 3)`` and rotations of a BVH, with
    every End Site appended as a joint ``"<parent>_end"`` (always, even at zero offset, so that
    clips of one skeleton share one joint list: Bandai's "normal" clips have End Site offsets,
    the others zeros)."""
    pos, rot = bvh.forward_kinematics()
    names = list(bvh.names)
    parents = list(bvh.parents)
    keep = list(bvh.end_sites)
    if keep:
        par = np.array([p for p, _ in keep])
        off = np.stack([o for _, o in keep])
        ends = pos[:, par] + np.einsum("feij,ej->fei", rot[:, par], off)
        pos = np.concatenate([pos, ends], axis=1)
        rot = np.concatenate([rot, rot[:, par]], axis=1)
        names += [f"{bvh.names[p]}_end" for p in par]
        parents += [int(p) for p in par]
    return tuple(names), np.array(parents, dtype=np.int64), pos * scale, rot


def root_index(names: tuple[str, ...], parents: np.ndarray) -> int:
    """The body root: a joint named hips/pelvis, else the first joint with 3 or more children."""
    for j, n in enumerate(names):
        if _HIPS.match(n):
            return j
    counts = np.bincount(parents[parents >= 0], minlength=len(names))
    branch = np.flatnonzero(counts >= 3)
    return int(branch[0]) if branch.size else 0


def _chain_length(parents: np.ndarray, seg: np.ndarray, j: int, stop: int) -> float:
    total = 0.0
    while j >= 0 and j != stop:
        total += float(seg[j])
        j = int(parents[j])
    return total


def guess_skeleton(
    names: tuple[str, ...], parents: np.ndarray, positions: np.ndarray, root: int
) -> str:
    """``"quadruped"`` when the body is long for its legs, else ``"biped"``.

    Compares the bone length from the root (hips) up to the head with that from the root down
    to the first left foot: a human's torso is about 0.6 of its leg, the shared dog's about 1.2;
    the cut is at 0.9. Bone lengths are medians over the clip, so posture (sitting, rearing)
    does not change the verdict and every clip of one skeleton gets the same answer.
    """
    head = next((j for j, n in enumerate(names) if re.search("head", n, re.IGNORECASE)), None)
    foot = next(
        (
            j
            for j, n in enumerate(names)
            if re.search("foot|ankle", n, re.IGNORECASE) and side_of(n) == "left"
        ),
        None,
    )
    if head is None or foot is None:
        return "biped"
    par = np.maximum(parents, 0)
    seg = np.median(np.linalg.norm(positions - positions[:, par], axis=-1), axis=0)
    seg[parents < 0] = 0.0
    leg = _chain_length(parents, seg, foot, root)
    torso = _chain_length(parents, seg, head, root)
    return "quadruped" if leg > 0 and torso > 0.9 * leg else "biped"


def label_bvh(bvh: BVH, config: LabelConfig | None = None, source: str | Path = "") -> Clip:
    """Label one parsed BVH: contacts, phase, gait (and Bandai labels if ``source`` is one)."""
    cfg = config or LabelConfig()
    names, parents, pos, rot = skeleton_points(bvh, cfg.scale)
    fps = bvh.fps
    root = root_index(names, parents)
    skeleton = cfg.skeleton
    if skeleton == "auto":
        skeleton = guess_skeleton(names, parents, pos, root)
    groups = foot_groups(names, parents, skeleton)
    foot_joints = sorted({j for g in groups for j in g.joints})
    floor = fit_ground(pos, foot_joints, fps, UP_AXIS, cfg.contacts)
    pos = pos.copy()
    pos[..., UP_AXIS] -= floor
    found = detect_contacts(pos, rot, names, parents, groups, fps, cfg.contacts, UP_AXIS)
    contacts = found.feet

    root_pos = pos[:, root].copy()
    root_pos[:, UP_AXIS] = 0.0
    forward = _facing(names, pos, cfg.facing_smooth_s * fps, source)

    meta: dict[str, Any] = {
        "scale_to_m": cfg.scale,
        "ground_offset_m": floor,
        "root_joint": names[root],
        "source_fps": fps,
        **contact_meta(found),
    }
    if skeleton == "biped":
        phase = biped_phase(contacts[:, 0], contacts[:, 1], fps, cfg.phase)
        meta["phase_method"] = "biped contacts"
    else:
        phase, quad_meta = _quadruped_phase(pos, contacts, groups, fps, cfg)
        meta.update(quad_meta)
    clip = Clip(
        fps=fps,
        joint_names=names,
        parents=parents,
        positions=pos,
        rotations=rot,
        root_position=root_pos,
        root_forward=forward,
        contacts=contacts,
        contact_names=tuple(g.name for g in groups),
        phase=phase,
        skeleton=skeleton,
        source=str(source),
        meta=meta,
    )
    gait, gait_names = speed_gait(clip.speed(), fps, skeleton, cfg.gait)
    labels: dict[str, tuple[np.ndarray, tuple[str, ...]]] = {"gait": (gait, gait_names)}
    if skeleton == "quadruped" and len(groups) == 4:
        hips = pos[:, root, UP_AXIS]
        steps, step_names, found_strides = footfall_gait(contacts, clip.speed(), hips, fps)
        labels["footfall"] = (steps, step_names)
        meta["footfall_strides"] = len(found_strides)
    if source:
        labels.update(_bandai_labels(source, clip.n_frames))
    return with_labels(clip, labels)


def contact_meta(found: FootContacts) -> dict[str, Any]:
    """What a clip records of its contact detection: the leg length and thresholds, and per
    foot its contact points (names, heel offset in the ankle's frame [m]) and the share of
    frames each point is in contact."""
    th = found.thresholds
    return {
        "contact_leg_m": round(found.leg_m, 4),
        "contact_thresholds": {k: round(v, 4) for k, v in vars(th).items()},
        "contact_points": {
            fp.name: {
                "points": list(fp.point_names),
                "heel_offset_m": [round(float(x), 4) for x in fp.heel_offset],
                "contact_fraction": [round(float(x), 3) for x in c.mean(axis=0)],
            }
            for fp, c in zip(found.points, found.point_contacts, strict=True)
        },
    }


def _facing(
    names: tuple[str, ...], pos: np.ndarray, smooth_frames: float, source: str | Path
) -> np.ndarray:
    """Unit forward direction per frame ``(T, 3)`` from the left/right joint pairs.

    Torso pairs (shoulders, hips) are preferred: limbs swing across the body, the torso does not.
    """
    pairs = [(a, b) for a, b in mirror_pairs(names) if _TORSO_PAIR.search(a)] or mirror_pairs(names)
    if not pairs:
        raise ConfigError(f"{source}: no left/right joint pairs to find the facing direction")
    idx = {n: i for i, n in enumerate(names)}
    lefts = [idx[a] if side_of(a) == "left" else idx[b] for a, b in pairs]
    rights = [idx[b] if side_of(a) == "left" else idx[a] for a, b in pairs]
    return facing_from_pairs(pos[:, lefts], pos[:, rights], _UP, smooth_frames)


def _quadruped_phase(
    pos: np.ndarray,
    contacts: np.ndarray,
    groups: Sequence[FootGroup],
    fps: float,
    cfg: LabelConfig,
) -> tuple[np.ndarray, dict[str, Any]]:
    """Phase ``(T,)`` [rad] of a quadruped from the forepaws' sine fit, and what to record."""
    # the height of the left forepaw minus that of the right one: the pair swings in
    # antiphase in walk, trot and pace, so the difference is a clean sinusoid per stride and
    # the body's bobbing cancels (on walk/trot stretches of the shared dog the fit alone
    # puts a cycle boundary within 0.1 s of 93 % of touchdowns, against 73 % when fitting
    # the left forepaw's height alone)
    heights = [pos[:, list(g.joints), UP_AXIS].min(axis=1) for g in groups[:2]]
    signal = heights[0] - heights[1]
    phase, fit, offset = quadruped_phase(signal, contacts[:, 0], fps, cfg.phase)
    tol = max(1, round(cfg.agreement_tolerance_s * fps))
    touch = onsets(contacts[:, 0])
    touch = touch[fit.clear[touch]] if touch.size else touch
    agree, _ = boundary_agreement(cycle_boundaries(phase), touch, tol)
    meta: dict[str, Any] = dict(
        phase_method="quadruped sine fit",
        phase_reference=groups[0].name,
        phase_offset_range_rad=[float(offset.min()), float(offset.max())],
        phase_clear_fraction=float(np.mean(fit.clear)),
        phase_contact_agreement=agree,
        phase_agreement_tolerance_frames=tol,
    )
    contact_cycles = cycle_boundaries(contact_phase(contacts[:, 0], fps))
    meta["contact_phase_cycles"] = int(contact_cycles.size)
    return phase, meta


def _bandai_labels(source: str | Path, n: int) -> dict[str, tuple[np.ndarray, tuple[str, ...]]]:
    """Content and style labels ``(n,)`` from a Bandai file name; none for other files."""
    bandai = bandai_labels(source)
    if bandai is None:
        return {}
    return {
        "content": (np.full(n, bandai.contents.index(bandai.content)), bandai.contents),
        "style": (np.full(n, bandai.styles.index(bandai.style)), bandai.styles),
    }


def label_file(path: str | Path, config: LabelConfig | None = None) -> Clip:
    """Read and label one BVH file."""
    return label_bvh(read_bvh(path), config, source=Path(path))
