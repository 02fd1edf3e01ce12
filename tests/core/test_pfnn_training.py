"""Training: loss goes down, determinism, exact resume, early stop, splits, DDP, the CLI."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import torch

from robopfnn.cli import main as cli_main
from robopfnn.dataset import Dataset
from robopfnn.errors import ConfigError
from robopfnn.geometry import TWO_PI
from robopfnn.layout import Layout
from robopfnn.pfnn.modelfile import load_model
from robopfnn.pfnn.network import PFNN
from robopfnn.pfnn.normalize import fit_normalization
from robopfnn.pfnn.phase import phase_coefficients
from robopfnn.pfnn.runtime import PFNNRuntime
from robopfnn.pfnn.training import (
    TrainConfig,
    normalized_weight_decay,
    restart_schedule,
    split_rows,
    train,
)

META = {"robot": "arm", "joint_names": ["j1", "j2"], "control_period_s": 0.02}


@pytest.fixture(autouse=True)
def _one_thread() -> Iterator[None]:
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


def phase_dataset(
    n: int = 960, episodes: int = 12, seed: int = 0, noise_val: bool = False
) -> Dataset:
    """y = sum_j c_j(p) A_j x: the map from x switches with the phase (see test_pfnn_network)."""
    rng = np.random.default_rng(seed)
    maps = np.random.default_rng(42).normal(size=(4, 2, 4))
    x = rng.normal(size=(n, 4))
    p = rng.uniform(0, TWO_PI, n)
    y = np.einsum("bj,joi,bi->bo", phase_coefficients(p), maps, x)
    episode = np.repeat(np.arange(episodes), n // episodes)
    if noise_val:  # the last episodes are unlearnable noise: validation cannot keep improving
        y[episode >= episodes - 3] = rng.normal(size=(int(np.sum(episode >= episodes - 3)), 2)) * 3
    return Dataset(
        X=x.astype(np.float32), Y=y.astype(np.float32), P=p.astype(np.float32),
        input_layout=Layout.of(("a", 2), ("b", 2)), output_layout=Layout.of(("y", 2)),
        meta=dict(META), episode=episode,
    )  # fmt: skip


SMALL = TrainConfig(hidden=16, epochs=3, batch_size=32, lr=3e-3, val_fraction=0.2, seed=0)


def _weights(model) -> list[np.ndarray]:  # type: ignore[no-untyped-def]
    return [*model.weights, *model.biases]


def test_training_reduces_loss_and_writes_its_files(tmp_path: Path) -> None:
    ds = phase_dataset()
    cfg = TrainConfig(hidden=16, epochs=6, lr=3e-3, keep_prob=1.0, val_fraction=0.2)
    model = train(ds, cfg, tmp_path)
    hist = json.loads((tmp_path / "history.json").read_text())
    assert len(hist) == 6
    assert hist[-1]["val_mse"] < 0.2 * hist[0]["val_mse"], hist
    for name in ("checkpoint.pt", "loss_curve.png", "config.json", "model.npz"):
        assert (tmp_path / name).stat().st_size > 0, name
    assert (tmp_path / "loss_curve.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    resolved = json.loads((tmp_path / "config.json").read_text())
    assert resolved["config"] == cfg.to_json()
    assert resolved["n_train"] + resolved["n_val"] == ds.n and resolved["world_size"] == 1
    assert model.robot == "arm" and model.joint_names == ("j1", "j2")
    assert model.data_hash == ds.content_hash()
    # the saved model is the returned one, and the numpy runtime reproduces the torch network
    saved = load_model(tmp_path / "model.npz", robot="arm", joint_names=["j1", "j2"])
    for a, b in zip(_weights(saved), _weights(model), strict=True):
        np.testing.assert_array_equal(a, b)
    net = PFNN(4, 2, 16)
    net.load_control_points(model.weights, model.biases)
    net.eval()
    with torch.no_grad():
        xn = torch.from_numpy((ds.X[:50] - model.Xmean) / model.Xstd)
        y_t = net(xn, torch.from_numpy(ds.P[:50])).numpy() * model.Ystd + model.Ymean
    np.testing.assert_allclose(
        PFNNRuntime(model, "cubic", batch=50)(ds.X[:50], ds.P[:50]), y_t, atol=1e-5
    )


def test_deterministic_for_a_seed(tmp_path: Path) -> None:
    ds = phase_dataset()
    a = train(ds, SMALL, tmp_path / "a")
    b = train(ds, SMALL, tmp_path / "b")
    c = train(ds, TrainConfig(**{**SMALL.to_json(), "seed": 1}), tmp_path / "c")
    for u, v in zip(_weights(a), _weights(b), strict=True):
        np.testing.assert_array_equal(u, v)
    assert not np.array_equal(a.weights[0], c.weights[0])


def test_exact_resume(tmp_path: Path) -> None:
    ds = phase_dataset()
    cfg4 = TrainConfig(**{**SMALL.to_json(), "epochs": 4})
    straight = train(ds, cfg4, tmp_path / "straight")
    train(ds, TrainConfig(**{**SMALL.to_json(), "epochs": 2}), tmp_path / "split")
    resumed = train(ds, cfg4, tmp_path / "split", resume=True)
    for u, v in zip(_weights(straight), _weights(resumed), strict=True):
        np.testing.assert_array_equal(u, v)
    h1 = json.loads((tmp_path / "straight" / "history.json").read_text())
    h2 = json.loads((tmp_path / "split" / "history.json").read_text())
    assert [h["val_mse"] for h in h1] == [h["val_mse"] for h in h2]
    with pytest.raises(ConfigError, match="cannot resume with a different lr"):
        train(ds, TrainConfig(**{**cfg4.to_json(), "lr": 1e-3}), tmp_path / "split", resume=True)
    with pytest.raises(ConfigError, match="trained on different data"):
        train(phase_dataset(seed=9), cfg4, tmp_path / "split", resume=True)


def test_early_stop_returns_the_best_epoch(tmp_path: Path) -> None:
    ds = phase_dataset(noise_val=True)
    cfg = TrainConfig(hidden=16, epochs=40, lr=1e-2, patience=2, val_fraction=0.25, keep_prob=1.0)
    model = train(ds, cfg, tmp_path)
    s = model.train_config
    assert s["stopped_early"] and s["epochs_run"] < 40
    assert s["epochs_run"] == s["best_epoch"] + 1 + cfg.patience
    hist = json.loads((tmp_path / "history.json").read_text())
    assert min(h["val_mse"] for h in hist) == pytest.approx(s["best_score"])
    # the returned weights are the best epoch's: recompute its validation loss
    _, val_idx = split_rows(ds, cfg.val_fraction, np.random.default_rng(cfg.seed))
    y = PFNNRuntime(model, "cubic", batch=len(val_idx))(ds.X[val_idx], ds.P[val_idx])
    mse = float(np.mean(((y - ds.Y[val_idx]) / model.Ystd) ** 2))
    assert mse == pytest.approx(s["best_score"], rel=1e-4)


def test_select_last_keeps_the_final_epoch_and_resumes_into_it(tmp_path: Path) -> None:
    ds = phase_dataset(noise_val=True)  # validation stops improving early
    cfg = TrainConfig(hidden=16, epochs=8, lr=1e-2, patience=0, val_fraction=0.25, keep_prob=1.0)
    best = train(ds, cfg, tmp_path / "a")
    assert best.train_config["selected_epoch"] == best.train_config["best_epoch"] < 7
    last = train(ds, TrainConfig(**{**cfg.to_json(), "select": "last"}), tmp_path / "b")
    assert last.train_config["selected_epoch"] == 7
    assert last.train_config["best_epoch"] == best.train_config["best_epoch"]
    assert not np.array_equal(best.weights[0], last.weights[0])
    # the last epoch's weights are the ones the checkpoint holds for going on
    ck = torch.load(tmp_path / "b" / "checkpoint.pt", weights_only=False)
    net = PFNN(4, 2, 16)
    net.load_state_dict(ck["model"])
    np.testing.assert_array_equal(net.control_points()[0][0], last.weights[0])
    # a finished run re-selects without training: select may change on resume
    again = train(
        ds, TrainConfig(**{**cfg.to_json(), "select": "last"}), tmp_path / "a", resume=True
    )
    for u, v in zip(_weights(again), _weights(last), strict=True):
        np.testing.assert_array_equal(u, v)
    with pytest.raises(ConfigError, match="select"):
        TrainConfig(select="first")


def test_validation_split_by_episode_else_tail() -> None:
    ds = phase_dataset(episodes=12)
    tr, va = split_rows(ds, 0.25, np.random.default_rng(0))
    assert ds.episode is not None
    assert set(ds.episode[tr]).isdisjoint(ds.episode[va])
    assert len(va) == 3 * 80 and len(tr) + len(va) == ds.n
    no_ep = Dataset(ds.X, ds.Y, ds.P, ds.input_layout, ds.output_layout, ds.meta)
    tr, va = split_rows(no_ep, 0.25, np.random.default_rng(0))
    np.testing.assert_array_equal(va, np.arange(720, 960))
    tr, va = split_rows(no_ep, 0.0, np.random.default_rng(0))
    assert len(va) == 0 and len(tr) == ds.n


def test_adamwr_schedule_and_normalised_weight_decay() -> None:
    assert restart_schedule(0.0, 10, 2) == (1.0, 10)
    assert restart_schedule(5.0, 10, 2)[0] == pytest.approx(0.5)
    assert restart_schedule(9.999, 10, 2)[0] == pytest.approx(0.0, abs=1e-6)
    assert restart_schedule(10.0, 10, 2) == (1.0, 20)  # warm restart, period doubled
    assert restart_schedule(20.0, 10, 2)[0] == pytest.approx(0.5)
    assert restart_schedule(30.0, 10, 2) == (1.0, 40)
    # lambda = lambda_norm * sqrt(b / (B T)), Loshchilov & Hutter 2017
    assert normalized_weight_decay(0.05, 32, 50_000, 10) == pytest.approx(
        0.05 * math.sqrt(32 / 500_000)
    )


def test_weight_decay_is_decoupled_and_unscaled_by_alpha(tmp_path: Path) -> None:
    """With zero data gradient (lr-free check): after one step theta = theta (1 - eta lambda)
    minus Adam's update; compare two runs that differ only in weight decay."""
    ds = phase_dataset(n=64, episodes=2)
    base = {**SMALL.to_json(), "epochs": 1, "batch_size": 64, "val_fraction": 0.0, "gamma": 0.0,
            "keep_prob": 1.0}  # fmt: skip
    a = train(ds, TrainConfig(**{**base, "weight_decay": 0.0}), tmp_path / "a")
    b = train(ds, TrainConfig(**{**base, "weight_decay": 0.5}), tmp_path / "b")
    init = PFNN(4, 2, 16, generator=torch.Generator().manual_seed(0)).control_points()[0][0]
    lam = normalized_weight_decay(0.5, 64, 64, 10)  # eta = 1 at step 0
    np.testing.assert_allclose(b.weights[0], a.weights[0] - lam * init, atol=1e-7)


def test_l1_term_is_gamma_times_the_mean_of_the_three_weight_means() -> None:
    """At zero residual the MSE has no gradient, so one SGD step of size 1 moves every
    weight by exactly ``gamma * sign(w) / (3 * numel)`` (the original PFNN code's divisor
    is 6: twice less penalty at the same gamma), and no bias at all."""
    from robopfnn.pfnn.training import training_step

    net = PFNN(4, 2, 16, keep_prob=1.0, generator=torch.Generator().manual_seed(3))
    x, p = torch.randn(8, 4), torch.rand(8) * TWO_PI
    y = net(x, p).detach()
    before = [t.detach().clone() for t in net.parameters()]
    mean_abs = [float(w.abs().mean()) for w in before[0::2]]
    assert float(net.l1_penalty().detach()) == pytest.approx(sum(mean_abs) / 3, rel=1e-6)
    opt = torch.optim.SGD(net.parameters(), lr=1.0)
    gamma = 0.01
    assert float(training_step(net, net, opt, x, y, p, None, gamma)) == 0.0
    for layer, w0, b0 in zip(net.pf_layers, before[0::2], before[1::2], strict=True):
        want = w0 - gamma * torch.sign(w0) / (3 * w0.numel())
        torch.testing.assert_close(layer.weight.detach(), want, rtol=0, atol=1e-9)
        torch.testing.assert_close(layer.bias.detach(), b0, rtol=0, atol=0)


def test_config_and_data_refusals(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="train config lr=0, must be > 0"):
        TrainConfig(lr=0)
    with pytest.raises(ConfigError, match=r"keep_prob=1.5, must be in \(0, 1\]"):
        TrainConfig(keep_prob=1.5)
    with pytest.raises(ConfigError, match="unknown train config field"):
        TrainConfig.from_json({"lr": 1e-3, "momentum": 0.9})
    ds = phase_dataset()
    bare = Dataset(ds.X, ds.Y, ds.P, ds.input_layout, ds.output_layout, {"robot": "arm"})
    with pytest.raises(ConfigError, match="dataset meta lacks joint_names, control_period_s"):
        train(bare, SMALL, tmp_path)
    with pytest.raises(ConfigError, match="fewer than one batch"):
        train(phase_dataset(n=24, episodes=2), SMALL, tmp_path)


def test_normalisation_averages_std_in_groups_and_applies_weights() -> None:
    rng = np.random.default_rng(0)
    d = np.concatenate([rng.normal(0, 1, (5000, 1)), rng.normal(5, 3, (5000, 1)),
                        rng.normal(0, 2, (5000, 2)), np.full((5000, 1), 7.0)], axis=1)  # fmt: skip
    lay = Layout.of(("ab", 2), ("cd", 2, 2.0), ("const", 1))
    norm = fit_normalization(d, lay)
    np.testing.assert_allclose(norm.mean, d.mean(0), rtol=1e-5, atol=1e-5)
    s_ab = d[:, :2].std(0).mean()
    s_cd = d[:, 2:4].std(0).mean() / 2.0
    np.testing.assert_allclose(norm.std, [s_ab, s_ab, s_cd, s_cd, 1.0], rtol=1e-5)
    np.testing.assert_allclose(norm.invert(norm.apply(d)), d, rtol=1e-4, atol=1e-4)


def test_torchrun_two_processes_equal_one_process(tmp_path: Path) -> None:
    """DDP on CPU with gloo: 2 processes x 16 rows == 1 process x 32 rows, dropout on.

    Comparable because the whole global batch's permutation and dropout masks are drawn from
    the same generator on every rank and each rank takes its share of rows; DDP averages the
    per-rank mean gradients, which is the global mean gradient.
    """
    data = phase_dataset().save(tmp_path / "data.npz")
    flags = ["--hidden", "16", "--epochs", "2", "--lr", "3e-3", "--val-fraction", "0.2"]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    two = subprocess.run(
        [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node=2",
         "-m", "robopfnn", "train", str(data), "-o", str(tmp_path / "ddp.npz"), *flags],
        capture_output=True, text=True, env=env, timeout=240,
    )  # fmt: skip
    assert two.returncode == 0, two.stderr[-3000:]
    one = subprocess.run(
        [sys.executable, "-m", "robopfnn", "train", str(data), "-o", str(tmp_path / "one.npz"),
         *flags],
        capture_output=True, text=True, env=env, timeout=240,
    )  # fmt: skip
    assert one.returncode == 0, one.stderr[-3000:]
    a, b = load_model(tmp_path / "ddp.npz"), load_model(tmp_path / "one.npz")
    assert a.train_config["world_size"] == 2 and b.train_config["world_size"] == 1
    for u, v in zip(_weights(a), _weights(b), strict=True):
        np.testing.assert_allclose(u, v, atol=1e-6, rtol=0)
    init = PFNN(4, 2, 16, generator=torch.Generator().manual_seed(0)).control_points()[0][0]
    assert np.max(np.abs(a.weights[0] - init)) > 1e-3  # training did move the weights
    assert a.train_config["best_score"] == pytest.approx(b.train_config["best_score"], rel=1e-6)


def test_cli_train_inspect_export(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    data = phase_dataset().save(tmp_path / "data.npz")
    model_path = tmp_path / "m.npz"
    rc = cli_main(["train", str(data), "-o", str(model_path), "--hidden", "8", "--epochs", "2",
                   "--keep-prob", "1", "--threads", "1"])  # fmt: skip
    assert rc == 0
    out = capsys.readouterr().out
    assert f"wrote {model_path} (4-8-8-2, 2 epochs" in out
    assert (tmp_path / "m_run" / "checkpoint.pt").is_file()
    assert json.loads((tmp_path / "m.config.json").read_text())["config"]["hidden"] == 8
    assert cli_main(["inspect", str(model_path)]) == 0
    out = capsys.readouterr().out
    assert "network   4 -> 8 -> 8 -> 2, 4 control points" in out
    assert "robot     arm, control period 20 ms" in out
    assert "joints    j1, j2" in out
    assert "a                       0:2" in out
    assert "runtime   numpy cubic on the mean input at phase 0: 2 outputs, finite" in out
    assert cli_main(["export", str(model_path), "--format", "pfnn-bin", str(tmp_path / "bin")]) == 0
    assert (tmp_path / "bin" / "W0_049.bin").stat().st_size == 8 * 4 * 4
    assert cli_main(["inspect", str(tmp_path / "nope.npz")]) == 2
    assert "nope.npz: no such" in capsys.readouterr().err
    tuned = tmp_path / "tuned.npz"
    argv = ["train", str(data), "-o", str(tuned), "--init", str(model_path), "--epochs", "1",
            "--threads", "1"]  # fmt: skip
    assert cli_main([*argv, "--hidden", "16"]) == 2
    assert "it is 8 wide, the training 16" in capsys.readouterr().err
    assert cli_main([*argv, "--hidden", "8"]) == 0
    assert load_model(tuned).train_config["init"]["data_hash"] == load_model(model_path).data_hash


def test_a_warm_start_begins_at_the_model_it_is_given(tmp_path: Path) -> None:
    """--init: the first model's weights and normalisation carry over; with a vanishing step
    the fine-tune returns them; on other data it keeps the first normalisation; trained on,
    its loss keeps falling from where the first run ended."""
    first = train(phase_dataset(), SMALL, tmp_path / "a")
    other = phase_dataset(seed=3)
    frozen = TrainConfig(hidden=16, epochs=1, batch_size=32, lr=1e-30, gamma=0.0,
                         weight_decay=0.0, val_fraction=0.2)  # fmt: skip
    same = train(other, frozen, tmp_path / "b", init=first)
    for w0, w1 in zip(_weights(first), _weights(same), strict=True):
        np.testing.assert_allclose(w1, w0, atol=1e-6)
    np.testing.assert_array_equal(same.Xmean, first.Xmean)
    np.testing.assert_array_equal(same.Ystd, first.Ystd)
    assert json.loads((tmp_path / "b" / "config.json").read_text())["init"]["data_hash"]
    on = train(phase_dataset(), replace_cfg(SMALL, epochs=3), tmp_path / "c", init=first)
    fresh = json.loads((tmp_path / "a" / "history.json").read_text())
    cont = json.loads((tmp_path / "c" / "history.json").read_text())
    assert cont[0]["val_mse"] < fresh[0]["val_mse"]
    assert on.train_config["init"]["data_hash"] == first.data_hash


def test_a_warm_start_that_does_not_fit_is_refused(tmp_path: Path) -> None:
    first = train(phase_dataset(), SMALL, tmp_path / "a")
    with pytest.raises(ConfigError, match="16 wide, the training 8"):
        train(phase_dataset(), replace_cfg(SMALL, hidden=8), tmp_path / "b", init=first)
    ds = phase_dataset()
    wider = Dataset(X=np.c_[ds.X, ds.X[:, :1]], Y=ds.Y, P=ds.P,
                    input_layout=Layout.of(("a", 2), ("b", 3)), output_layout=ds.output_layout,
                    meta=dict(META), episode=ds.episode)  # fmt: skip
    with pytest.raises(ConfigError, match="layouts"):
        train(wider, SMALL, tmp_path / "c", init=first)
    quad = Dataset(X=ds.X, Y=ds.Y, P=ds.P, input_layout=ds.input_layout,
                   output_layout=ds.output_layout, episode=ds.episode,
                   meta={**META, "robot": "quadruped"})  # fmt: skip
    with pytest.raises(ConfigError, match="quadruped"):
        train(quad, SMALL, tmp_path / "d", init=first)


def replace_cfg(cfg: TrainConfig, **kw: object) -> TrainConfig:
    import dataclasses

    return dataclasses.replace(cfg, **kw)  # type: ignore[arg-type]
