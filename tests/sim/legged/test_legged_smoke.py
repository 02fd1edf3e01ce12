"""A tiny datagen -> train -> rollout run per legged robot, through the same commands as the
arm's: the mirrored rows, the layouts, the gait clock as phase, a model that loads and drives."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from robopfnn.cli import main
from robopfnn.dataset import Dataset
from sim.legged.task import LeggedWalkTask


@pytest.mark.parametrize("robot", ["quadruped", "biped"])
def test_tiny_datagen_train_rollout(robot: str, tmp_path: Path) -> None:
    task = LeggedWalkTask(robot)
    data = tmp_path / "data"
    rc = main(["datagen", "--robot", robot, "--episodes", "1", "--seed", "2",
               "--workers", "1", "--mirror", "-o", str(data)])  # fmt: skip
    assert rc == 0
    ds = Dataset.load(data / "dataset.npz")
    # the second half is the mirror image of the first
    half = ds.n // 2
    assert ds.meta["mirrored"] and ds.n == 2 * half and ds.meta["robot"] == robot
    X, _, P = task.mirror_rows(ds.X[:half], ds.Y[:half], ds.P[:half], None)
    np.testing.assert_allclose(ds.X[half:], X)
    np.testing.assert_allclose(ds.P[half:], P)
    lay_in, lay_out = task.layouts(None)
    assert ds.input_layout.to_json() == lay_in.to_json()
    assert ds.output_layout.to_json() == lay_out.to_json()
    assert ds.meta["control_period_s"] == task.walker.control_period_s == 0.02
    # the phase is the expert's gait clock: one constant increment a step
    dp = ds.Y[:, lay_out.slice("phase_delta")]
    np.testing.assert_allclose(dp, 2 * np.pi * 0.02 / task.walker.period_s(), rtol=1e-4)
    model = tmp_path / "m.npz"
    rc = main(["train", str(data / "dataset.npz"), "-o", str(model), "--hidden", "16",
               "--epochs", "1", "--batch-size", "256", "--val-fraction", "0",
               "--device", "cpu"])  # fmt: skip
    assert rc == 0
    out = tmp_path / "r.json"
    rc = main(["rollout", "--robot", robot, "--seed", "1000000", "--model", str(model),
               "--max-time", "1", "--json", str(out)])  # fmt: skip
    assert rc in (0, 1)
    summary = json.loads(out.read_text())
    assert {"fell", "falls", "reached", "seed"} <= set(summary) and summary["seed"] == 1_000_000
