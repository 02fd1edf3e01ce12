"""The PFNN in torch: three phase-functioned layers with ELU and dropout (training only).

``Phi(x; p) = W2(p) ELU(W1(p) ELU(W0(p) x + b0(p)) + b1(p)) + b2(p)`` where every ``W_l(p)``,
``b_l(p)`` is the cyclic Catmull-Rom function of :mod:`robopfnn.pfnn.phase` over 4 control points.
As in the original, dropout (keep probability 0.7) acts on the input of every layer.

Two forward paths compute the same function:

* :meth:`PFNN.forward` (**output blending**, the fast path): each layer runs its 4
  control-point weight matrices on the whole batch as one batched GEMM ``(4, B, out)`` and
  blends the 4 outputs with the per-sample phase coefficients. Cost: 4 fixed-weight GEMMs.
* :meth:`PFNN.forward_weight_blend` (**weight blending**, the reference): blends a full weight
  matrix per sample, ``(B, out, in)``, then multiplies. This is what the original demo does for
  one character and what public PyTorch ports do for batches; it is B times the memory traffic.

Parameters are stored as the control points: ``weight (4, out, in)``, ``bias (4, out)``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import cast

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from robopfnn.geometry import TWO_PI
from robopfnn.pfnn.phase import N_CONTROL


def phase_coefficients_torch(phase: torch.Tensor, dtype: torch.dtype) -> torch.Tensor:
    """Torch twin of :func:`robopfnn.pfnn.phase.phase_coefficients`.

    Args:
        phase: ``(B,)`` phase [rad]; computed in float64 so phases near ``2*pi`` keep their
            segment.
        dtype: dtype of the result.

    Returns:
        ``(B, 4)`` coefficients, indexed by absolute control point.
    """
    scaled = phase.to(torch.float64) * (N_CONTROL / TWO_PI)
    base = torch.floor(scaled)
    w = scaled - base
    k1 = torch.remainder(base, N_CONTROL).to(torch.int64)
    w2 = w * w
    w3 = w2 * w
    basis = torch.stack(
        [
            -0.5 * w + w2 - 0.5 * w3,
            1.0 - 2.5 * w2 + 1.5 * w3,
            0.5 * w + 2.0 * w2 - 1.5 * w3,
            -0.5 * w2 + 0.5 * w3,
        ],
        dim=-1,
    )
    offsets = torch.arange(-1, N_CONTROL - 1, device=phase.device)
    idx = torch.remainder(k1[:, None] + offsets, N_CONTROL)
    out = torch.empty_like(basis).scatter_(1, idx, basis)
    return out.to(dtype)


class PhaseFunctionedLinear(nn.Module):
    """A linear layer whose weights are a Catmull-Rom function of the phase.

    Attributes:
        weight: ``(4, out, in)`` control-point weights.
        bias: ``(4, out)`` control-point biases.
    """

    def __init__(
        self,
        in_features: int,
        out_features: int,
        *,
        generator: torch.Generator | None = None,
        dtype: torch.dtype = torch.float32,
    ) -> None:
        super().__init__()
        self.in_features = in_features
        self.out_features = out_features
        self.weight = nn.Parameter(torch.empty(N_CONTROL, out_features, in_features, dtype=dtype))
        self.bias = nn.Parameter(torch.zeros(N_CONTROL, out_features, dtype=dtype))
        # The original's initialisation (Holden et al.'s PhaseFunctionedNetwork).
        bound = math.sqrt(6.0 / (in_features * out_features))
        with torch.no_grad():
            self.weight.uniform_(-bound, bound, generator=generator)

    def forward(self, x: torch.Tensor, coeffs: torch.Tensor) -> torch.Tensor:
        """Output blending. ``x (B, in)``, ``coeffs (B, 4)`` -> ``(B, out)``."""
        y = torch.matmul(x, self.weight.transpose(1, 2))  # (4, B, out): 4 GEMMs in one bmm
        return torch.einsum("kbo,bk->bo", y, coeffs) + coeffs @ self.bias

    def forward_weight_blend(self, x: torch.Tensor, coeffs: torch.Tensor) -> torch.Tensor:
        """Per-sample weight blending (reference). Same shapes as :meth:`forward`."""
        w = torch.einsum("bk,koi->boi", coeffs, self.weight)  # (B, out, in)
        return torch.bmm(w, x[:, :, None])[:, :, 0] + coeffs @ self.bias

    def extra_repr(self) -> str:
        return f"in={self.in_features}, out={self.out_features}, control_points={N_CONTROL}"


class PFNN(nn.Module):
    """The phase-functioned network ``nx -> hidden -> hidden -> ny``.

    Args:
        nx: Input size.
        ny: Output size.
        hidden: Hidden width (512 in the original).
        keep_prob: Dropout keep probability on each layer's input (0.7 in the original).
        generator: Source of the initial weights.
        dtype: Parameter dtype.
    """

    def __init__(
        self,
        nx: int,
        ny: int,
        hidden: int = 512,
        *,
        keep_prob: float = 0.7,
        generator: torch.Generator | None = None,
        dtype: torch.dtype = torch.float32,
    ) -> None:
        super().__init__()
        if not 0.0 < keep_prob <= 1.0:
            raise ValueError(f"keep_prob must be in (0, 1], got {keep_prob}")
        self.nx, self.ny, self.hidden = nx, ny, hidden
        self.keep_prob = keep_prob
        self.layers = nn.ModuleList(
            [
                PhaseFunctionedLinear(nx, hidden, generator=generator, dtype=dtype),
                PhaseFunctionedLinear(hidden, hidden, generator=generator, dtype=dtype),
                PhaseFunctionedLinear(hidden, ny, generator=generator, dtype=dtype),
            ]
        )

    @property
    def pf_layers(self) -> tuple[PhaseFunctionedLinear, ...]:
        """The three phase-functioned layers, typed."""
        return tuple(cast(PhaseFunctionedLinear, m) for m in self.layers)

    @property
    def layer_widths(self) -> tuple[int, int, int]:
        """Input width of each layer: where dropout masks apply."""
        return (self.nx, self.hidden, self.hidden)

    def _drop(self, h: torch.Tensor, i: int, masks: Sequence[torch.Tensor] | None) -> torch.Tensor:
        if masks is not None:
            return h * masks[i]
        if self.training and self.keep_prob < 1.0:
            return F.dropout(h, p=1.0 - self.keep_prob, training=True)
        return h

    def _run(
        self,
        x: torch.Tensor,
        phase: torch.Tensor,
        masks: Sequence[torch.Tensor] | None,
        weight_blend: bool,
    ) -> torch.Tensor:
        coeffs = phase_coefficients_torch(phase, x.dtype)
        h = x
        for i, layer in enumerate(self.pf_layers):
            h = self._drop(h, i, masks)
            h = layer.forward_weight_blend(h, coeffs) if weight_blend else layer(h, coeffs)
            if i < len(self.layers) - 1:
                h = F.elu(h)
        return h

    def forward(
        self,
        x: torch.Tensor,
        phase: torch.Tensor,
        masks: Sequence[torch.Tensor] | None = None,
    ) -> torch.Tensor:
        """Fast output-blending forward.

        Args:
            x: ``(B, nx)`` normalised input.
            phase: ``(B,)`` phase [rad].
            masks: Optional dropout masks, one per layer input ``(B, width)``, already scaled
                by ``1/keep_prob`` (see :func:`draw_dropout_masks`); when given they replace
                torch's own dropout, so a run is reproducible and shardable across processes.

        Returns:
            ``(B, ny)`` normalised output.
        """
        return self._run(x, phase, masks, weight_blend=False)

    def forward_weight_blend(
        self,
        x: torch.Tensor,
        phase: torch.Tensor,
        masks: Sequence[torch.Tensor] | None = None,
    ) -> torch.Tensor:
        """Reference forward with per-sample weight blending; same signature as ``forward``."""
        return self._run(x, phase, masks, weight_blend=True)

    def l1_penalty(self) -> torch.Tensor:
        """``(mean|W0| + mean|W1| + mean|W2|) / 3`` over the control points (biases excluded).

        The original PFNN code divides the same sum by 6 (see
        :class:`robopfnn.pfnn.train_config.TrainConfig`, ``gamma``).
        """
        terms = [layer.weight.abs().mean() for layer in self.pf_layers]
        return torch.stack(terms).mean()

    def control_points(self) -> tuple[list[np.ndarray], list[np.ndarray]]:
        """Weights ``[(4, out, in)] * 3`` and biases ``[(4, out)] * 3`` as float32 numpy."""
        weights = [
            layer.weight.detach().to("cpu", torch.float32).numpy().copy()
            for layer in self.pf_layers
        ]
        biases = [
            layer.bias.detach().to("cpu", torch.float32).numpy().copy() for layer in self.pf_layers
        ]
        return weights, biases

    def load_control_points(
        self, weights: Sequence[np.ndarray], biases: Sequence[np.ndarray]
    ) -> None:
        """Set the parameters from numpy control points (inverse of :meth:`control_points`)."""
        with torch.no_grad():
            for layer, w, b in zip(self.pf_layers, weights, biases, strict=True):
                layer.weight.copy_(torch.as_tensor(np.asarray(w)))
                layer.bias.copy_(torch.as_tensor(np.asarray(b)))


def draw_dropout_masks(
    batch: int,
    widths: Sequence[int],
    keep_prob: float,
    generator: torch.Generator,
    device: torch.device,
    dtype: torch.dtype = torch.float32,
) -> list[torch.Tensor]:
    """Inverted-dropout masks ``(batch, width)`` with entries ``0`` or ``1/keep_prob``.

    Drawing the masks for a whole global batch from one generator (every process drawing the
    same) and slicing each process's rows is what makes a distributed run equal a 1-process run.
    """
    masks = []
    for width in widths:
        u = torch.rand(batch, width, generator=generator, device=device, dtype=dtype)
        masks.append((u < keep_prob).to(dtype) / keep_prob)
    return masks
