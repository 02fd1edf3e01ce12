"""PFNN training data on disk: ``(X, Y, P)`` with their named layouts, in one ``.npz``.

Both producers (mocap features, ``robopfnn dataset``; simulated demonstrations,
``robopfnn datagen``) write this format and ``robopfnn train`` reads it. The file is a
:mod:`robopfnn.archive` (compressed ``numpy.savez``, loaded with ``allow_pickle=False``):
arrays ``X`` ``(N, nx)``, ``Y`` ``(N, ny)``, ``P`` ``(N,)`` (phase in [rad]) and optionally
``episode`` ``(N,)`` (which clip or episode a row came from, so validation can split by
episode), plus a JSON header holding the format version, both layouts and free metadata
(robot, joint names, control period, sources).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from robopfnn import archive
from robopfnn.errors import ConfigError, FileFormatError
from robopfnn.layout import Layout

FORMAT = "robopfnn-dataset"
FORMAT_VERSION = 1
_ARCHIVE = archive.ArchiveFormat(FORMAT, FORMAT_VERSION, "dataset", required=("X", "Y", "P"))


@dataclass(frozen=True)
class Dataset:
    """PFNN training rows.

    Attributes:
        X: Inputs, ``(N, nx)`` float32, columns as ``input_layout``.
        Y: Outputs, ``(N, ny)`` float32, columns as ``output_layout``.
        P: Phase of each row in [rad], ``(N,)`` float32 (any real value; wrapped by the PFNN).
        input_layout: Named groups of the columns of ``X``.
        output_layout: Named groups of the columns of ``Y``.
        meta: JSON-able metadata, e.g. ``robot``, ``joint_names``, ``control_period_s``.
        episode: Source clip/episode index of each row, ``(N,)`` int64, or ``None``.
    """

    X: np.ndarray
    Y: np.ndarray
    P: np.ndarray
    input_layout: Layout
    output_layout: Layout
    meta: dict[str, Any] = field(default_factory=dict)
    episode: np.ndarray | None = None

    def __post_init__(self) -> None:
        n = len(self.X)
        if self.X.ndim != 2 or self.Y.ndim != 2 or self.P.ndim != 1:
            raise FileFormatError(
                f"dataset arrays must be X (N, nx), Y (N, ny), P (N,); got shapes "
                f"{self.X.shape}, {self.Y.shape}, {self.P.shape}"
            )
        if len(self.Y) != n or len(self.P) != n:
            raise FileFormatError(
                f"dataset row counts differ: X {n}, Y {len(self.Y)}, P {len(self.P)}"
            )
        if self.episode is not None and self.episode.shape != (n,):
            raise FileFormatError(f"episode has shape {self.episode.shape}, expected ({n},)")
        if self.X.shape[1] != self.input_layout.size:
            raise FileFormatError(
                f"X has {self.X.shape[1]} columns but the input layout covers "
                f"{self.input_layout.size}"
            )
        if self.Y.shape[1] != self.output_layout.size:
            raise FileFormatError(
                f"Y has {self.Y.shape[1]} columns but the output layout covers "
                f"{self.output_layout.size}"
            )
        for name, arr in (("X", self.X), ("Y", self.Y), ("P", self.P)):
            if not np.all(np.isfinite(arr)):
                raise FileFormatError(f"dataset array {name} holds NaN or inf")

    @property
    def n(self) -> int:
        """Number of rows."""
        return len(self.X)

    def every(self, k: int) -> Dataset:
        """Every ``k``-th row (``k >= 1``), layouts, meta and episode ids kept: demonstrations
        at a fast control rate hold neighbours that are nearly equal."""
        if k < 1:
            raise ConfigError(f"row stride must be >= 1, got {k}")
        if k == 1:
            return self
        meta = {**self.meta, "row_stride": int(self.meta.get("row_stride", 1)) * k}
        return Dataset(
            self.X[::k],
            self.Y[::k],
            self.P[::k],
            self.input_layout,
            self.output_layout,
            meta,
            None if self.episode is None else self.episode[::k],
        )

    def content_hash(self) -> str:
        """SHA-256 over arrays and layouts: identifies the data a model was trained on."""
        h = hashlib.sha256()
        for arr in (self.X, self.Y, self.P):
            h.update(np.ascontiguousarray(arr, dtype=np.float32).tobytes())
        h.update(json.dumps([self.input_layout.to_json(), self.output_layout.to_json()]).encode())
        return h.hexdigest()

    def save(self, path: str | Path) -> Path:
        """Write to ``path`` (``.npz`` appended if missing); returns the path written."""
        header = {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "input_layout": self.input_layout.to_json(),
            "output_layout": self.output_layout.to_json(),
            "meta": self.meta,
        }
        arrays: dict[str, np.ndarray] = {
            "X": self.X.astype(np.float32),
            "Y": self.Y.astype(np.float32),
            "P": self.P.astype(np.float32),
        }
        if self.episode is not None:
            arrays["episode"] = self.episode.astype(np.int64)
        return archive.write(archive.npz_path(path), header, arrays)

    @classmethod
    def load(cls, path: str | Path) -> Dataset:
        """Read a dataset file; raises :class:`FileFormatError` saying what is wrong."""
        path = Path(path)
        header, arrays = archive.read(path, _ARCHIVE)
        x, y, p = (archive.typed(path, arrays, name, "f") for name in ("X", "Y", "P"))
        episode = archive.typed(path, arrays, "episode", "i") if "episode" in arrays else None
        with archive.fields(path, "dataset"):
            return cls(
                X=x.astype(np.float32),
                Y=y.astype(np.float32),
                P=p.astype(np.float32),
                input_layout=Layout.from_json(header["input_layout"]),
                output_layout=Layout.from_json(header["output_layout"]),
                meta=dict(header.get("meta", {})),
                episode=None if episode is None else episode.astype(np.int64),
            )
