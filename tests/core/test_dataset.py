"""Dataset files: round trip and refusals."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from robopfnn.dataset import Dataset
from robopfnn.errors import ConfigError, FileFormatError
from robopfnn.layout import Layout


def _ds(rng: np.random.Generator) -> Dataset:
    return Dataset(
        X=rng.normal(size=(10, 5)).astype(np.float32),
        Y=rng.normal(size=(10, 3)).astype(np.float32),
        P=rng.uniform(0, 6.28, 10).astype(np.float32),
        input_layout=Layout.of(("a", 2), ("b", 3, 2.0)),
        output_layout=Layout.of(("y", 3)),
        meta={"robot": "arm"},
        episode=np.arange(10) // 5,
    )


def test_round_trip_keeps_everything(tmp_path: Path) -> None:
    ds = _ds(np.random.default_rng(0))
    back = Dataset.load(ds.save(tmp_path / "d.npz"))
    np.testing.assert_array_equal(back.X, ds.X)
    np.testing.assert_array_equal(back.P, ds.P)
    assert back.input_layout == ds.input_layout and back.meta == {"robot": "arm"}
    assert back.episode is not None and back.episode.tolist() == ds.episode.tolist()  # type: ignore[union-attr]
    assert back.content_hash() == ds.content_hash()


def test_refuses_bad_shapes_nan_and_garbage(tmp_path: Path) -> None:
    ds = _ds(np.random.default_rng(1))
    with pytest.raises(FileFormatError, match="X has 5 columns but the input layout covers 4"):
        Dataset(ds.X, ds.Y, ds.P, Layout.of(("a", 4)), ds.output_layout)
    bad = ds.X.copy()
    bad[0, 0] = np.nan
    with pytest.raises(FileFormatError, match="X holds NaN"):
        Dataset(bad, ds.Y, ds.P, ds.input_layout, ds.output_layout)
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip")
    with pytest.raises(FileFormatError, match="unreadable dataset file"):
        Dataset.load(junk)
    with pytest.raises(FileFormatError, match="no such dataset file"):
        Dataset.load(tmp_path / "absent.npz")


def test_every_truncation_is_a_clear_error(tmp_path: Path) -> None:
    ds = _ds(np.random.default_rng(2))
    raw = ds.save(tmp_path / "d.npz").read_bytes()
    cut = tmp_path / "cut.npz"
    for n in range(0, len(raw), max(1, len(raw) // 40)):
        cut.write_bytes(raw[:n])
        with pytest.raises(FileFormatError):
            Dataset.load(cut)


def test_header_without_layout_is_named(tmp_path: Path) -> None:
    path = tmp_path / "h.npz"
    header = '{"format": "robopfnn-dataset", "format_version": 1, "output_layout": []}'
    np.savez(path, X=np.zeros((1, 1)), Y=np.zeros((1, 1)), P=np.zeros(1), header=np.array(header))
    with pytest.raises(FileFormatError, match="dataset header lacks 'input_layout'"):
        Dataset.load(path)


def test_every_kth_row_keeps_layouts_and_episodes() -> None:
    ds = _ds(np.random.default_rng(1))
    thin = ds.every(3)
    np.testing.assert_array_equal(thin.X, ds.X[[0, 3, 6, 9]])
    np.testing.assert_array_equal(thin.P, ds.P[[0, 3, 6, 9]])
    assert thin.episode is not None and thin.episode.tolist() == [0, 0, 1, 1]
    assert thin.input_layout == ds.input_layout and thin.meta["row_stride"] == 3
    assert ds.every(1) is ds
    with pytest.raises(ConfigError, match="row stride must be >= 1"):
        ds.every(0)
