"""An averaged ensemble written as one PFNN equals the mean of its members."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from robopfnn.errors import ConfigError, ModelMismatchError
from robopfnn.geometry import TWO_PI
from robopfnn.layout import Layout
from robopfnn.pfnn.ensemble import average_models
from robopfnn.pfnn.modelfile import load_model, save_model
from robopfnn.pfnn.runtime import PFNNRuntime
from tests.core.test_pfnn_runtime import random_model, reference


def test_merged_model_outputs_the_members_mean_in_every_mode(tmp_path: Path) -> None:
    # members with different widths and different normalisations
    members = [random_model(hidden=h, seed=s) for h, s in ((24, 0), (16, 1), (24, 2))]
    merged = average_models(members)
    assert merged.hidden == 64 and merged.nx == 9 and merged.ny == 6
    path = save_model(merged, tmp_path / "ens.npz")
    loaded = load_model(path)
    assert [e["hidden"] for e in loaded.train_config["ensemble"]] == [24, 16, 24]
    rng = np.random.default_rng(5)
    xs = rng.normal(size=(8, 9)).astype(np.float32)
    for phase in rng.uniform(0, TWO_PI, 5):
        for x in xs:
            want = np.mean([reference(m, x, phase) for m in members], axis=0)
            np.testing.assert_allclose(reference(loaded, x, phase), want, rtol=1e-4, atol=1e-4)
    for mode in ("cubic", "linear", "constant"):
        rts = [PFNNRuntime(m, mode=mode, batch=8) for m in members]  # type: ignore[arg-type]
        rt = PFNNRuntime(loaded, mode=mode, batch=8)  # type: ignore[arg-type]
        ph = rng.uniform(0, TWO_PI, 8)
        want = np.mean([r(xs, ph) for r in rts], axis=0)
        np.testing.assert_allclose(rt(xs, ph), want, rtol=1e-4, atol=1e-4)


def test_members_must_match() -> None:
    a = random_model()
    with pytest.raises(ConfigError, match="at least 2"):
        average_models([a])
    other = dataclasses.replace(random_model(seed=1), robot="biped")
    with pytest.raises(ModelMismatchError, match="robot"):
        average_models([a, other])
    renamed = dataclasses.replace(random_model(seed=1), input_layout=Layout.of(("z", 9)))
    with pytest.raises(ModelMismatchError, match="input layout"):
        average_models([a, renamed])


def test_cli_ensemble_writes_a_model_that_inspect_describes(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from robopfnn.cli import main as cli_main

    paths = [save_model(random_model(seed=s), tmp_path / f"m{s}.npz") for s in (0, 1)]
    out = tmp_path / "ens.npz"
    assert cli_main(["ensemble", *map(str, paths), "-o", str(out)]) == 0
    assert "mean of 2 models, 9-48(24+24)-48-6" in capsys.readouterr().out
    assert cli_main(["inspect", str(out)]) == 0
    assert "ensemble  mean of 2 PFNNs, hidden widths 24, 24" in capsys.readouterr().out
    assert cli_main(["ensemble", str(paths[0]), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "at least 2" in err or "two or more" in err, err
