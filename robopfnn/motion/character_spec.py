"""What a PFNN trained on mocap says of its character: skeleton, layout, labels, ranges.

A model built by ``robopfnn dataset`` -> ``robopfnn train`` from labelled clips carries, in its
``train_config["character"]``, the figures of
:func:`robopfnn.motion.mocap_figures.character_reference`, and its layouts are those of
:mod:`robopfnn.motion.features`. :func:`character_spec` reads both and refuses a model that is
not a character's (a robot's model, or one trained before the figures travelled with it).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from robopfnn.command.command import CommandRanges
from robopfnn.errors import ModelMismatchError
from robopfnn.motion.styles import BIPED_GAITS, QUADRUPED_GAITS
from robopfnn.motion.trajectory import sample_offsets
from robopfnn.pfnn.modelfile import PFNNModel

CHARACTERS = {"human": "biped", "dog": "quadruped"}
"""Character names and the skeleton kind of the mocap each is trained on."""
INPUT_GROUPS = ("traj_pos", "traj_dir", "joint_pos", "joint_vel")
OUTPUT_GROUPS = ("joint_pos_next", "joint_vel_next", "root_motion", "phase_delta", "contacts",
                 "traj_next_pos", "traj_next_dir")  # fmt: skip
MOCAP_PREFIX = "mocap-"


@dataclass(frozen=True)
class CharacterSpec:
    """A character's skeleton, trajectory samples, labels and reference figures.

    Attributes:
        skeleton: ``"biped"`` or ``"quadruped"``.
        joint_names: ``(J,)`` in the model's column order.
        parents: ``(J,)`` parent indices, -1 for roots.
        body_joints: Joints that move with the body (drawn and judged).
        contact_joints: Joint index of each contact output ``(K,)``.
        fps: Frames per second; one network step per frame.
        offsets: Trajectory sample offsets ``(S,)`` [frames].
        vocab: Vocabulary of each one-hot label kind, in the input's order.
        label_default: The name each kind takes when nothing picks one.
        gaits: Gait names from slow to fast and the speeds between them [m/s].
        rest_pose_m: Root-frame pose a character starts in ``(J, 3)`` [m] (None: older
            models; the mean of the inputs then).
        label_unset: Label kinds the network also learnt with no name given, and the share
            of rows it did (:class:`robopfnn.motion.features.FeatureConfig`).
        runtime: The character's default runtime settings chosen for this model
            (:mod:`robopfnn.motion.character_tune`; empty: the runtime's own defaults).
        label_speeds: Per gait kind other than ``gait`` (a quadruped's ``footfall``), the
            median speed of each name in the mocap [m/s] (empty for older models).
        bone_lengths_m: The mocap's bone length of each joint to its parent ``(J,)`` [m].
        joint_lo_m, joint_hi_m: The mocap's range of each joint in the root frame ``(J, 3)``.
        mocap_sliding_m: Median foot sliding of the mocap's contacts [m/frame], or None.
        ranges: The commands the character follows (its mocap's speeds).
    """

    skeleton: str
    joint_names: tuple[str, ...]
    parents: np.ndarray
    body_joints: np.ndarray
    contact_joints: np.ndarray
    fps: float
    offsets: np.ndarray
    vocab: dict[str, tuple[str, ...]]
    label_default: dict[str, str]
    gaits: tuple[tuple[str, ...], tuple[float, ...]]
    label_speeds: dict[str, dict[str, float]]
    rest_pose_m: np.ndarray | None
    label_unset: dict[str, float]
    runtime: dict[str, float]
    bone_lengths_m: np.ndarray
    joint_lo_m: np.ndarray
    joint_hi_m: np.ndarray
    mocap_sliding_m: float | None
    ranges: CommandRanges

    @property
    def n_future(self) -> int:
        """Future trajectory samples."""
        return int(np.count_nonzero(self.offsets > 0))

    @property
    def sample_dt(self) -> float:
        """Time between trajectory samples [s]."""
        return float(self.offsets[1] - self.offsets[0]) / self.fps

    @property
    def bones(self) -> np.ndarray:
        """Body joints whose parent is a body joint and whose bone has a length ``(B,)``."""
        body = set(self.body_joints.tolist())
        keep = [j for j in self.body_joints if self.parents[j] in body
                and self.bone_lengths_m[j] > 1e-4]  # fmt: skip
        return np.asarray(keep, dtype=np.int64)


def _character_meta(model: PFNNModel) -> dict[str, Any]:
    meta = model.train_config.get("character")
    return meta if isinstance(meta, dict) else {}


def _label_speeds(
    model: PFNNModel, vocab: dict[str, tuple[str, ...]]
) -> dict[str, dict[str, float]]:
    stored = _character_meta(model).get("label_speeds_mps", {})
    return {k: {n: float(v) for n, v in per.items()} for k, per in stored.items()
            if k != "gait" and k in vocab}  # fmt: skip


def _label_unset(model: PFNNModel, vocab: dict[str, tuple[str, ...]]) -> dict[str, float]:
    stored = _character_meta(model).get("label_unset", {})
    return {k: float(v) for k, v in stored.items() if k in vocab and float(v) > 0}


def _rest_pose(model: PFNNModel, n_joints: int) -> np.ndarray | None:
    rest = _character_meta(model).get("rest_pose_m")
    return None if rest is None else np.asarray(rest, dtype=float).reshape(n_joints, 3)


def _need(model: PFNNModel, what: str) -> Any:
    meta = model.train_config.get("character")
    if not isinstance(meta, dict) or what not in meta:
        raise ModelMismatchError(
            f"model for {model.robot!r} carries no character skeleton ({what}); rebuild its "
            "dataset with `robopfnn dataset` and train it again"
        )
    return meta[what]


def _check_model(model: PFNNModel, character: str | None) -> str:
    """The skeleton kind of a character's ``model``; refuses any other model."""
    if not model.robot.startswith(MOCAP_PREFIX):
        raise ModelMismatchError(
            f"model is for robot {model.robot!r}, not a mocap character: run it with --robot "
            f"{model.robot}"
        )
    skeleton = model.robot[len(MOCAP_PREFIX) :]
    if character is not None and CHARACTERS.get(character) != skeleton:
        want = CHARACTERS.get(character, "?")
        raise ModelMismatchError(
            f"model is a {skeleton} character ({model.robot!r}); the {character} is a {want}"
        )
    missing = [g for g in (*INPUT_GROUPS,) if g not in model.input_layout]
    missing += [g for g in OUTPUT_GROUPS if g not in model.output_layout]
    if missing:
        raise ModelMismatchError(f"character model lacks the feature group(s) {missing}")
    return skeleton


def _vocab(model: PFNNModel, n_samples: int) -> dict[str, tuple[str, ...]]:
    """Label kinds one-hot in the input (``traj_<kind>`` groups), with their names."""
    names = _need(model, "label_default")
    stored = model.train_config.get("character", {}).get("label_vocabulary")
    vocab: dict[str, tuple[str, ...]] = {}
    for g in model.input_layout:
        kind = g.name.removeprefix("traj_")
        if kind in ("pos", "dir") or not g.name.startswith("traj_"):
            continue
        if stored is None or kind not in stored or kind not in names:
            raise ModelMismatchError(f"character model has no names for its label {kind!r}")
        vocab[kind] = tuple(stored[kind])
        if len(vocab[kind]) * n_samples != g.size:
            raise ModelMismatchError(f"label {kind!r}: {g.size} columns for {n_samples} samples")
    return vocab


def character_spec(model: PFNNModel, character: str | None = None) -> CharacterSpec:
    """The spec of a character's model (``character``: a name of :data:`CHARACTERS` the model
    must be of, or None).

    Raises:
        ModelMismatchError: not a mocap character's model, another character's, or one
            without the figures its dataset carries.
    """
    skeleton = _check_model(model, character)
    fps = 1.0 / model.control_period_s
    n_samples = model.input_layout.slice("traj_pos").stop // 2
    offsets = np.asarray(_need(model, "trajectory_offsets"), dtype=np.int64)
    if len(offsets) != n_samples or not np.array_equal(offsets, sample_offsets(fps, n_samples)):
        raise ModelMismatchError(f"trajectory offsets {offsets.tolist()} do not fit the layout")
    n_joints = len(model.joint_names)
    ranges = _need(model, "command_ranges")
    vocab = _vocab(model, n_samples)
    styles = tuple(n for names in vocab.values() for n in names)
    gait_names = QUADRUPED_GAITS if skeleton == "quadruped" else BIPED_GAITS
    return CharacterSpec(
        skeleton=skeleton,
        joint_names=model.joint_names,
        parents=np.asarray(_need(model, "parents"), dtype=np.int64).reshape(n_joints),
        body_joints=np.asarray(_need(model, "body_joints"), dtype=np.int64),
        contact_joints=np.asarray(_need(model, "contact_joints"), dtype=np.int64),
        fps=fps,
        offsets=offsets,
        vocab=vocab,
        label_default={k: str(v) for k, v in _need(model, "label_default").items()},
        gaits=(gait_names, tuple(float(v) for v in _need(model, "gait_thresholds_mps"))),
        label_speeds=_label_speeds(model, vocab),
        rest_pose_m=_rest_pose(model, n_joints),
        label_unset=_label_unset(model, vocab),
        runtime={k: float(v) for k, v in _character_meta(model).get("runtime", {}).items()},
        bone_lengths_m=np.asarray(_need(model, "bone_lengths_m"), dtype=float),
        joint_lo_m=np.asarray(_need(model, "joint_pos_lo_m"), dtype=float).reshape(n_joints, 3),
        joint_hi_m=np.asarray(_need(model, "joint_pos_hi_m"), dtype=float).reshape(n_joints, 3),
        mocap_sliding_m=_need(model, "mocap_foot_sliding_median_m_per_frame"),
        ranges=CommandRanges(**{k: float(v) for k, v in ranges.items()}, styles=styles),
    )
