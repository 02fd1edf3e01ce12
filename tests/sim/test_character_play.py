"""The character in MuJoCo: the skeleton MJCF posed from a character, and
``robopfnn play --character`` headless (JSON, video, refusals)."""

from __future__ import annotations

import json
from pathlib import Path

import mujoco
import numpy as np
import pytest

from robopfnn.cli import main
from robopfnn.command.command import Command
from robopfnn.motion.character import Character
from robopfnn.pfnn.modelfile import save_model
from sim.character.skeleton import FOOT_DOWN_RGBA, FOOT_UP_RGBA, SkeletonScene, skeleton_mjcf
from tests.core.character_models import constant_output, synthetic_model

KEYS = ("foot_sliding_median_m_per_frame", "mocap_foot_sliding_median_m_per_frame",
        "bone_length_error_max_m", "speed_error_median_mps", "yaw_rate_error_median_radps",
        "diverged")  # fmt: skip


def test_the_skeleton_has_a_capsule_per_bone_and_a_sphere_per_body_joint() -> None:
    ch = Character(synthetic_model())
    model = mujoco.MjModel.from_xml_string(skeleton_mjcf(ch.spec))
    names = {model.geom(i).name for i in range(model.ngeom)}
    assert names == {"floor", "bone_2", "bone_3", "joint_1", "joint_2", "joint_3"}
    assert model.geom("bone_2").type == mujoco.mjtGeom.mjGEOM_CAPSULE


def test_the_pose_puts_joints_bones_and_feet_where_the_character_is() -> None:
    ch = Character(synthetic_model(constant_output(contact=1.0)))
    for _ in range(10):
        ch.step(Command(0.8, 0.0, 0.5))
    scene = SkeletonScene(ch.spec)
    scene.show(ch)
    joints = ch.world_joints()
    d, m = scene.data, scene.model
    assert d.geom_xpos[m.geom("joint_3").id] == pytest.approx(joints[3])
    # the shin's capsule spans the knee to the foot at their actual distance
    gid = m.geom("bone_3").id
    axis = d.geom_xmat[gid].reshape(3, 3)[:, 2]
    half = m.geom_size[gid, 1]
    ends = sorted([tuple(d.geom_xpos[gid] + half * axis), tuple(d.geom_xpos[gid] - half * axis)])
    assert np.array(ends) == pytest.approx(np.array(sorted([tuple(joints[2]), tuple(joints[3])])))
    assert m.geom_rgba[m.geom("joint_3").id] == pytest.approx(FOOT_DOWN_RGBA)
    scene.pose(joints, np.array([0.0]))
    assert m.geom_rgba[m.geom("joint_3").id] == pytest.approx(FOOT_UP_RGBA)


@pytest.fixture()
def model_file(tmp_path: Path) -> Path:
    return save_model(synthetic_model(constant_output((0.03, 0.0, 0.0))), tmp_path / "c.npz")


def test_headless_play_writes_the_judged_json_and_a_video(
    model_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out, video = tmp_path / "r.json", tmp_path / "v.mp4"
    flags = ["--seed", "3", "--seconds", "3", "--json", str(out), "--video", str(video)]
    rc = main(["play", "--character", "human", "--model", str(model_file), "--headless", *flags])
    assert rc == 0, capsys.readouterr().err
    r = json.loads(out.read_text())
    assert all(k in r for k in KEYS)
    assert r["foot_sliding_network_median_m_per_frame"] == pytest.approx(0.03, abs=1e-6)
    assert r["commands"] == "random timeline of seed 3" and r["diverged"] is False
    assert len(r["trace"]["t"]) == 90 and video.stat().st_size > 1000
    assert "play --character human" in capsys.readouterr().out


def test_headless_play_follows_a_timeline_file(model_file: Path, tmp_path: Path) -> None:
    cmds = tmp_path / "c.json"
    cmds.write_text(json.dumps({"format": "robopfnn-commands", "version": 1, "duration_s": 2.5,
                                "commands": [{"t": 0.0, "vx": 0.9}]}))  # fmt: skip
    out = tmp_path / "r.json"
    rc = main(["play", "--character", "human", "--model", str(model_file), "--headless",
               "--commands", str(cmds), "--json", str(out)])  # fmt: skip
    r = json.loads(out.read_text())
    assert rc == 0 and r["speed_error_median_mps"] == pytest.approx(0.0, abs=1e-6)
    assert r["seconds"] == pytest.approx(2.5, abs=0.05)


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--model", "biped"], "model is for robot 'biped', not a mocap character"),
        (["--model", "MODEL", "--robot", "biped"], "that the human lacks"),
        (["--model", "MODEL", "--expert"], "--expert is for the robots"),
    ],
)
def test_refusals(
    model_file: Path, extra: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    extra = [str(model_file) if e == "MODEL" else e for e in extra]
    rc = main(["play", "--character", "human", "--headless", *extra])
    assert rc == 2 and message in capsys.readouterr().err


def test_without_a_shipped_model_a_model_is_asked_for(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import robopfnn.models

    monkeypatch.setattr(robopfnn.models, "shipped_robots", lambda: ("arm",))
    rc = main(["play", "--character", "human", "--headless"])
    assert rc == 2 and "--character human needs --model MODEL" in capsys.readouterr().err


def test_a_human_model_is_not_a_dog(model_file: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["play", "--character", "dog", "--model", str(model_file), "--headless"])
    assert rc == 2 and "the dog is a quadruped" in capsys.readouterr().err


def test_a_missing_model_file_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rc = main(["play", "--character", "human", "--model", str(tmp_path / "no.npz"), "--headless"])
    assert rc == 2 and "argument --model:" in capsys.readouterr().err
