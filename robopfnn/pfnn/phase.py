"""The cyclic Catmull-Rom phase function of the PFNN (Holden, Komura & Saito 2017, eq. 2).

Every weight and bias of a PFNN is a function of the phase ``p`` [rad] over ``N_CONTROL = 4``
control points ``a_0..a_3`` spaced evenly around the cycle (control point ``k`` sits at
``p = 2*pi*k/4``)::

    w   = (4p / 2pi) mod 1
    k_n = floor(4p / 2pi) + n - 1  (mod 4),    n = 0..3
    Theta = a_k1 + w (a_k2/2 - a_k0/2)
                 + w^2 (a_k0 - 5/2 a_k1 + 2 a_k2 - a_k3/2)
                 + w^3 (3/2 a_k1 - 3/2 a_k2 + a_k3/2 - a_k0/2)

``Theta`` is linear in the control points, so it is a weighted sum
``Theta = sum_j c_j(p) a_j`` with four coefficients that sum to one
(:func:`phase_coefficients`). Training and the runtime both use that form: blending the four
layer outputs with ``c_j`` equals evaluating the layer with the blended weights.

Phases are any real numbers: they wrap at ``2*pi`` and negative phases are allowed. The
coefficients are computed in float64 whatever the input dtype, so ``p`` just below ``2*pi``
does not lose its segment to rounding.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from robopfnn.geometry import TWO_PI

N_CONTROL = 4
"""Number of control points of the phase function."""



def phase_segment(phase: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Segment index ``k1`` and position ``w`` in it.

    Args:
        phase: Phase [rad], any shape.

    Returns:
        ``(k1, w)``: ``k1`` int64 in ``0..3`` (the control point at the start of the
        segment), ``w`` float64 in ``[0, 1)``, both the shape of ``phase``.
    """
    scaled = np.asarray(phase, dtype=np.float64) * (N_CONTROL / TWO_PI)
    base = np.floor(scaled)
    w = scaled - base
    k1 = np.mod(base, N_CONTROL).astype(np.int64)
    return k1, w


def catmull_rom_basis(w: ArrayLike) -> np.ndarray:
    """The four Catmull-Rom coefficients of ``(a_k0, a_k1, a_k2, a_k3)`` at position ``w``.

    Args:
        w: Position inside the segment, any shape, usually in ``[0, 1)``.

    Returns:
        ``(*w.shape, 4)`` float64; rows sum to one.
    """
    w = np.asarray(w, dtype=np.float64)
    w2 = w * w
    w3 = w2 * w
    return np.stack(
        [
            -0.5 * w + w2 - 0.5 * w3,
            1.0 - 2.5 * w2 + 1.5 * w3,
            0.5 * w + 2.0 * w2 - 1.5 * w3,
            -0.5 * w2 + 0.5 * w3,
        ],
        axis=-1,
    )


def phase_coefficients(phase: ArrayLike) -> np.ndarray:
    """Coefficient of every control point at ``phase``: ``Theta(p) = sum_j c[..., j] a_j``.

    Args:
        phase: Phase [rad], any shape.

    Returns:
        ``(*phase.shape, 4)`` float64, indexed by absolute control point ``j = 0..3``.
    """
    k1, w = phase_segment(phase)
    basis = catmull_rom_basis(w)
    idx = np.mod(k1[..., None] + np.arange(-1, N_CONTROL - 1), N_CONTROL)
    out = np.empty_like(basis)
    np.put_along_axis(out, idx, basis, axis=-1)
    return out


def phase_coefficients_scalar(phase: float) -> tuple[float, float, float, float]:
    """:func:`phase_coefficients` for one phase, in plain Python floats (no numpy overhead)."""
    scaled = float(phase) * (N_CONTROL / TWO_PI)
    base = math.floor(scaled)
    w = scaled - base
    k1 = int(base) % N_CONTROL
    w2 = w * w
    w3 = w2 * w
    c = [0.0, 0.0, 0.0, 0.0]
    c[(k1 - 1) % N_CONTROL] = -0.5 * w + w2 - 0.5 * w3
    c[k1] = 1.0 - 2.5 * w2 + 1.5 * w3
    c[(k1 + 1) % N_CONTROL] = 0.5 * w + 2.0 * w2 - 1.5 * w3
    c[(k1 + 2) % N_CONTROL] = -0.5 * w2 + 0.5 * w3
    return c[0], c[1], c[2], c[3]


def phase_function(control_points: np.ndarray, phase: float) -> np.ndarray:
    """Evaluate ``Theta(p)`` for one phase.

    Args:
        control_points: ``(4, ...)`` control-point values, e.g. ``(4, out, in)`` weights.
        phase: Phase [rad].

    Returns:
        ``control_points.shape[1:]`` in float64 arithmetic, cast back to the input dtype.
    """
    cp = np.asarray(control_points)
    if cp.shape[:1] != (N_CONTROL,):
        raise ValueError(f"control points need leading axis {N_CONTROL}, got shape {cp.shape}")
    c = np.asarray(phase_coefficients_scalar(phase))
    return np.tensordot(c, cp.astype(np.float64), axes=1).astype(cp.dtype)


def phase_samples(control_points: np.ndarray, n: int) -> np.ndarray:
    """``Theta`` at the ``n`` phases ``p_i = 2*pi*i/n`` (the original demo's precomputation).

    Args:
        control_points: ``(4, ...)``.
        n: Number of samples (10 for linear mode, 50 for constant mode and pfnn-bin files).

    Returns:
        ``(n, *control_points.shape[1:])`` in the dtype of ``control_points``.
    """
    cp = np.asarray(control_points)
    coeffs = phase_coefficients(TWO_PI * np.arange(n) / n)  # (n, 4)
    return np.tensordot(coeffs, cp.astype(np.float64), axes=1).astype(cp.dtype)
