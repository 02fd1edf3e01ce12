"""The shipped mocap characters: each runs a minute of random commands without diverging, on
its feet, following the commanded speed, and plays headless from the CLI by its name."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from robopfnn.cli import main
from robopfnn.command.sources import random_timeline
from robopfnn.models import default_model_path, shipped_robots
from robopfnn.motion.character import Character
from robopfnn.motion.character_run import judge_run, run_character
from robopfnn.motion.character_spec import CHARACTERS, character_spec
from robopfnn.pfnn.modelfile import load_model

SHIPPED = sorted(c for c in CHARACTERS if c in shipped_robots())


@pytest.mark.parametrize("character", SHIPPED)
def test_a_minute_of_random_commands_on_its_feet(character: str) -> None:
    model = load_model(default_model_path(character))
    spec = character_spec(model, character)
    assert spec.runtime, "the shipped model carries its chosen runtime settings"
    src = random_timeline(spec.ranges, np.random.default_rng(123), 60.0)
    run = run_character(Character(model, spec=spec), src, 60.0)
    judged = judge_run(run, spec)
    assert not judged["diverged"] and judged["frames"] == 1800
    lowest = run.network[:, spec.body_joints, 2].min(axis=1)
    assert np.median(lowest) < 0.1 and judged["floating_share"] < 0.05  # on the floor
    assert judged["speed_error_median_mps"] < 0.4
    assert judged["bone_length_error_shown_max_m"] < 1e-6  # the pose shown keeps the bones


@pytest.mark.parametrize("character", SHIPPED)
def test_play_runs_the_shipped_character_by_name(
    character: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "r.json"
    rc = main(["play", "--character", character, "--headless", "--seconds", "3",
               "--json", str(out)])  # fmt: skip
    assert rc == 0, capsys.readouterr().err
    r = json.loads(out.read_text())
    assert r["model"] == str(default_model_path(character)) and not r["diverged"]
