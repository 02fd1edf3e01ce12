"""PFNN training rows ``(X, Y, P)`` from labelled clips.

Per frame ``t`` (one control step is one frame, ``1 / fps``):

Inputs ``X`` (groups of the input layout, in order):
    ``traj_pos`` ``(S, 2)`` and ``traj_dir`` ``(S, 2)``: the S trajectory samples (offsets of
    :func:`robopfnn.motion.trajectory.sample_offsets`, about ±1 s) of the root on the
    floor, position [m] and unit facing, as ``(forward, left)`` in the root frame at ``t``;
    ``traj_<kind>`` ``(S, V)``: the one-hot label of each kind (``gait``, ``content``, ``style``)
    at each sample; ``joint_pos`` ``(J, 3)`` [m] and ``joint_vel`` ``(J, 3)`` [m/s] in the root
    frame at ``t`` (x forward, y left, z up; origin on the floor under the root).
    The clips carry no environment, so no environment features are produced.

Outputs ``Y``:
    ``joint_pos_next`` ``(J, 3)`` and ``joint_vel_next`` ``(J, 3)`` at ``t + 1`` in the root frame
    at ``t + 1``; ``root_motion`` ``(3,)``: forward and left root displacement [m] from ``t`` to
    ``t + 1`` in the frame at ``t`` and the heading change [rad]; ``phase_delta`` ``(1,)``: phase
    increment [rad] in ``[0, 2 pi)``; ``contacts`` ``(K,)`` at ``t + 1`` (0/1); ``traj_next_pos``
    and ``traj_next_dir`` ``(S_future, 2)``: the future samples (positive offsets) at ``t + 1`` in
    the frame at ``t + 1``.

``P`` is the phase at ``t``. Only frames whose whole trajectory window (at ``t`` and ``t + 1``)
lies inside the clip give rows, as in the original; shorter clips give none.

``meta["character"]`` holds what a character runtime needs beyond the layouts (the skeleton,
the clips' own bone lengths, foot sliding, joint and speed ranges):
:func:`robopfnn.motion.mocap_figures.character_reference`.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from robopfnn.dataset import Dataset
from robopfnn.errors import ConfigError
from robopfnn.geometry import TWO_PI
from robopfnn.layout import Layout
from robopfnn.motion.clip import UP_AXIS, Clip, common_label_kinds, ground, label_vocabulary, mirror
from robopfnn.motion.clip import resample as resample_clip
from robopfnn.motion.mocap_figures import character_reference
from robopfnn.motion.trajectory import local_trajectory, root_motion, sample_offsets, to_root_frame

log = logging.getLogger(__name__)
_UP = np.eye(3)[UP_AXIS]


@dataclass(frozen=True)
class FeatureConfig:
    """How clips become rows.

    Attributes:
        n_samples: Trajectory samples (12 in the original).
        window_s: Past (and future) span of the trajectory [s].
        label_kinds: Label kinds to one-hot per sample; ``None``: every kind all clips have.
        fps: Resample every clip to this rate first; ``None``: all clips must share one rate.
        mirror: Also add every clip mirrored left/right (doubles the data).
        robot: Name stored as ``meta["robot"]``; default ``"mocap-<skeleton>"``.
        trajectory_weight: Training weight of the trajectory input groups.
        unset_labels: Per label kind, the share of rows (drawn at random, seeded) whose
            one-hots of that kind are all zero: the network also learns the motion with no
            name of that kind given (the mocap pooled over its names), which a character
            runs when none is asked for (``meta["character"]["label_unset"]``).
        seed: Seed of the rows ``unset_labels`` draws.
    """

    n_samples: int = 12
    window_s: float = 1.0
    label_kinds: tuple[str, ...] | None = None
    fps: float | None = None
    mirror: bool = False
    robot: str | None = None
    trajectory_weight: float = 1.0
    unset_labels: tuple[tuple[str, float], ...] = ()
    seed: int = 0

    def __post_init__(self) -> None:
        for kind, share in self.unset_labels:
            if not 0 <= share < 1:
                raise ConfigError(f"FeatureConfig.unset_labels: share of {kind!r} must lie in "
                                  f"[0, 1), got {share}")  # fmt: skip
        if self.n_samples < 2:
            raise ConfigError("FeatureConfig.n_samples must be >= 2")
        if not self.window_s > 0:
            raise ConfigError("FeatureConfig.window_s must be > 0")
        if self.fps is not None and not self.fps > 0:
            raise ConfigError("FeatureConfig.fps must be > 0")


@dataclass(frozen=True)
class _Spec:
    offsets: np.ndarray
    kinds: tuple[str, ...]
    vocab: dict[str, tuple[str, ...]]
    n_joints: int
    n_contacts: int


def _layouts(spec: _Spec, cfg: FeatureConfig) -> tuple[Layout, Layout]:
    s = len(spec.offsets)
    s_future = int(np.count_nonzero(spec.offsets > 0))
    w = cfg.trajectory_weight
    inputs: list[tuple[str, int, float]] = [("traj_pos", 2 * s, w), ("traj_dir", 2 * s, w)]
    inputs += [(f"traj_{k}", s * len(spec.vocab[k]), w) for k in spec.kinds]
    inputs += [("joint_pos", 3 * spec.n_joints, 1.0), ("joint_vel", 3 * spec.n_joints, 1.0)]
    outputs = [
        ("joint_pos_next", 3 * spec.n_joints),
        ("joint_vel_next", 3 * spec.n_joints),
        ("root_motion", 3),
        ("phase_delta", 1),
        ("contacts", spec.n_contacts),
        ("traj_next_pos", 2 * s_future),
        ("traj_next_dir", 2 * s_future),
    ]
    return Layout.of(*inputs), Layout.of(*outputs)


def clip_rows(clip: Clip, spec: _Spec) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(X, Y, P)`` of one clip (possibly zero rows)."""
    off = spec.offsets
    lo = int(-off.min())
    hi = clip.n_frames - 2 - int(off.max())
    if hi < lo:
        return np.zeros((0, 0)), np.zeros((0, 0)), np.zeros(0)
    t = np.arange(lo, hi + 1)
    gpos = ground(clip.root_position)
    gdir = ground(clip.root_forward)
    gdir = gdir / np.maximum(np.linalg.norm(gdir, axis=1, keepdims=True), 1e-12)
    tp, td = local_trajectory(gpos, gdir, t, off)
    n = len(t)
    cols: list[np.ndarray] = [tp.reshape(n, -1), td.reshape(n, -1)]
    idx = np.clip(t[:, None] + off[None, :], 0, clip.n_frames - 1)
    for kind in spec.kinds:
        oh = clip.one_hot(kind, spec.vocab[kind])  # (F, V)
        cols.append(oh[idx].reshape(n, -1))
    pos_rel = clip.positions - clip.root_position[:, None, :]
    local_pos = to_root_frame(pos_rel, clip.root_forward, _UP)  # (F, J, 3)
    vel = np.gradient(clip.positions, axis=0) * clip.fps
    local_vel = to_root_frame(vel, clip.root_forward, _UP)
    cols += [local_pos[t].reshape(n, -1), local_vel[t].reshape(n, -1)]
    x = np.concatenate(cols, axis=1)

    future = off > 0
    tpn, tdn = local_trajectory(gpos, gdir, t + 1, off[future])
    dphase = np.mod(clip.phase[t + 1] - clip.phase[t], TWO_PI)
    y = np.concatenate(
        [
            local_pos[t + 1].reshape(n, -1),
            local_vel[t + 1].reshape(n, -1),
            root_motion(gpos, gdir, t),
            dphase[:, None],
            clip.contacts[t + 1].astype(np.float64),
            tpn.reshape(n, -1),
            tdn.reshape(n, -1),
        ],
        axis=1,
    )
    return x, y, clip.phase[t]


STILL_M = 0.03
"""A row stands still where every trajectory sample lies within this of the root [m]."""


def _still_rows(x: np.ndarray, layout: Layout) -> np.ndarray:
    """Rows whose whole trajectory window stays within :data:`STILL_M` of the root ``(N,)``."""
    traj = x[:, layout.slice("traj_pos")].reshape(len(x), -1, 2)
    return np.asarray(np.all(np.linalg.norm(traj, axis=2) < STILL_M, axis=1))


def _unset_labels(
    x: np.ndarray, layout: Layout, spec: _Spec, cfg: FeatureConfig
) -> dict[str, float]:
    """Zero the one-hots of ``cfg.unset_labels`` kinds on their share of rows (in place);
    returns the shares actually unset."""
    rng = np.random.default_rng(cfg.seed)
    out: dict[str, float] = {}
    for kind, share in cfg.unset_labels:
        if kind not in spec.kinds:
            raise ConfigError(f"cannot unset label {kind!r}: the rows one-hot {list(spec.kinds)}")
        rows = rng.random(len(x)) < share
        x[np.ix_(rows, np.arange(*layout.slice(f"traj_{kind}").indices(x.shape[1])))] = 0.0
        out[kind] = round(float(rows.mean()), 4)
    return out


def build_dataset(clips: Sequence[Clip], config: FeatureConfig | None = None) -> Dataset:
    """Rows of all ``clips`` (one skeleton) as a :class:`~robopfnn.dataset.Dataset`.

    Raises:
        ConfigError: No clips, clips of different skeletons or rates, or no clip long enough.
    """
    cfg = config or FeatureConfig()
    if not clips:
        raise ConfigError("no clips to build a dataset from")
    if cfg.fps is not None:
        clips = [resample_clip(c, cfg.fps) for c in clips]
    first = clips[0]
    _check_same_skeleton(clips)
    kinds = cfg.label_kinds if cfg.label_kinds is not None else common_label_kinds(clips)
    for k in kinds:
        missing = [c.source for c in clips if k not in c.labels]
        if missing:
            raise ConfigError(f"label kind {k!r} missing in {missing[0]}")
    spec = _Spec(
        offsets=sample_offsets(first.fps, cfg.n_samples, cfg.window_s),
        kinds=tuple(kinds),
        vocab={k: label_vocabulary(clips, k) for k in kinds},
        n_joints=first.n_joints,
        n_contacts=len(first.contact_names),
    )
    in_layout, out_layout = _layouts(spec, cfg)
    xs, ys, ps, eps, skipped = _all_rows(clips, spec, cfg.mirror)
    if skipped:
        log.info(
            "%d clip(s) (mirrored copies counted) too short for the trajectory window", len(skipped)
        )
    if not xs:
        raise ConfigError(
            f"no clip is longer than the trajectory window ({spec.offsets.min()}..+"
            f"{spec.offsets.max()} frames + 1)"
        )
    x_all = np.concatenate(xs)
    unset = _unset_labels(x_all, in_layout, spec, cfg)
    joint_pos = x_all[:, in_layout.slice("joint_pos")].reshape(len(x_all), spec.n_joints, 3)
    meta = {
        "robot": cfg.robot or f"mocap-{first.skeleton}",
        "skeleton": first.skeleton,
        "joint_names": list(first.joint_names),
        "contact_names": list(first.contact_names),
        "control_period_s": 1.0 / first.fps,
        "fps": first.fps,
        "trajectory_offsets": spec.offsets.tolist(),
        "label_vocabulary": {k: list(v) for k, v in spec.vocab.items()},
        "frame": "root frame: x forward, y left, z up [m]; floor under the root",
        "mirrored": cfg.mirror,
        "sources": [c.source for c in clips],
        "skipped_short": skipped,
        "character": {
            **character_reference(clips, joint_pos, spec.vocab, _still_rows(x_all, in_layout)),
            "trajectory_offsets": spec.offsets.tolist(),
            "label_vocabulary": {k: list(v) for k, v in spec.vocab.items()},
            "label_unset": unset,
        },
    }
    return Dataset(
        X=x_all.astype(np.float32),
        Y=np.concatenate(ys).astype(np.float32),
        P=np.concatenate(ps).astype(np.float32),
        input_layout=in_layout,
        output_layout=out_layout,
        meta=meta,
        episode=np.concatenate(eps),
    )


def _check_same_skeleton(clips: Sequence[Clip]) -> None:
    """Refuse clips whose joints, feet, frame rate or skeleton kind differ from the first's."""
    first = clips[0]
    for c in clips[1:]:
        if c.joint_names != first.joint_names or c.contact_names != first.contact_names:
            raise ConfigError(
                f"{c.source}: skeleton differs from {first.source} (joints or feet); "
                "build one dataset per skeleton"
            )
        if c.fps != first.fps:
            raise ConfigError(
                f"{c.source}: {c.fps} fps but {first.source} has {first.fps}; pass a target fps"
            )
        if c.skeleton != first.skeleton:
            raise ConfigError(
                f"{c.source}: skeleton {c.skeleton}, {first.source}: {first.skeleton}"
            )


def _all_rows(
    clips: Sequence[Clip], spec: _Spec, mirrored: bool
) -> tuple[list[np.ndarray], list[np.ndarray], list[np.ndarray], list[np.ndarray], list[str]]:
    """Rows of every clip (and its mirror image): ``X``, ``Y``, ``P`` and episode parts.

    A clip and its mirror share the clip's episode index, so a validation split by episode
    never puts one in training and the other in validation. Also returns the sources too
    short for the trajectory window.
    """
    xs, ys, ps, eps = [], [], [], []
    skipped = []
    for i, c in enumerate(clips):
        variants = [c, mirror(c)] if mirrored else [c]
        for v in variants:
            x, y, p = clip_rows(v, spec)
            if len(p) == 0:
                skipped.append(v.source)
                continue
            xs.append(x)
            ys.append(y)
            ps.append(p)
            eps.append(np.full(len(p), i, dtype=np.int64))
    return xs, ys, ps, eps, skipped
