"""Legged retargeting against independent references: the biped's own forward kinematics,
MuJoCo's distance queries, the servo limits, and the shared Bandai and dog clips (skipped
without ../shared/mocap)."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from robopfnn.cli.replay import crop, joint_speeds
from robopfnn.motion.clip import Clip
from sim.replay.collision import FloorLimit, floor_pairs
from sim.replay.export import TO_CLIP
from sim.replay.maps import load_map, parse_map, replay_model, shipped_map_path
from sim.replay.metrics import kinematic_metrics
from sim.replay.pipeline import geom_bottom, retarget_clip
from sim.replay.playback import dynamic_metrics
from sim.replay.retarget import ik_frames
from sim.robot import load_model

BIPED_FRAMES = ("torso", "head", "left_forearm", "right_forearm", "left_ankle_roll_link",
                "right_ankle_roll_link")  # fmt: skip
BIPED_FK_MAP = {
    "robot": "biped",
    "skeleton": "biped-fk",
    "heading": "initial",
    "posture_cost": 0.0,
    "root": {"mocap": "torso", "frame": "torso", "position_cost": [1, 5],
             "orientation_cost": [1, 5]},
    "target": [
        {"mocap": n, "frame": n, "position_cost": [1, 10], "orientation_cost": [1, 5],
         "scale": 1.0}
        for n in BIPED_FRAMES[1:]
    ],
}  # fmt: skip


def biped_fk_clip(model: mujoco.MjModel, qpos: np.ndarray, fps: float = 30.0) -> Clip:
    """A clip whose joints are the biped's own bodies, moved by configurations ``qpos``."""
    data = mujoco.MjData(model)
    n = len(qpos)
    pos = np.empty((n, len(BIPED_FRAMES), 3))
    rot = np.empty((n, len(BIPED_FRAMES), 3, 3))
    for f, qp in enumerate(qpos):
        data.qpos[:] = qp
        mujoco.mj_kinematics(model, data)
        for k, name in enumerate(BIPED_FRAMES):
            pos[f, k] = TO_CLIP @ data.body(name).xpos
            rot[f, k] = TO_CLIP @ data.body(name).xmat.reshape(3, 3)
    root = pos[:, 0].copy()
    root[:, 1] = 0.0
    return Clip(
        fps=fps, joint_names=BIPED_FRAMES, parents=np.array([-1, 0, 0, 0, 0, 0]), positions=pos,
        rotations=rot, root_position=root, root_forward=np.tile([0.0, 0.0, 1.0], (n, 1)),
        contacts=np.zeros((n, 0), bool), contact_names=(), phase=np.zeros(n), skeleton="biped",
    )  # fmt: skip


def biped_path(model: mujoco.MjModel, n: int, rng: np.random.Generator) -> np.ndarray:
    """From home to a random pose within 40 % of each servo range and back, base still."""
    home = model.key_qpos[0].copy()
    lo, hi = model.actuator_ctrlrange.T
    adr = model.jnt_qposadr[model.actuator_trnid[:, 0]]
    goal = home.copy()
    goal[adr] = np.clip(home[adr] + rng.uniform(-0.5, 0.5, len(adr)), 0.4 * lo, 0.4 * hi)
    s = 0.5 - 0.5 * np.cos(np.linspace(0, 2 * np.pi, n))[:, None]
    return home + s * (goal - home)


@pytest.mark.parametrize("seed", [0, 1])
def test_biped_forward_kinematics_clip_gives_back_its_joint_angles(seed: int) -> None:
    model = load_model("biped")
    q_true = biped_path(model, 40, np.random.default_rng(seed))
    rc = retarget_clip(biped_fk_clip(model, q_true), "biped", model,
                       parse_map(BIPED_FK_MAP, "fk"), joint_speeds("biped"))  # fmt: skip
    adr = model.jnt_qposadr[model.actuator_trnid[:, 0]]
    err = np.abs(rc.qpos[:, adr] - q_true[:, adr])
    assert np.median(err) < 0.01, np.median(err)
    m = kinematic_metrics(rc)
    assert m["tracking_error_median_m"] < 5e-3, m["tracking_error_median_m"]
    assert m["joint_limit_violations"] == 0


def test_floor_limit_lowest_points_match_mujoco_distances() -> None:
    rng = np.random.default_rng(5)
    for robot in ("biped", "quadruped"):
        model = load_model(robot)
        data = mujoco.MjData(model)
        geoms = sorted({a for a, _ in floor_pairs(model)})
        floor = model.geom("floor").id
        limit = FloorLimit(model, geoms)
        for _ in range(20):
            data.qpos[:] = model.key_qpos[0]
            quat = rng.normal(size=4)
            data.qpos[3:7] = quat / np.linalg.norm(quat)
            data.qpos[7:] += rng.uniform(-0.5, 0.5, model.nq - 7)
            mujoco.mj_kinematics(model, data)
            z = limit.lowest_points(data)[:, 2]
            ref = [mujoco.mj_geomDistance(model, data, g, floor, 10.0, None) for g in geoms]
            np.testing.assert_allclose(z, ref, atol=1e-9)
            np.testing.assert_allclose(z, [geom_bottom(model, data, g) for g in geoms],
                                       atol=1e-9)  # fmt: skip


def test_ik_frames_keep_every_stance_change() -> None:
    locked = np.zeros((20, 2), bool)
    locked[5:9, 0] = True
    locked[12:, 1] = True
    frames = ik_frames(locked, 60.0, 20.0)
    assert frames[0] == 0 and frames[-1] == 19
    for c in (5, 9, 12):  # touchdown, lift-off and the frames before them
        assert c in frames and c - 1 in frames
    assert ik_frames(locked, 30.0, 60.0) == list(range(20))


def test_map_sites_are_added_and_checked(tmp_path: Path) -> None:
    rmap = load_map(shipped_map_path("biped", "bandai"))
    model = replay_model("biped", rmap)
    assert model.site("left_hand").bodyid[0] == model.body("left_forearm").id
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    mujoco.mj_forward(model, data)
    # the hand site is where the MJCF's forearm capsule ends (0.075 m + its 0.012 m radius)
    offset = data.body("left_forearm").xmat.reshape(3, 3).T @ (
        data.site("left_hand").xpos - data.body("left_forearm").xpos
    )
    np.testing.assert_allclose(offset, [0.0, 0.0, -0.087], atol=1e-12)
    held = replay_model("biped", rmap, support=(0.1, 1.0))
    assert held.neq == model.neq + 1 and held.nmocap == model.nmocap + 1
    assert held.nq == model.nq  # a harness adds no joints


def _bandai(shared: Path, name: str) -> Path:
    return shared / "bandai1" / "data" / f"dataset-1_{name}_normal_001.bvh"


@pytest.mark.parametrize("name", ["walk", "bow"])
def test_bandai_biped_clips_meet_the_targets(shared_mocap: Path, name: str) -> None:
    from robopfnn.motion.labelling import label_file

    clip = label_file(_bandai(shared_mocap, name))
    rmap = load_map(shipped_map_path("biped", "bandai"))
    rc = retarget_clip(clip, "biped", replay_model("biped", rmap), rmap, joint_speeds("biped"))
    m = kinematic_metrics(rc)
    assert m["foot_sliding_max_m_per_frame"] <= 0.01
    assert m["foot_penetration_max_m"] <= 0.005
    assert m["joint_limit_violations"] == 0
    assert m["self_collisions"] == 0
    if name == "bow":
        d = dynamic_metrics(rc, base="supported")
        assert d["base"] == "supported" and d["upright"]
        for k in ("median", "max"):  # the frames relative to the base as well as in the world
            assert np.isfinite(d[f"dynamic_tracking_error_base_frame_{k}_m"])


@pytest.mark.parametrize(
    ("clip_name", "start", "end"), [("D1_007_KAN01_001", 1.0, 3.0), ("D1_009_KAN01_002", 4.1, 6.1)]
)
def test_dog_walk_and_trot_keep_stance_feet_planted(
    shared_mocap: Path, clip_name: str, start: float, end: float
) -> None:  # fmt: skip
    from robopfnn.motion.labelling import label_file

    clip = crop(label_file(shared_mocap / "dog" / f"{clip_name}.bvh"), start, end)
    rmap = load_map(shipped_map_path("quadruped", "dog"))
    rc = retarget_clip(clip, "quadruped", replay_model("quadruped", rmap), rmap,
                       joint_speeds("quadruped"))  # fmt: skip
    m = kinematic_metrics(rc)
    assert m["foot_sliding_max_m_per_frame"] <= 0.01
    assert m["foot_penetration_max_m"] <= 0.005
    assert m["joint_limit_violations"] == 0
    lo, hi = rc.model.actuator_ctrlrange.T
    assert np.all(rc.q >= lo - 1e-6) and np.all(rc.q <= hi + 1e-6)


def test_frames_between_solved_ones_put_stance_feet_back_on_their_pins(shared_mocap: Path) -> None:
    from robopfnn.motion.labelling import label_file
    from sim.replay.retarget import RetargetConfig

    clip = crop(label_file(shared_mocap / "dog" / "D1_007_KAN01_001.bvh"), 1.0, 3.0)
    rmap = load_map(shipped_map_path("quadruped", "dog"))
    model = replay_model("quadruped", rmap)
    slide = {}
    for steps in (0, 1):  # the 60 fps clip solved at 30 Hz: every other frame in between
        cfg = RetargetConfig(ik_rate_hz=30.0, between_iterations=steps)
        rc = retarget_clip(clip, "quadruped", model, rmap, joint_speeds("quadruped"), cfg)
        m = kinematic_metrics(rc)
        slide[steps] = m["foot_sliding_max_m_per_frame"]
    assert m["self_collisions"] == 0 and m["joint_limit_violations"] == 0
    assert slide[1] <= 0.01
    assert slide[1] < 0.75 * slide[0]


def test_point_pinned_dog_legs_do_not_swing_into_each_other(shared_mocap: Path) -> None:
    # the dog's hind paw lands where its front paw stands: both pinned, the legs still turn
    # about the paws as the trunk moves, so their pair must stay in the collision limit
    from robopfnn.motion.labelling import label_file

    clip = crop(label_file(shared_mocap / "dog" / "D1_025_KAN01_001.bvh"), 2.0, 6.0)
    rmap = load_map(shipped_map_path("quadruped", "dog"))
    rc = retarget_clip(clip, "quadruped", replay_model("quadruped", rmap), rmap,
                       joint_speeds("quadruped"))  # fmt: skip
    assert kinematic_metrics(rc)["self_collisions"] == 0
