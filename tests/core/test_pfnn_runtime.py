"""The numpy runtime: torch-free, modes against each other and against the phase function."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from robopfnn.errors import ConfigError
from robopfnn.geometry import TWO_PI
from robopfnn.layout import Layout
from robopfnn.pfnn.modelfile import PFNNModel
from robopfnn.pfnn.phase import phase_function, phase_samples
from robopfnn.pfnn.runtime import PFNNRuntime


def random_model(
    nx: int = 9, ny: int = 6, hidden: int = 24, seed: int = 0, scale: float = 4.0
) -> PFNNModel:
    """Random control points with the original's init scale, non-trivial normalisation."""
    rng = np.random.default_rng(seed)

    def w(o: int, i: int) -> np.ndarray:
        bound = np.sqrt(6 / (o * i)) * scale  # default 4x the init: visibly phase-dependent
        return rng.uniform(-bound, bound, (4, o, i)).astype(np.float32)

    def b(o: int) -> np.ndarray:
        return rng.normal(0, 0.3, (4, o)).astype(np.float32)

    return PFNNModel(
        weights=(w(hidden, nx), w(hidden, hidden), w(ny, hidden)),
        biases=(b(hidden), b(hidden), b(ny)),
        Xmean=rng.normal(size=nx).astype(np.float32),
        Xstd=rng.uniform(0.5, 2, nx).astype(np.float32),
        Ymean=rng.normal(size=ny).astype(np.float32),
        Ystd=rng.uniform(0.5, 2, ny).astype(np.float32),
        input_layout=Layout.of(("x", nx)),
        output_layout=Layout.of(("y", ny)),
        robot="arm",
        joint_names=("j0", "j1"),
        control_period_s=0.02,
    )


def reference(model: PFNNModel, x: np.ndarray, phase: float) -> np.ndarray:
    """Weight blending in float64, written plainly: the independent second implementation."""
    h = (x.astype(np.float64) - model.Xmean) / model.Xstd
    for layer in range(3):
        w = phase_function(model.weights[layer].astype(np.float64), phase)
        b = phase_function(model.biases[layer].astype(np.float64), phase)
        h = w @ h + b
        if layer < 2:
            h = np.where(h > 0, h, np.expm1(np.minimum(h, 0)))
    return h * model.Ystd + model.Ymean


def test_runtime_never_imports_torch() -> None:
    code = (
        "import sys, numpy as np\n"
        "import robopfnn.pfnn.runtime, robopfnn.pfnn.modelfile\n"
        "import robopfnn.pfnn.pfnn_bin, robopfnn.pfnn.phase\n"
        "assert 'torch' not in sys.modules, 'torch was imported'\n"
        "print('ok')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"


@pytest.mark.parametrize("phase", [0.0, 0.7, TWO_PI - 1e-6, TWO_PI, -0.3, -TWO_PI - 1.0, 20.0])
def test_cubic_single_matches_weight_blending_reference(phase: float) -> None:
    model = random_model()
    rt = PFNNRuntime(model, "cubic")
    x = np.random.default_rng(1).normal(size=model.nx).astype(np.float32)
    np.testing.assert_allclose(rt(x, phase), reference(model, x, phase), atol=2e-5)


@pytest.mark.parametrize("mode", ["cubic", "linear", "constant"])
def test_batch_equals_single_and_rows_are_independent(mode: str) -> None:
    model = random_model()
    rng = np.random.default_rng(2)
    x = rng.normal(size=(37, model.nx)).astype(np.float32)
    p = rng.uniform(-10, 10, 37)
    rt = PFNNRuntime(model, mode, batch=64)  # type: ignore[arg-type]
    rt1 = PFNNRuntime(model, mode)  # type: ignore[arg-type]
    yb = rt(x, p)
    assert yb.shape == (37, model.ny) and yb.dtype == np.float32
    ys = np.stack([rt1(xi, pi) for xi, pi in zip(x, p, strict=True)])
    # spread phases: linear/constant batches run on the control points (float rounding only)
    np.testing.assert_allclose(yb, ys, atol=1e-5, rtol=1e-5)
    # a smaller batch through the same buffers, a scalar phase broadcast to every row (one
    # weight set: the grouped path) and two nearby phases (two weight sets)
    np.testing.assert_allclose(rt(x[:5], 1.0), np.stack([rt1(xi, 1.0) for xi in x[:5]]), atol=2e-6)
    p2 = np.array([1.0, 1.0, 1.2, 1.2, 1.0])
    np.testing.assert_allclose(
        rt(x[:5], p2), np.stack([rt1(xi, pi) for xi, pi in zip(x[:5], p2, strict=True)]), atol=2e-6
    )
    # results are fresh arrays, not views of internal buffers
    first = rt1(x[0], p[0])
    keep = first.copy()
    rt1(x[1], p[1])
    np.testing.assert_array_equal(first, keep)


def test_linear_and_constant_equal_cubic_at_their_samples() -> None:
    model = random_model()
    x = np.random.default_rng(3).normal(size=model.nx).astype(np.float32)
    cubic = PFNNRuntime(model, "cubic")
    for mode, n in (("linear", 10), ("constant", 50)):
        rt = PFNNRuntime(model, mode)  # type: ignore[arg-type]
        for i in range(n):
            p = TWO_PI * i / n + 1e-9
            np.testing.assert_allclose(rt(x, p), cubic(x, p), atol=2e-5, err_msg=f"{mode} {i}")


def test_sample_interpolation_error_within_taylor_bounds() -> None:
    """Weight-space error of the precomputed modes against the analytic interpolation bounds.

    Linear interpolation at spacing h errs by at most h^2/8 max|f''|, the demo's constant
    (floor) lookup by at most h max|f'|; derivatives of the cubic are taken on a fine grid.
    """
    cp = np.random.default_rng(4).normal(size=(4, 50))
    fine = np.linspace(0, TWO_PI, 4001)
    f = np.stack([phase_function(cp, p) for p in fine])
    dp = fine[1] - fine[0]
    d1 = np.max(np.abs(np.diff(f, axis=0))) / dp
    d2 = np.max(np.abs(np.diff(f, 2, axis=0))) / dp**2
    lin, const = phase_samples(cp, 10), phase_samples(cp, 50)
    e_lin = e_const = 0.0
    for p, fp in zip(fine[:-1], f[:-1], strict=True):
        s = p * 10 / TWO_PI
        i, t = int(s) % 10, s - int(s)
        e_lin = max(e_lin, np.max(np.abs((1 - t) * lin[i] + t * lin[(i + 1) % 10] - fp)))
        e_const = max(e_const, np.max(np.abs(const[int(p * 50 / TWO_PI) % 50] - fp)))
    assert e_lin <= (TWO_PI / 10) ** 2 / 8 * d2 * 1.01
    assert e_const <= TWO_PI / 50 * d1 * 1.01
    assert e_lin > 0.1 * (TWO_PI / 10) ** 2 / 8 * d2  # the bound is not vacuous


def sampled_reference(model: PFNNModel, x: np.ndarray, phase: float, mode: str) -> np.ndarray:
    """Linear/constant modes as the demo does them: blend (or pick) precomputed *weights*."""
    n = 10 if mode == "linear" else 50
    s = phase * n / TWO_PI
    i, t = int(np.floor(s)) % n, s - np.floor(s)
    h = (x.astype(np.float64) - model.Xmean) / model.Xstd
    for layer in range(3):
        ws = phase_samples(model.weights[layer].astype(np.float64), n)
        bs = phase_samples(model.biases[layer].astype(np.float64), n)
        if mode == "linear":
            w = (1 - t) * ws[i] + t * ws[(i + 1) % n]
            b = (1 - t) * bs[i] + t * bs[(i + 1) % n]
        else:
            w, b = ws[i], bs[i]
        h = w @ h + b
        if layer < 2:
            h = np.where(h > 0, h, np.expm1(np.minimum(h, 0)))
    return h * model.Ystd + model.Ymean


@pytest.mark.parametrize("mode", ["linear", "constant"])
def test_precomputed_modes_match_weight_blending_reference(mode: str) -> None:
    model = random_model(seed=6)
    rng = np.random.default_rng(6)
    rt = PFNNRuntime(model, mode)  # type: ignore[arg-type]
    rtb = PFNNRuntime(model, mode, batch=20)  # type: ignore[arg-type]
    x = rng.normal(size=(20, model.nx)).astype(np.float32)
    p = rng.uniform(-10, 10, 20)
    want = np.stack([sampled_reference(model, xi, pi, mode) for xi, pi in zip(x, p, strict=True)])
    np.testing.assert_allclose(
        np.stack([rt(xi, pi) for xi, pi in zip(x, p, strict=True)]), want, atol=2e-5
    )
    np.testing.assert_allclose(rtb(x, p), want, atol=2e-5)


def test_linear_and_constant_output_error_against_cubic() -> None:
    """Stated tolerance (README): for a network at the original init scale with independent
    random control points (a worst case: trained control points are correlated), linear and
    constant modes stay within 0.2 output std (Ystd) of cubic over a whole cycle."""
    model = random_model(seed=5, scale=1.0)
    rng = np.random.default_rng(5)
    x = rng.normal(size=(500, model.nx)).astype(np.float32)
    p = np.linspace(0, TWO_PI, 500, endpoint=False)
    y = {m: PFNNRuntime(model, m, batch=500)(x, p) for m in ("cubic", "linear", "constant")}  # type: ignore[arg-type]
    for mode in ("linear", "constant"):
        err = np.max(np.abs(y[mode] - y["cubic"]) / model.Ystd)
        assert 1e-3 < err < 0.2, (mode, err)


def test_bad_calls_say_what_is_wrong() -> None:
    model = random_model()
    rt = PFNNRuntime(model, "cubic", batch=4)
    with pytest.raises(ConfigError, match="input has 3 features, the model takes 9"):
        rt(np.zeros(3), 0.0)
    with pytest.raises(ConfigError, match=r"batch of 5 rows, this runtime was built for 1..4"):
        rt(np.zeros((5, 9)), 0.0)
    with pytest.raises(ConfigError, match="one input takes one phase"):
        rt(np.zeros(9), np.zeros(2))
    with pytest.raises(ConfigError, match="runtime mode 'quartic' unknown"):
        PFNNRuntime(model, "quartic")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="batch must be >= 1"):
        PFNNRuntime(model, "cubic", batch=0)
