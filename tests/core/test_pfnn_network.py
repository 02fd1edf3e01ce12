"""The torch PFNN: gradients, both forward paths, the numpy runtime, why the phase matters."""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np
import pytest
import torch
from torch import nn

from robopfnn.geometry import TWO_PI
from robopfnn.layout import Layout
from robopfnn.pfnn.modelfile import PFNNModel
from robopfnn.pfnn.network import (
    PFNN,
    PhaseFunctionedLinear,
    draw_dropout_masks,
    phase_coefficients_torch,
)
from robopfnn.pfnn.phase import phase_coefficients
from robopfnn.pfnn.runtime import PFNNRuntime

EDGE_PHASES = [0.0, float(np.nextafter(np.float32(TWO_PI), np.float32(0))), TWO_PI - 1e-7, TWO_PI,
               -1e-7, -0.5, -TWO_PI, -9.0, 1.0, math.pi, 12.0]  # fmt: skip


@pytest.fixture(autouse=True)
def _one_thread() -> Iterator[None]:
    """Tiny networks run fastest on one thread (and the CI machine is shared)."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


def _net(nx: int = 7, ny: int = 5, hidden: int = 16, seed: int = 0) -> PFNN:
    g = torch.Generator().manual_seed(seed)
    net = PFNN(nx, ny, hidden, generator=g)
    with torch.no_grad():  # non-zero biases so they are exercised too
        for layer in net.pf_layers:
            layer.bias.normal_(0.0, 0.3, generator=g)
    return net


def test_init_is_the_originals() -> None:
    layer = PhaseFunctionedLinear(30, 20, generator=torch.Generator().manual_seed(0))
    bound = math.sqrt(6 / (30 * 20))
    w = layer.weight.detach()
    assert w.shape == (4, 20, 30)
    assert float(w.abs().max()) <= bound
    assert float(w.abs().max()) > 0.95 * bound  # uniform over the whole range
    assert abs(float(w.std()) - bound / math.sqrt(3)) < 0.05 * bound
    assert torch.all(layer.bias == 0)


def test_gradcheck_phase_functioned_layer() -> None:
    """Analytic gradients of both forward paths w.r.t. input, weights and biases (float64)."""
    g = torch.Generator().manual_seed(0)
    layer = PhaseFunctionedLinear(3, 2, generator=g, dtype=torch.float64)
    x = torch.randn(5, 3, dtype=torch.float64, generator=g, requires_grad=True)
    w = layer.weight.detach().clone().requires_grad_(True)
    b = torch.randn(4, 2, dtype=torch.float64, generator=g, requires_grad=True)
    phase = torch.tensor([0.1, 1.7, 3.2, 4.9, -2.0], dtype=torch.float64)
    coeffs = phase_coefficients_torch(phase, torch.float64)
    for method in ("forward", "forward_weight_blend"):

        def f(
            x: torch.Tensor, w: torch.Tensor, b: torch.Tensor, method: str = method
        ) -> torch.Tensor:
            return _call(layer, method, {"weight": w, "bias": b}, x, coeffs)

        assert torch.autograd.gradcheck(f, (x, w, b))


def _call(
    layer: PhaseFunctionedLinear,
    method: str,
    params: dict[str, torch.Tensor],
    x: torch.Tensor,
    coeffs: torch.Tensor,
) -> torch.Tensor:
    """Call ``layer.<method>`` with ``params`` substituted for its parameters."""

    class _Bound(nn.Module):
        def forward(self, x: torch.Tensor, coeffs: torch.Tensor) -> torch.Tensor:
            return getattr(layer, method)(x, coeffs)

    wrapper = _Bound()
    wrapper.layer = layer
    full = {f"layer.{k}": v for k, v in params.items()}
    return torch.func.functional_call(wrapper, full, (x, coeffs))


def test_weight_blending_equals_output_blending_with_dropout_masks() -> None:
    net = _net()
    g = torch.Generator().manual_seed(3)
    x = torch.randn(64, 7, generator=g)
    p = torch.rand(64, generator=g) * 20 - 10
    masks = draw_dropout_masks(64, net.layer_widths, 0.7, g, torch.device("cpu"))
    a = net(x, p, masks)
    b = net.forward_weight_blend(x, p, masks)
    torch.testing.assert_close(a, b, atol=1e-5, rtol=1e-5)
    # gradients agree as well
    ga = torch.autograd.grad(a.square().sum(), list(net.parameters()))
    gb = torch.autograd.grad(
        net.forward_weight_blend(x, p, masks).square().sum(), list(net.parameters())
    )
    for u, v in zip(ga, gb, strict=True):
        torch.testing.assert_close(u, v, atol=1e-4, rtol=1e-4)


def test_dropout_masks_keep_rate() -> None:
    g = torch.Generator().manual_seed(0)
    (m,) = draw_dropout_masks(1000, [100], 0.7, g, torch.device("cpu"))
    np.testing.assert_allclose(np.unique(m.numpy()), [0.0, 1 / 0.7], rtol=1e-6)
    assert abs(float((m > 0).float().mean()) - 0.7) < 0.01


def test_torch_forward_equals_numpy_cubic_runtime() -> None:
    net = _net().eval()
    rng = np.random.default_rng(0)
    weights, biases = net.control_points()
    model = PFNNModel(
        weights=tuple(weights), biases=tuple(biases),  # type: ignore[arg-type]
        Xmean=rng.normal(size=7).astype(np.float32), Xstd=rng.uniform(0.5, 2, 7).astype(np.float32),
        Ymean=rng.normal(size=5).astype(np.float32), Ystd=rng.uniform(0.5, 2, 5).astype(np.float32),
        input_layout=Layout.of(("x", 7)), output_layout=Layout.of(("y", 5)),
        robot="arm", joint_names=("a",), control_period_s=0.02,
    )  # fmt: skip
    phases = np.array(EDGE_PHASES + list(rng.uniform(-20, 20, 30)))
    x = rng.normal(size=(len(phases), 7)).astype(np.float32) * 2
    with torch.no_grad():
        xn = torch.from_numpy((x - model.Xmean) / model.Xstd)
        y_torch = net(xn, torch.from_numpy(phases)).numpy() * model.Ystd + model.Ymean
    rt = PFNNRuntime(model, "cubic", batch=len(phases))
    np.testing.assert_allclose(rt(x, phases), y_torch, atol=1e-5, rtol=0)
    rt1 = PFNNRuntime(model, "cubic")
    for xi, pi, yi in zip(x, phases, y_torch, strict=True):
        np.testing.assert_allclose(rt1(xi, pi), yi, atol=1e-5, rtol=0)
    # the edge phases do land in different segments (the test would catch a wrap bug)
    assert abs(float(rt1(x[0], EDGE_PHASES[1])[0] - rt1(x[0], 3.0)[0])) > 1e-3


def test_model_shapes() -> None:
    net = _net()
    out = net(torch.zeros(3, 7), torch.zeros(3))
    assert out.shape == (3, 5)
    assert sum(p.numel() for p in net.parameters()) == 4 * (7 * 16 + 16 + 16 * 16 + 16 + 16 * 5 + 5)


def _phase_task(n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A target whose linear map from x switches with the phase.

    The map is A_0, A_1, A_2, A_3 (fixed random 2x3 matrices) at p = 0, pi/2, pi, 3pi/2 and
    blends smoothly (Catmull-Rom) between them: ``y = sum_j c_j(p) A_j x``.
    """
    maps = np.random.default_rng(42).normal(size=(4, 2, 3))
    x = rng.normal(size=(n, 3))
    p = rng.uniform(0, TWO_PI, n)
    y = np.einsum("bj,joi,bi->bo", phase_coefficients(p), maps, x)
    return x.astype(np.float32), y.astype(np.float32), p.astype(np.float32)


def test_pfnn_beats_a_same_size_mlp_that_sees_the_phase() -> None:
    """Same widths (3 -> 32 -> 32 -> 2), same optimiser, steps and batches, no dropout.

    One MLP gets the raw phase as an extra input, one gets (sin p, cos p), which spares it
    learning the wrap at 2 pi. Validation MSE after 500 steps (measured when written:
    PFNN 0.006, MLP(sin, cos) 0.043, MLP(p) 0.42; target variance 1.4).
    """
    rng = np.random.default_rng(0)
    x, y, p = _phase_task(4096, rng)
    xv, yv, pv = _phase_task(1024, rng)
    hidden, steps, batch = 32, 500, 64

    def features(x: np.ndarray, p: np.ndarray, kind: str) -> torch.Tensor:
        extra = [np.sin(p)[:, None], np.cos(p)[:, None]] if kind == "sincos" else [p[:, None]]
        return torch.from_numpy(np.concatenate([x, *extra], axis=1).astype(np.float32))

    losses = {}
    for kind in ("pfnn", "sincos", "raw"):
        model: nn.Module
        if kind == "pfnn":
            model = PFNN(3, 2, hidden, keep_prob=1.0, generator=torch.Generator().manual_seed(0))
        else:
            torch.manual_seed(0)  # test code only: the MLP's default init
            n_in = 3 + (2 if kind == "sincos" else 1)
            model = nn.Sequential(
                nn.Linear(n_in, hidden), nn.ELU(), nn.Linear(hidden, hidden), nn.ELU(),
                nn.Linear(hidden, 2),
            )  # fmt: skip

        def f(
            x: np.ndarray, p: np.ndarray, model: nn.Module = model, kind: str = kind
        ) -> torch.Tensor:
            if kind == "pfnn":
                return model(torch.from_numpy(x), torch.from_numpy(p))
            return model(features(x, p, kind))

        opt = torch.optim.Adam(model.parameters(), lr=3e-3)
        g = torch.Generator().manual_seed(1)
        for _ in range(steps):
            idx = torch.randint(0, len(x), (batch,), generator=g).numpy()
            loss = torch.mean((f(x[idx], p[idx]) - torch.from_numpy(y[idx])) ** 2)
            opt.zero_grad()
            loss.backward()
            opt.step()
        with torch.no_grad():
            losses[kind] = float(torch.mean((f(xv, pv) - torch.from_numpy(yv)) ** 2))
    assert losses["pfnn"] < 0.02 * float(np.var(yv)), losses
    assert losses["pfnn"] < 0.25 * losses["sincos"], losses
    assert losses["pfnn"] < 0.05 * losses["raw"], losses
