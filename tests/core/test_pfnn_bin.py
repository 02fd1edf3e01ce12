"""Export to / import from the original PFNN demo's raw float32 files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from robopfnn.errors import ConfigError, FileFormatError
from robopfnn.geometry import TWO_PI
from robopfnn.layout import Layout
from robopfnn.pfnn.modelfile import PFNNModel
from robopfnn.pfnn.pfnn_bin import export_pfnn_bin, import_pfnn_bin
from robopfnn.pfnn.phase import phase_function
from robopfnn.pfnn.runtime import PFNNRuntime


def model_of(nx: int, ny: int, hidden: int, seed: int = 0) -> PFNNModel:
    rng = np.random.default_rng(seed)

    def f(*shape: int, s: float = 1.0) -> np.ndarray:
        return (rng.normal(size=shape) * s).astype(np.float32)

    return PFNNModel(
        weights=(f(4, hidden, nx, s=0.1), f(4, hidden, hidden, s=0.1), f(4, ny, hidden, s=0.1)),
        biases=(f(4, hidden), f(4, hidden), f(4, ny)),
        Xmean=f(nx), Xstd=np.abs(f(nx)) + 0.5, Ymean=f(ny), Ystd=np.abs(f(ny)) + 0.5,
        input_layout=Layout.of(("a", nx - 2), ("b", 2)), output_layout=Layout.of(("y", ny)),
        robot="quadruped", joint_names=("fl", "fr"), control_period_s=1 / 60,
    )  # fmt: skip


def test_demo_network_file_sizes_and_byte_layout(tmp_path: Path) -> None:
    """The 342-512-512-311 network of the demo: W0 is (512, 342) = 700,416 bytes, row-major LE."""
    m = model_of(342, 311, 512)
    files = export_pfnn_bin(m, tmp_path)
    assert len(files) == 6 * 50 + 4 + 1
    sizes = {
        "W0": 512 * 342 * 4, "W1": 512 * 512 * 4, "W2": 311 * 512 * 4,
        "b0": 512 * 4, "b1": 512 * 4, "b2": 311 * 4,
    }  # fmt: skip
    assert sizes["W0"] == 700_416
    for name, size in sizes.items():
        for i in (0, 17, 49):
            assert (tmp_path / f"{name}_{i:03d}.bin").stat().st_size == size
    for name, n in (("Xmean", 342), ("Xstd", 342), ("Ymean", 311), ("Ystd", 311)):
        assert (tmp_path / f"{name}.bin").stat().st_size == 4 * n
    # sample 0 is phase 0 = control point 0 exactly; row-major: row r is W0[r, :]
    raw = np.fromfile(tmp_path / "W0_000.bin", dtype="<f4")
    np.testing.assert_array_equal(raw[:342], m.weights[0][0, 0])
    np.testing.assert_array_equal(raw.reshape(512, 342), m.weights[0][0])
    raw = np.fromfile(tmp_path / "W1_030.bin", dtype="<f4").reshape(512, 512)
    np.testing.assert_allclose(raw, phase_function(m.weights[1], TWO_PI * 30 / 50), atol=1e-6)


def test_import_as_constant_runtime_reproduces_export(tmp_path: Path) -> None:
    m = model_of(12, 7, 20)
    export_pfnn_bin(m, tmp_path)
    sampled = import_pfnn_bin(tmp_path)
    assert sampled.n_samples == 50
    rng = np.random.default_rng(1)
    x = rng.normal(size=(64, 12)).astype(np.float32)
    p = rng.uniform(-10, 10, 64)
    ours = PFNNRuntime(m, "constant", batch=64)
    theirs = PFNNRuntime(sampled, "constant", batch=64)
    np.testing.assert_allclose(theirs(x, p), ours(x, p), atol=1e-6)
    # at the 50 sample phases the imported network is the exact cubic model
    cubic = PFNNRuntime(m, "cubic")
    single = PFNNRuntime(sampled, "constant")
    for i in range(0, 50, 7):
        q = TWO_PI * i / 50 + 1e-9
        np.testing.assert_allclose(single(x[i], q), cubic(x[i], q), atol=2e-5)
    # linear works too (every 5th sample), cubic needs control points
    np.testing.assert_allclose(
        PFNNRuntime(sampled, "linear", batch=64)(x, p),
        PFNNRuntime(m, "linear", batch=64)(x, p),
        atol=1e-5,
    )
    with pytest.raises(ConfigError, match="cubic mode needs control points"):
        PFNNRuntime(sampled, "cubic")


def test_control_points_recovered_by_least_squares(tmp_path: Path) -> None:
    m = model_of(6, 4, 10)
    export_pfnn_bin(m, tmp_path)
    back, residual = import_pfnn_bin(tmp_path).to_model()
    assert residual < 1e-5
    for a, b in zip(back.weights + back.biases, m.weights + m.biases, strict=True):
        np.testing.assert_allclose(a, b, atol=1e-5)
    # metadata came back through the sidecar
    assert back.robot == "quadruped" and back.joint_names == ("fl", "fr")
    assert back.input_layout == m.input_layout
    # without the sidecar (the demo's own files) defaults are used
    (tmp_path / "robopfnn.json").unlink()
    bare, _ = import_pfnn_bin(tmp_path).to_model()
    assert bare.robot == "unknown" and bare.input_layout == Layout.of(("x", 6))


def test_import_refusals_name_the_file(tmp_path: Path) -> None:
    export_pfnn_bin(model_of(6, 4, 10), tmp_path)
    (tmp_path / "W1_013.bin").write_bytes(b"\0" * (10 * 10 * 4 - 4))
    with pytest.raises(
        FileFormatError, match=r"W1_013.bin: 396 bytes = 99 float32 values, expected 100"
    ):
        import_pfnn_bin(tmp_path)
    (tmp_path / "W1_013.bin").unlink()
    with pytest.raises(FileFormatError, match=r"W1_013\.bin: missing pfnn-bin file"):
        import_pfnn_bin(tmp_path)
    (tmp_path / "Xmean.bin").write_bytes(b"abc")
    with pytest.raises(FileFormatError, match=r"Xmean\.bin: 3 bytes is not a whole number"):
        import_pfnn_bin(tmp_path)
    with pytest.raises(FileFormatError, match="no such pfnn-bin directory"):
        import_pfnn_bin(tmp_path / "nope")
