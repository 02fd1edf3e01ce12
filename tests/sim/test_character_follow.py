"""A robot following a mocap character: a network's generated frames retargeted onto the biped
with the replay's IK and map, and ``play --character human --robot biped --headless``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from robopfnn.cli import main
from robopfnn.cli.replay import joint_speeds
from robopfnn.command.command import Command
from robopfnn.command.sources import TimelineSource
from robopfnn.motion.character import Character
from robopfnn.motion.character_run import run_character
from robopfnn.pfnn.modelfile import load_model
from sim.character.follow import follow
from sim.replay.maps import shipped_map_path
from sim.replay.metrics import kinematic_metrics
from tests.core.character_models import tiny_trained_model


@pytest.fixture(scope="module")
def walker(shared_mocap: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("walker")
    tiny_trained_model(shared_mocap, out)
    return out / "model.npz"


def test_generated_frames_retarget_onto_the_biped(walker: Path) -> None:
    ch = Character(load_model(walker))
    run = run_character(ch, TimelineSource([(0.0, Command(1.0, 0.0, 0.3))], 2.0), 2.0)
    rc, clip, _ = follow(run, ch.spec, "biped", joint_speeds("biped"),
                         shipped_map_path("biped", "bandai"))  # fmt: skip
    assert rc.qpos.shape[0] == len(run.t) == clip.n_frames
    m = kinematic_metrics(rc)
    assert m["qp_failures"] == 0 and m["joint_limit_violations"] == 0
    assert m["tracking_error_median_m"] < 0.02
    # the robot walks the way the character walks: its base moves forward and turns left
    base = rc.qpos[:, :2]
    assert np.linalg.norm(base[-1] - base[0]) > 0.1
    assert m["stance_fraction"] > 0.3  # stance feet pinned on the character's contacts


def test_play_headless_with_a_robot_writes_the_followers_metrics(
    walker: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "r.json"
    rc = main(["play", "--character", "human", "--model", str(walker), "--robot", "biped",
               "--headless", "--seconds", "1.5", "--seed", "1", "--json", str(out)])  # fmt: skip
    assert rc == 0, capsys.readouterr().err
    r = json.loads(out.read_text())
    assert r["follower"]["robot"] == "biped" and r["follower"]["mode"] == "kinematic"
    assert r["follower"]["frames"] == r["frames"]
    assert r["follower"]["map"].endswith("bandai.toml")


def test_a_robot_follows_only_headless(walker: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["play", "--character", "human", "--model", str(walker), "--robot", "biped"])
    assert rc == 2 and "add --headless" in capsys.readouterr().err


def test_the_followers_physics_is_played_and_judged(
    walker: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "r.json"
    rc = main(["play", "--character", "human", "--model", str(walker), "--robot", "biped",
               "--headless", "--seconds", "1.5", "--follow-physics", "supported",
               "--json", str(out)])  # fmt: skip
    assert rc == 0, capsys.readouterr().err
    physics = json.loads(out.read_text())["follower"]["physics"]
    assert physics["base"] == "supported" and "upright" in physics
    assert physics["dynamic_tracking_error_base_frame_median_m"] < 0.05
    rc = main(["play", "--robot", "quadruped", "--headless", "--follow-physics", "free"])
    assert rc == 2 and "for a robot following a --character" in capsys.readouterr().err
