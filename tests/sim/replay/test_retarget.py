"""Retargeting against independent references: the robot's own forward kinematics, the joint
limits, the servo speeds, and the shared Bandai clips (skipped without ../shared/mocap)."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from robopfnn.cli.replay import crop, joint_speeds
from robopfnn.motion.clip import Clip
from sim.replay.export import TO_CLIP
from sim.replay.maps import load_map, parse_map, shipped_map_path
from sim.replay.metrics import kinematic_metrics
from sim.replay.pipeline import retarget_clip
from sim.replay.timing import lead_in, resample, stretched_times
from sim.robot import load_model

FRAMES = ("upper_arm", "forearm", "wrist", "ee")
FK_MAP = {
    "robot": "arm",
    "skeleton": "arm-fk",
    "heading": "initial",
    "posture_cost": 0.0,
    "root": {"mocap": "upper_arm", "frame": "upper_arm"},
    "target": [
        {
            "mocap": "ee",
            "frame": "ee",
            "frame_type": "site",
            "position_cost": [1, 10],
            "orientation_cost": [1, 1],
            "scale": 1.0,
        },
        {"mocap": "forearm", "frame": "forearm", "position_cost": [1, 1], "scale": 1.0},
        {"mocap": "wrist", "frame": "wrist", "position_cost": [1, 1], "scale": 1.0},
    ],
}


def fk_clip(model: mujoco.MjModel, q: np.ndarray, fps: float = 30.0) -> Clip:
    """A clip whose joints are the arm's own frames, moved by joint angles ``q`` (F, 7)."""
    data = mujoco.MjData(model)
    pos = np.empty((len(q), len(FRAMES), 3))
    rot = np.empty((len(q), len(FRAMES), 3, 3))
    for f, qf in enumerate(q):
        data.qpos[:] = qf
        mujoco.mj_kinematics(model, data)
        for k, name in enumerate(FRAMES):
            obj = data.site(name) if name == "ee" else data.body(name)
            pos[f, k] = TO_CLIP @ obj.xpos
            rot[f, k] = TO_CLIP @ np.asarray(obj.xmat).reshape(3, 3)
    n = len(q)
    return Clip(
        fps=fps, joint_names=FRAMES, parents=np.array([-1, 0, 1, 2]), positions=pos,
        rotations=rot, root_position=np.zeros((n, 3)),
        root_forward=np.tile([0.0, 0.0, 1.0], (n, 1)), contacts=np.zeros((n, 0), bool),
        contact_names=(), phase=np.zeros(n), skeleton="arm",
    )  # fmt: skip


def smooth_joint_path(model: mujoco.MjModel, n: int, rng: np.random.Generator) -> np.ndarray:
    """From home to a random pose inside 60 % of each servo range and back, slowly."""
    home = model.key_qpos[0].copy()
    lo, hi = model.actuator_ctrlrange.T
    goal = home.copy()
    goal[:6] = np.clip(home[:6] + rng.uniform(-0.8, 0.8, 6), 0.6 * lo[:6], 0.6 * hi[:6])
    s = 0.5 - 0.5 * np.cos(np.linspace(0, 2 * np.pi, n))[:, None]
    return home + s * (goal - home)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_forward_kinematics_clip_gives_back_its_joint_angles(seed: int) -> None:
    model = load_model("arm")
    q_true = smooth_joint_path(model, 60, np.random.default_rng(seed))
    rc = retarget_clip(fk_clip(model, q_true), "arm", model, parse_map(FK_MAP, "fk"),
                       joint_speeds("arm"))  # fmt: skip
    err = np.abs(rc.qpos[:, :6] - q_true[:, :6])
    assert np.median(err) < 2e-3, np.median(err)
    assert err.max() < 0.05, err.max()
    metrics = kinematic_metrics(rc)
    assert metrics["tracking_error_max_m"] < 2e-3
    assert metrics["joint_limit_violations"] == 0


def test_unreachable_targets_never_exceed_the_servo_limits() -> None:
    model = load_model("arm")
    q = smooth_joint_path(model, 40, np.random.default_rng(3))
    clip = fk_clip(model, q)
    targets: list[dict[str, object]] = FK_MAP["target"]  # type: ignore[assignment]
    doc = {**FK_MAP, "target": [{**t, "scale": 3.0} for t in targets]}
    rc = retarget_clip(clip, "arm", model, parse_map(doc, "far"), joint_speeds("arm"))
    lo, hi = model.actuator_ctrlrange.T
    assert np.all(rc.q >= lo - 1e-6) and np.all(rc.q <= hi + 1e-6)
    assert kinematic_metrics(rc)["joint_limit_violations"] == 0


def test_fast_clip_is_stretched_to_the_servo_speeds() -> None:
    model = load_model("arm")
    q = smooth_joint_path(model, 60, np.random.default_rng(4))
    speeds = joint_speeds("arm")
    slow = retarget_clip(fk_clip(model, q), "arm", model, parse_map(FK_MAP, "fk"), speeds)
    fast = retarget_clip(fk_clip(model, q), "arm", model, parse_map(FK_MAP, "fk"), speeds,
                         speed=8.0)  # fmt: skip
    assert slow.time_stretch == pytest.approx(1.0)
    assert fast.time_stretch > 1.2
    v = np.array([speeds[n] for n in fast.joint_names])
    rate = np.abs(np.diff(fast.q, axis=0)) / np.diff(fast.t_s)[:, None]
    assert np.all(rate <= v * (1 + 1e-9))


def test_timing_functions() -> None:
    q = np.array([[0.0], [1.0], [1.5]])
    t = stretched_times(q, 0.1, np.array([5.0]))  # 1 rad needs 0.2 s, 0.5 rad 0.1 s
    assert t == pytest.approx([0.0, 0.2, 0.3])
    tt, qq = resample(t, q, 25.0)
    assert tt[-1] == pytest.approx(0.3) and qq[-1, 0] == pytest.approx(1.5)
    assert np.all(np.abs(np.diff(qq[:, 0])) / np.diff(tt) <= 5.0 + 1e-9)
    ramp = lead_in(np.zeros(1), np.ones(1), np.array([2.0]), 10.0)
    assert len(ramp) == 5 and ramp[0, 0] == 0.0 and np.all(np.diff(ramp[:, 0]) <= 0.2 + 1e-12)


BANDAI_ARM = ("bye_normal_001", "byebye_normal_001", "guide_normal_001")


@pytest.mark.parametrize("name", BANDAI_ARM)
def test_bandai_arm_clips_meet_the_targets(shared_mocap: Path, name: str) -> None:
    from robopfnn.motion.labelling import label_file

    clip = label_file(shared_mocap / "bandai1" / "data" / f"dataset-1_{name}.bvh")
    model = load_model("arm")
    rc = retarget_clip(clip, "arm", model, load_map(shipped_map_path("arm", "bandai")),
                       joint_speeds("arm"))  # fmt: skip
    m = kinematic_metrics(rc)
    assert m["tracking_error_median_m"] <= 0.03
    assert m["joint_limit_violations"] == 0
    assert m["self_collisions"] == 0


def test_dog_walk_keeps_feet_planted_and_above_the_floor(shared_mocap: Path) -> None:
    from robopfnn.motion.labelling import label_file

    clip = crop(label_file(shared_mocap / "dog" / "D1_007_KAN01_001.bvh"), 1.0, 3.0)
    model = load_model("quadruped")
    rc = retarget_clip(clip, "quadruped", model, load_map(shipped_map_path("quadruped", "dog")),
                       joint_speeds("quadruped"))  # fmt: skip
    m = kinematic_metrics(rc)
    assert m["joint_limit_violations"] == 0
    assert m["foot_penetration_max_m"] <= 0.005
    assert m["foot_sliding_median_m_per_frame"] <= 0.005
