"""``robopfnn replay`` end to end on a shared Bandai clip (skipped without ../shared/mocap):
the dry run delivers the whole trajectory to the mock rig, and the log holds what was sent."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hardware.log import load_log
from robopfnn.cli import main
from robopfnn.cli.replay import joint_speeds
from robopfnn.motion.clip import load_clip


def test_dry_run_delivers_the_whole_trajectory(
    shared_mocap: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bvh = shared_mocap / "bandai1" / "data" / "dataset-1_bye_normal_001.bvh"
    out = tmp_path / "r.json"
    code = main(["replay", str(bvh), "--robot", "arm", "--end", "1.5", "--dry-run",
                 "--json", str(out), "-o", str(tmp_path / "clip.npz"),
                 "--log", str(tmp_path / "log.csv"), "--no-progress"])  # fmt: skip
    assert code == 0
    line = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    summary = json.loads(out.read_text())
    for key in ("tracking_error_median_m", "tracking_error_max_m", "joint_limit_violations",
                "self_collisions", "time_stretch"):  # fmt: skip
        assert key in line and key in summary
    stream = summary["stream"]
    assert stream["reason"] == "done"
    assert stream["ticks"] == stream["ticks_commanded"]
    sent = np.load(stream["trajectory"])
    log = load_log(tmp_path / "log.csv")
    names = list(log.meta["joint_names"])
    q = sent["q"][:, [list(sent["joint_names"]).index(n) for n in names]]
    assert len(log.q_target) == len(q)
    np.testing.assert_allclose(log.q_target, q, atol=1e-6)
    clip = load_clip(tmp_path / "clip.npz")
    assert clip.meta["robot"] == "arm" and clip.skeleton == "arm"


def test_bad_flags_are_one_line_errors(
    shared_mocap: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bvh = shared_mocap / "bandai1" / "data" / "dataset-1_bye_normal_001.bvh"
    assert main(["replay", str(bvh), "--start", "3", "--end", "2"]) == 2
    assert "must be after --start" in capsys.readouterr().err
    assert main(["replay", str(bvh), "--speed", "0"]) == 2
    assert "--speed" in capsys.readouterr().err
    assert main(["replay", str(bvh), "--port", "/dev/null", "--dry-run"]) == 2
    assert "at most one of --port P or --dry-run" in capsys.readouterr().err


def test_dynamic_replay_of_a_legged_robot_says_when_and_why_it_tips(
    shared_mocap: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bvh = shared_mocap / "bandai1" / "data" / "dataset-1_bye_normal_001.bvh"
    out, video = tmp_path / "r.json", tmp_path / "r.mp4"
    code = main(["replay", str(bvh), "--robot", "biped", "--end", "1.0", "--mode", "dynamic",
                 "--json", str(out), "--video", str(video), "--no-progress"])  # fmt: skip
    assert code == 0
    line = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    summary = json.loads(out.read_text())
    for key in ("time_to_fall_s", "balance_violations", "balance_margin_min_m", "upright"):
        assert key in line and key in summary
    assert line["time_to_fall_s"] is None and line["upright"]  # a wave in place stands
    balance = summary["balance"]
    assert balance["steps"] == 51 and balance["time_to_fall_s"] is None
    assert set(balance["first_step"]) >= {"tilt_over_10_deg", "cop_at_edge", "self_contact"}
    assert set(balance["lag_median_rad"]) == set(joint_speeds("biped"))  # one per servo
    assert video.stat().st_size > 1000
