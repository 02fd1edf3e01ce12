"""The self-describing PFNN model file (``.npz``, no pickle).

A model file is an uncompressed :mod:`robopfnn.archive` (``numpy.savez``, read with
``allow_pickle=False``):

* ``header``: a JSON string with ``format`` (``"robopfnn-pfnn"``), ``format_version``,
  ``sizes`` (``nx``, ``ny``, ``hidden``, ``control_points``), ``input_layout`` and
  ``output_layout`` (named feature groups), ``robot``, ``joint_names`` (actuator order),
  ``control_period_s``, ``train_config`` (the resolved training config), ``data_hash``
  (SHA-256 of the training data) and ``sha256`` of every array below;
* ``W0 W1 W2`` float32 ``(4, out, in)`` control-point weights, ``b0 b1 b2`` ``(4, out)``;
* ``Xmean Xstd`` ``(nx,)`` and ``Ymean Ystd`` ``(ny,)`` float32 normalisation.

:func:`load_model` checks every field and names the one that is wrong; a truncated or
corrupted file raises :class:`~robopfnn.errors.FileFormatError`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from robopfnn import archive
from robopfnn.errors import FileFormatError, ModelMismatchError
from robopfnn.layout import Layout
from robopfnn.pfnn.phase import N_CONTROL

FORMAT = "robopfnn-pfnn"
FORMAT_VERSION = 1
ARRAY_NAMES = ("W0", "b0", "W1", "b1", "W2", "b2", "Xmean", "Xstd", "Ymean", "Ystd")
_ARCHIVE = archive.ArchiveFormat(
    FORMAT, FORMAT_VERSION, "model", required=ARRAY_NAMES, damaged="unreadable or corrupted"
)


@dataclass(frozen=True)
class PFNNModel:
    """A trained PFNN with everything needed to run it.

    Attributes:
        weights: Control-point weights ``(W0, W1, W2)``, each ``(4, out, in)`` float32.
        biases: Control-point biases ``(b0, b1, b2)``, each ``(4, out)`` float32.
        Xmean, Xstd: Input normalisation ``(nx,)``.
        Ymean, Ystd: Output normalisation ``(ny,)``.
        input_layout, output_layout: Named column groups of the raw input and output.
        robot: Robot name the model drives, e.g. ``"arm"``.
        joint_names: Joint names in actuator order.
        control_period_s: Control period [s] (one network step per period).
        train_config: Resolved training configuration (JSON-able).
        data_hash: SHA-256 of the training data (``Dataset.content_hash``).
    """

    weights: tuple[np.ndarray, np.ndarray, np.ndarray]
    biases: tuple[np.ndarray, np.ndarray, np.ndarray]
    Xmean: np.ndarray
    Xstd: np.ndarray
    Ymean: np.ndarray
    Ystd: np.ndarray
    input_layout: Layout
    output_layout: Layout
    robot: str
    joint_names: tuple[str, ...]
    control_period_s: float
    train_config: dict[str, Any] = field(default_factory=dict)
    data_hash: str = ""

    def __post_init__(self) -> None:
        _check_structure(self)

    @property
    def nx(self) -> int:
        """Input size."""
        return int(self.weights[0].shape[2])

    @property
    def ny(self) -> int:
        """Output size."""
        return int(self.weights[2].shape[1])

    @property
    def hidden(self) -> int:
        """Hidden width."""
        return int(self.weights[0].shape[1])

    @property
    def n_parameters(self) -> int:
        """Number of trained scalars (all control points)."""
        return sum(int(a.size) for a in (*self.weights, *self.biases))

    def arrays(self) -> dict[str, np.ndarray]:
        """All arrays by their file name (``W0`` ... ``Ystd``)."""
        w, b = self.weights, self.biases
        return {
            "W0": w[0], "b0": b[0], "W1": w[1], "b1": b[1], "W2": w[2], "b2": b[2],
            "Xmean": self.Xmean, "Xstd": self.Xstd, "Ymean": self.Ymean, "Ystd": self.Ystd,
        }  # fmt: skip


def _array_shapes(nx: int, hidden: int, ny: int) -> dict[str, tuple[int, ...]]:
    """The shape of every array of a model with these sizes, by file name."""
    return {
        "W0": (N_CONTROL, hidden, nx), "b0": (N_CONTROL, hidden),
        "W1": (N_CONTROL, hidden, hidden), "b1": (N_CONTROL, hidden),
        "W2": (N_CONTROL, ny, hidden), "b2": (N_CONTROL, ny),
        "Xmean": (nx,), "Xstd": (nx,), "Ymean": (ny,), "Ystd": (ny,),
    }  # fmt: skip


def _check_structure(m: PFNNModel) -> None:
    """Shapes, dtypes and values consistent with each other; raises naming the field."""
    arrays = m.arrays()
    for name, arr in arrays.items():
        if not isinstance(arr, np.ndarray) or arr.dtype != np.float32:
            raise FileFormatError(f"model array {name} must be a float32 numpy array")
        if not np.all(np.isfinite(arr)):
            raise FileFormatError(f"model array {name} holds NaN or inf")
    w0 = arrays["W0"]
    if w0.ndim != 3:
        raise FileFormatError(f"model array W0 has shape {w0.shape}, expected (4, hidden, nx)")
    hidden, nx = w0.shape[1], w0.shape[2]
    ny = arrays["b2"].shape[0] if arrays["b2"].ndim == 1 else arrays["b2"].shape[-1]
    for name, shape in _array_shapes(nx, hidden, ny).items():
        if arrays[name].shape != shape:
            raise FileFormatError(
                f"model array {name} has shape {arrays[name].shape}, expected {shape} "
                f"(nx={nx}, hidden={hidden}, ny={ny}, {N_CONTROL} control points)"
            )
    for name in ("Xstd", "Ystd"):
        if not np.all(arrays[name] > 0):
            raise FileFormatError(f"model array {name} must be > 0 everywhere")
    if m.input_layout.size != nx:
        raise FileFormatError(f"input_layout covers {m.input_layout.size} columns, but nx is {nx}")
    if m.output_layout.size != ny:
        raise FileFormatError(
            f"output_layout covers {m.output_layout.size} columns, but ny is {ny}"
        )
    if not isinstance(m.robot, str) or not m.robot:
        raise FileFormatError("robot must be a non-empty string")
    if not all(isinstance(j, str) and j for j in m.joint_names):
        raise FileFormatError("joint_names must be non-empty strings")
    if len(set(m.joint_names)) != len(m.joint_names):
        raise FileFormatError(f"joint_names repeat a name: {list(m.joint_names)}")
    if not (np.isfinite(m.control_period_s) and m.control_period_s > 0):
        raise FileFormatError(f"control_period_s must be > 0, got {m.control_period_s}")


def model_header(model: PFNNModel) -> dict[str, Any]:
    """The JSON header written into the file."""
    return {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "sizes": {
            "nx": model.nx,
            "ny": model.ny,
            "hidden": model.hidden,
            "control_points": N_CONTROL,
        },
        "input_layout": model.input_layout.to_json(),
        "output_layout": model.output_layout.to_json(),
        "robot": model.robot,
        "joint_names": list(model.joint_names),
        "control_period_s": float(model.control_period_s),
        "train_config": model.train_config,
        "data_hash": model.data_hash,
        "sha256": archive.checksums(model.arrays()),
    }


def save_model(model: PFNNModel, path: str | Path) -> Path:
    """Write ``model`` to ``path`` atomically (a temporary file renamed into place).

    Returns:
        The path written (exactly ``path``; no suffix is added).
    """
    return archive.write(path, model_header(model), model.arrays(), compress=False, sort_keys=True)


def read_header(path: str | Path) -> dict[str, Any]:
    """Only the JSON header of a model file (cheap; used by ``robopfnn inspect``)."""
    header, _ = archive.read(path, _ARCHIVE, arrays=False)
    return header


def _field(header: dict[str, Any], name: str, path: Path) -> Any:
    if name not in header:
        raise FileFormatError(f"{path}: model header lacks field {name!r}")
    return header[name]


def load_model(
    path: str | Path,
    *,
    robot: str | None = None,
    joint_names: Sequence[str] | None = None,
    input_layout: Layout | None = None,
    output_layout: Layout | None = None,
) -> PFNNModel:
    """Read and check a model file.

    Args:
        path: The ``.npz`` model file.
        robot: If given, the robot the model must be for.
        joint_names: If given, the robot's joint names in actuator order; the model's must be
            identical (same names, same order).
        input_layout, output_layout: If given, the feature layouts the caller builds; the
            model's must be identical.

    Raises:
        FileFormatError: The file is missing, truncated, corrupted, of another format version,
            or internally inconsistent (the message names the field).
        ModelMismatchError: The model is for another robot, joint order or feature layout.
    """
    path = Path(path)
    header, data = archive.read(path, _ARCHIVE)
    _check_arrays(path, header, data)
    model = _from_archive(path, header, data)
    check_compatible(
        model,
        robot=robot,
        joint_names=joint_names,
        input_layout=input_layout,
        output_layout=output_layout,
        source=str(path),
    )
    return model


def _check_arrays(path: Path, header: dict[str, Any], data: dict[str, np.ndarray]) -> None:
    """Every array has the shape the header's sizes give, float32, and its checksum."""
    sizes = _field(header, "sizes", path)
    for key in ("nx", "ny", "hidden", "control_points"):
        if not isinstance(sizes, dict) or not isinstance(sizes.get(key), int):
            raise FileFormatError(f"{path}: model header sizes.{key} missing or not an integer")
    if sizes["control_points"] != N_CONTROL:
        raise FileFormatError(
            f"{path}: sizes.control_points is {sizes['control_points']}, this robopfnn "
            f"supports {N_CONTROL}"
        )
    nx, ny, hidden = sizes["nx"], sizes["ny"], sizes["hidden"]
    sums = _field(header, "sha256", path)
    for name, shape in _array_shapes(nx, hidden, ny).items():
        arr = data[name]
        if arr.shape != shape:
            raise FileFormatError(
                f"{path}: array {name} has shape {arr.shape}, but the header sizes "
                f"(nx={nx}, ny={ny}, hidden={hidden}) say {shape}"
            )
        if arr.dtype != np.float32:
            raise FileFormatError(f"{path}: array {name} is {arr.dtype}, expected float32")
        archive.verify_checksums(path, sums, {name: arr})


def _from_archive(path: Path, header: dict[str, Any], data: dict[str, np.ndarray]) -> PFNNModel:
    """The model of checked arrays and a header whose fields may still be malformed."""
    with archive.fields(path, "model"):
        return PFNNModel(
            weights=(data["W0"], data["W1"], data["W2"]),
            biases=(data["b0"], data["b1"], data["b2"]),
            Xmean=data["Xmean"], Xstd=data["Xstd"], Ymean=data["Ymean"], Ystd=data["Ystd"],
            input_layout=Layout.from_json(_field(header, "input_layout", path)),
            output_layout=Layout.from_json(_field(header, "output_layout", path)),
            robot=_field(header, "robot", path),
            joint_names=tuple(_field(header, "joint_names", path)),
            control_period_s=float(_field(header, "control_period_s", path)),
            train_config=dict(header.get("train_config") or {}),
            data_hash=str(header.get("data_hash", "")),
        )  # fmt: skip


def check_compatible(
    model: PFNNModel,
    *,
    robot: str | None = None,
    joint_names: Sequence[str] | None = None,
    input_layout: Layout | None = None,
    output_layout: Layout | None = None,
    source: str = "model",
) -> None:
    """Raise :class:`ModelMismatchError` if ``model`` does not fit the given robot/layouts."""
    if robot is not None and model.robot != robot:
        hint = ""
        if model.robot.startswith("mocap-"):  # a character trained on mocap
            hint = " (a mocap character: run it with play --character human|dog --model MODEL)"
        raise ModelMismatchError(
            f"{source}: model is for robot {model.robot!r}, not {robot!r}{hint}"
        )
    if joint_names is not None:
        want = tuple(joint_names)
        if model.joint_names != want:
            if sorted(model.joint_names) == sorted(want):
                i = next(
                    i
                    for i, (a, b) in enumerate(zip(model.joint_names, want, strict=True))
                    if a != b
                )
                raise ModelMismatchError(
                    f"{source}: joint order differs from the robot's at position {i}: model has "
                    f"{model.joint_names[i]!r}, robot has {want[i]!r} (model order "
                    f"{list(model.joint_names)}, robot order {list(want)})"
                )
            raise ModelMismatchError(
                f"{source}: joint names differ: model has {list(model.joint_names)}, robot has "
                f"{list(want)}"
            )
    for side, have, want_layout in (
        ("input", model.input_layout, input_layout),
        ("output", model.output_layout, output_layout),
    ):
        if want_layout is not None and _groups(have) != _groups(want_layout):
            raise ModelMismatchError(
                f"{source}: {side} layout differs: model has "
                f"{_groups(have)}, expected {_groups(want_layout)}"
            )


def _groups(layout: Layout) -> list[tuple[str, int]]:
    return [(g.name, g.size) for g in layout]
