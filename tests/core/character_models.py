"""Character models for tests: a synthetic one whose every output is a chosen constant, and a
tiny one trained on a few real Bandai walks."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from robopfnn.layout import Layout
from robopfnn.pfnn.modelfile import PFNNModel

FPS = 30.0
OFFSETS = list(range(-30, 30, 5))  # sample_offsets(30, 12)
N_FUTURE = 5
# a 4-joint chain: root (a world-fixed joint), hips, knee, foot
JOINTS = ("joint_Root", "Hips", "Knee", "Foot")
PARENTS = [-1, 0, 1, 2]
POSE = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.9], [0.0, 0.0, 0.5], [0.05, 0.0, 0.05]])
GAITS = ("idle", "run", "walk")


def layouts() -> tuple[Layout, Layout]:
    j, s = len(JOINTS), len(OFFSETS)
    inputs = Layout.of(("traj_pos", 2 * s), ("traj_dir", 2 * s), ("traj_gait", 3 * s),
                       ("joint_pos", 3 * j), ("joint_vel", 3 * j))  # fmt: skip
    outputs = Layout.of(("joint_pos_next", 3 * j), ("joint_vel_next", 3 * j), ("root_motion", 3),
                        ("phase_delta", 1), ("contacts", 1), ("traj_next_pos", 2 * N_FUTURE),
                        ("traj_next_dir", 2 * N_FUTURE))  # fmt: skip
    return inputs, outputs


def character_meta() -> dict[str, object]:
    """What ``robopfnn dataset`` puts in ``meta["character"]``, for the chain."""
    return {
        "parents": PARENTS,
        "body_joints": [1, 2, 3],
        "bone_lengths_m": [0.0, 0.9, 0.4, np.hypot(0.05, 0.45)],
        "contact_joints": [3],
        "mocap_foot_sliding_median_m_per_frame": 0.001,
        "joint_pos_lo_m": (POSE - 0.3).tolist(),
        "joint_pos_hi_m": (POSE + 0.3).tolist(),
        "command_ranges": {"max_vx": 1.5, "max_vx_back": 0.0, "max_vy": 0.3, "max_yaw_rate": 1.0},
        "label_default": {"gait": "walk"},
        "gait_thresholds_mps": [0.25, 1.9],
        "trajectory_offsets": OFFSETS,
        "label_vocabulary": {"gait": list(GAITS)},
    }


def constant_output(
    root_motion: tuple[float, float, float] = (0.03, 0.0, 0.02),
    phase_delta: float = 0.2,
    contact: float = 1.0,
) -> np.ndarray:
    """An output row: the chain's pose, still, the given root motion, phase increment and
    contact, and a straight future 1 m/s ahead."""
    future = np.stack([np.arange(1, N_FUTURE + 1) * 5 / FPS, np.zeros(N_FUTURE)], axis=1)
    dirs = np.tile([1.0, 0.0], (N_FUTURE, 1))
    return np.concatenate([POSE.ravel(), np.zeros(POSE.size), root_motion, [phase_delta],
                           [contact], future.ravel(), dirs.ravel()])  # fmt: skip


def synthetic_model(y: np.ndarray | None = None, robot: str = "mocap-biped") -> PFNNModel:
    """A model that answers ``y`` (default :func:`constant_output`) whatever its input: all
    weights zero, the output mean ``y``, its std 1."""
    inputs, outputs = layouts()
    y = constant_output() if y is None else y
    nx, ny, h = inputs.size, outputs.size, 8
    z = lambda *shape: np.zeros(shape, np.float32)  # noqa: E731
    x_mean = np.zeros(nx, np.float32)
    x_mean[inputs.slice("joint_pos")] = POSE.ravel()
    return PFNNModel(
        weights=(z(4, h, nx), z(4, h, h), z(4, ny, h)),
        biases=(z(4, h), z(4, h), z(4, ny)),
        Xmean=x_mean, Xstd=np.ones(nx, np.float32),
        Ymean=y.astype(np.float32), Ystd=np.ones(ny, np.float32),
        input_layout=inputs, output_layout=outputs, robot=robot, joint_names=JOINTS,
        control_period_s=1.0 / FPS, train_config={"character": character_meta()},
    )  # fmt: skip


WALKS = ("walk_normal_001", "walk-turn-left_normal_005", "walk-turn-right_normal_005")


def tiny_trained_model(shared_mocap: Path, out_dir: Path) -> PFNNModel:
    """A 32-wide PFNN trained for 8 epochs on three Bandai walks (straight, turning left and
    right) and their mirror images (about 7 s on one core)."""
    import torch

    from robopfnn.motion.bvh import read_bvh
    from robopfnn.motion.features import FeatureConfig, build_dataset
    from robopfnn.motion.labelling import LabelConfig, label_bvh
    from robopfnn.pfnn.train_config import TrainConfig
    from robopfnn.pfnn.training import train

    torch.set_num_threads(1)
    data = shared_mocap / "bandai2" / "data"
    paths = [data / f"dataset-2_{n}.bvh" for n in WALKS]
    clips = [label_bvh(read_bvh(p), LabelConfig(), source=p) for p in paths]
    ds = build_dataset(clips, FeatureConfig(mirror=True))
    cfg = TrainConfig(hidden=32, epochs=8, lr=3e-3, keep_prob=1.0, patience=0, device="cpu",
                      val_fraction=0.0)  # fmt: skip
    return train(ds, cfg, out_dir)
