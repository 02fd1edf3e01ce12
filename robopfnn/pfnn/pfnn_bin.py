"""Export to and import from the original PFNN demo's weight files ("pfnn-bin").

The demo (Holden et al. 2017, ``demo/network/pfnn/``) reads raw little-endian float32 arrays,
row-major, without any header:

* ``W0_000.bin ... W0_049.bin``: ``(hidden, nx)``, one per phase sample ``p_i = 2*pi*i/50``
  (for the 342-512-512-311 network 512 * 342 * 4 = 700,416 bytes each); likewise
  ``W1_iii.bin`` ``(hidden, hidden)``, ``W2_iii.bin`` ``(ny, hidden)``, ``b0_iii.bin``
  ``(hidden,)``, ``b1_iii.bin`` ``(hidden,)``, ``b2_iii.bin`` ``(ny,)``;
* ``Xmean.bin Xstd.bin`` ``(nx,)`` and ``Ymean.bin Ystd.bin`` ``(ny,)``.

Sizes are inferred from the byte counts (``b0`` gives ``hidden``, ``b2`` gives ``ny``,
``Xmean`` gives ``nx``) and every file is checked against them. The phase-sampled network
imports as a :class:`SampledPFNN`, which :class:`robopfnn.pfnn.runtime.PFNNRuntime` runs in
constant mode; :meth:`SampledPFNN.to_model` recovers the 4 control points by least squares
(exact for files exported from a 4-control-point PFNN) for cubic mode.

Beside the demo's files, export writes ``robopfnn.json`` (layouts, joint names, robot, control
period, data hash) so a round trip keeps the metadata; the demo ignores it.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from robopfnn.errors import FileFormatError
from robopfnn.geometry import TWO_PI
from robopfnn.layout import Layout
from robopfnn.pfnn.modelfile import PFNNModel
from robopfnn.pfnn.phase import phase_coefficients, phase_samples

N_SAMPLES = 50
"""Phase samples in a pfnn-bin directory (the demo's constant mode)."""

SIDECAR = "robopfnn.json"
_LE_F32 = np.dtype("<f4")


@dataclass(frozen=True)
class SampledPFNN:
    """A PFNN given by its weights at ``n_samples`` phases ``p_i = 2*pi*i/n_samples``.

    Attributes:
        weights: ``(W0, W1, W2)``, each ``(n_samples, out, in)`` float32.
        biases: ``(b0, b1, b2)``, each ``(n_samples, out)`` float32.
        Xmean, Xstd, Ymean, Ystd: Normalisation, ``(nx,)`` / ``(ny,)`` float32.
        meta: Metadata from the ``robopfnn.json`` sidecar, empty for the demo's own files.
    """

    weights: tuple[np.ndarray, np.ndarray, np.ndarray]
    biases: tuple[np.ndarray, np.ndarray, np.ndarray]
    Xmean: np.ndarray
    Xstd: np.ndarray
    Ymean: np.ndarray
    Ystd: np.ndarray
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def n_samples(self) -> int:
        return int(self.weights[0].shape[0])

    def to_model(
        self,
        *,
        input_layout: Layout | None = None,
        output_layout: Layout | None = None,
        robot: str | None = None,
        joint_names: tuple[str, ...] | None = None,
        control_period_s: float | None = None,
    ) -> tuple[PFNNModel, float]:
        """Fit 4 Catmull-Rom control points to the samples (least squares).

        Missing metadata comes from the sidecar, else from the arguments, else defaults
        (one group ``"x"``/``"y"``, robot ``"unknown"``, no joints, 1/60 s).

        Returns:
            ``(model, max_residual)``: the model and the largest absolute difference between
            the samples and the fitted phase function at the sample phases.
        """
        coeffs = phase_coefficients(TWO_PI * np.arange(self.n_samples) / self.n_samples)  # (n, 4)
        pinv = np.linalg.pinv(coeffs)  # (4, n)
        residual = 0.0
        fitted: list[np.ndarray] = []
        for arr in (*self.weights, *self.biases):
            flat = arr.reshape(self.n_samples, -1).astype(np.float64)
            cp = pinv @ flat
            residual = max(residual, float(np.max(np.abs(coeffs @ cp - flat))))
            fitted.append(cp.reshape((4, *arr.shape[1:])).astype(np.float32))
        meta = self.meta
        nx, ny = self.Xmean.shape[0], self.Ymean.shape[0]
        in_lay = input_layout or (
            Layout.from_json(meta["input_layout"])
            if "input_layout" in meta
            else Layout.of(("x", nx))
        )
        out_lay = output_layout or (
            Layout.from_json(meta["output_layout"])
            if "output_layout" in meta
            else Layout.of(("y", ny))
        )
        model = PFNNModel(
            weights=(fitted[0], fitted[1], fitted[2]),
            biases=(fitted[3], fitted[4], fitted[5]),
            Xmean=self.Xmean, Xstd=self.Xstd, Ymean=self.Ymean, Ystd=self.Ystd,
            input_layout=in_lay,
            output_layout=out_lay,
            robot=robot or str(meta.get("robot", "unknown")),
            joint_names=joint_names or tuple(meta.get("joint_names", ())),
            control_period_s=control_period_s or float(meta.get("control_period_s", 1 / 60)),
            train_config=dict(meta.get("train_config", {})),
            data_hash=str(meta.get("data_hash", "")),
        )  # fmt: skip
        return model, residual


def sample_model(model: PFNNModel, n: int = N_SAMPLES) -> SampledPFNN:
    """The phase-sampled form of ``model`` at ``p_i = 2*pi*i/n``."""
    return SampledPFNN(
        weights=tuple(phase_samples(w, n) for w in model.weights),  # type: ignore[arg-type]
        biases=tuple(phase_samples(b, n) for b in model.biases),  # type: ignore[arg-type]
        Xmean=model.Xmean, Xstd=model.Xstd, Ymean=model.Ymean, Ystd=model.Ystd,
        meta={
            "input_layout": model.input_layout.to_json(),
            "output_layout": model.output_layout.to_json(),
            "robot": model.robot,
            "joint_names": list(model.joint_names),
            "control_period_s": model.control_period_s,
            "train_config": model.train_config,
            "data_hash": model.data_hash,
        },
    )  # fmt: skip


def _write(path: Path, arr: np.ndarray) -> None:
    path.write_bytes(np.ascontiguousarray(arr, dtype=_LE_F32).tobytes())


def export_pfnn_bin(model: PFNNModel, directory: str | Path) -> list[Path]:
    """Write ``model`` in the demo layout into ``directory`` (created if needed).

    Returns:
        The files written (``6 * 50 + 4`` arrays and the sidecar).
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    sampled = sample_model(model, N_SAMPLES)
    written: list[Path] = []
    for layer in range(3):
        for i in range(N_SAMPLES):
            for kind, arrs in (("W", sampled.weights), ("b", sampled.biases)):
                p = directory / f"{kind}{layer}_{i:03d}.bin"
                _write(p, arrs[layer][i])
                written.append(p)
    for name in ("Xmean", "Xstd", "Ymean", "Ystd"):
        p = directory / f"{name}.bin"
        _write(p, getattr(model, name))
        written.append(p)
    side = directory / SIDECAR
    side.write_text(json.dumps(sampled.meta, indent=1, sort_keys=True))
    written.append(side)
    return written


def _read(path: Path, n: int | None) -> np.ndarray:
    if not path.is_file():
        raise FileFormatError(f"{path}: missing pfnn-bin file")
    raw = path.read_bytes()
    if len(raw) == 0 or len(raw) % 4:
        raise FileFormatError(f"{path}: {len(raw)} bytes is not a whole number of float32 values")
    arr = np.frombuffer(raw, dtype=_LE_F32).astype(np.float32)
    if n is not None and arr.size != n:
        raise FileFormatError(
            f"{path}: {len(raw)} bytes = {arr.size} float32 values, expected {n} ({4 * n} bytes)"
        )
    if not np.all(np.isfinite(arr)):
        raise FileFormatError(f"{path}: holds NaN or inf")
    return arr


def import_pfnn_bin(directory: str | Path) -> SampledPFNN:
    """Read a pfnn-bin directory (the demo's or one :func:`export_pfnn_bin` wrote).

    Raises:
        FileFormatError: A file is missing, or its byte count does not fit the sizes implied by
            the others (the message names the file and the expected size).
    """
    directory = Path(directory)
    if not directory.is_dir():
        raise FileFormatError(f"{directory}: no such pfnn-bin directory")
    xmean = _read(directory / "Xmean.bin", None)
    nx = xmean.size
    ymean = _read(directory / "Ymean.bin", None)
    ny = ymean.size
    hidden = _read(directory / "b0_000.bin", None).size
    shapes = {
        "W0": (hidden, nx), "b0": (hidden,), "W1": (hidden, hidden), "b1": (hidden,),
        "W2": (ny, hidden), "b2": (ny,),
    }  # fmt: skip
    loaded: dict[str, np.ndarray] = {}
    for name, shape in shapes.items():
        n = int(np.prod(shape))
        loaded[name] = np.stack(
            [_read(directory / f"{name}_{i:03d}.bin", n).reshape(shape) for i in range(N_SAMPLES)]
        )
    xstd = _read(directory / "Xstd.bin", nx)
    ystd = _read(directory / "Ystd.bin", ny)
    for name, std in (("Xstd", xstd), ("Ystd", ystd)):
        if not np.all(std > 0):
            raise FileFormatError(f"{directory / (name + '.bin')}: std must be > 0 everywhere")
    meta: dict[str, Any] = {}
    side = directory / SIDECAR
    if side.is_file():
        try:
            meta = json.loads(side.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise FileFormatError(f"{side}: not valid JSON ({exc})") from exc
        if not isinstance(meta, dict):
            raise FileFormatError(f"{side}: expected a JSON object")
    return SampledPFNN(
        weights=(loaded["W0"], loaded["W1"], loaded["W2"]),
        biases=(loaded["b0"], loaded["b1"], loaded["b2"]),
        Xmean=xmean, Xstd=xstd, Ymean=ymean, Ystd=ystd,
        meta=meta,
    )  # fmt: skip
