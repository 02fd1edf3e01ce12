"""PFNN models shipped with robopfnn (package data), one ``<robot>_default.npz`` per robot."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from robopfnn.errors import ConfigError


def default_model_path(robot: str) -> Path:
    """Path of the shipped default model of ``robot``; ConfigError if none is shipped."""
    path = Path(str(resources.files(__name__).joinpath(f"{robot}_default.npz")))
    if not path.is_file():
        raise ConfigError(
            f"no default PFNN model is shipped for robot {robot!r} (looked for {path})"
        )
    return path


def shipped_robots() -> tuple[str, ...]:
    """The robots a default model is shipped for."""
    folder = Path(str(resources.files(__name__)))
    return tuple(sorted(p.name[: -len("_default.npz")] for p in folder.glob("*_default.npz")))
