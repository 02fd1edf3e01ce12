"""The mocap path through the robot: ``replay -o`` writes the robot's own motion as a clip,
``dataset`` and ``train`` make a character of the robot's links, and ``play --character``
runs it; naming such a dataset after the robot is refused (its model is no controller)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from robopfnn.cli import main
from robopfnn.motion.clip import load_clip


def test_replayed_clips_train_a_character_that_plays(
    shared_mocap: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    clips = tmp_path / "clips"
    for name in ("walk_normal_001", "walk-turn-left_normal_002"):
        bvh = shared_mocap / "bandai2" / "data" / f"dataset-2_{name}.bvh"
        rc = main(["replay", str(bvh), "--robot", "biped", "--end", "3", "-o",
                   str(clips / f"{name}.npz")])  # fmt: skip
        assert rc == 0, capsys.readouterr().err
    clip = load_clip(clips / "walk_normal_001.npz")
    assert set(clip.contact_names) <= set(clip.joint_names)  # feet named by their bodies
    data, model = tmp_path / "d.npz", tmp_path / "m.npz"
    rc = main(["dataset", str(clips), "-o", str(data), "--robot", "biped"])
    assert rc == 2 and "not a controller of the robot" in capsys.readouterr().err
    assert main(["dataset", str(clips), "-o", str(data), "--mirror"]) == 0
    rc = main(["train", str(data), "-o", str(model), "--hidden", "16", "--epochs", "2",
               "--val-fraction", "0", "--threads", "1"])  # fmt: skip
    assert rc == 0, capsys.readouterr().err
    out = tmp_path / "p.json"
    main(["play", "--character", "human", "--model", str(model), "--headless",
          "--seconds", "2", "--json", str(out)])  # fmt: skip
    r = json.loads(out.read_text())
    assert r["frames"] == 60 and r["character"] == "human"
    rc = main(["rollout", "--robot", "biped", "--model", str(model)])
    assert rc == 2 and "play --character" in capsys.readouterr().err
