"""Paths a command reads and writes, checked before the command does any work.

A command declares each path argument with one of the argparse types here, so a bad path is
refused while parsing, with one line, and nothing is written:

- :func:`out_file`: a file to write (``-o``, ``--json``, ``--video``, ``--log``): refused when
  its extension is not one the command can write, when it is an existing folder, when it lies
  under a file, or when its folder cannot be written; ``beside`` names the files written next to
  it (``stand.png`` -> ``stand.json``), checked the same way.
- :func:`out_dir`: a folder to write into (``label -o``, ``export DIR``).
- :func:`in_file` / :func:`in_path`: a file (or a file or a folder) that must exist and be
  readable; what is inside is for the loader to judge.

Handlers check paths they derive (``train``'s run folder) with :func:`check_output_file` and
:func:`check_output_dir`, before the work starts. Writability is probed by creating and removing
a temporary file in the nearest existing folder, which also holds for root and for read-only
mounts, where permission bits say nothing.
"""

from __future__ import annotations

import argparse
import os
import tempfile
from collections.abc import Callable
from pathlib import Path

from robopfnn.errors import ConfigError

NAME_MAX = 255
"""Longest file name most file systems take [bytes]."""

VIDEO_SUFFIXES = (".mp4", ".gif", ".mkv", ".webm", ".mov", ".avi")
"""Video files imageio-ffmpeg (and imageio's GIF writer) can write."""


def _plain(text: str) -> Path:
    if not text:
        raise ConfigError("an empty path")
    if "\0" in text:
        raise ConfigError(f"{text!r}: a path cannot hold a NUL character")
    path = Path(text)
    long = [p for p in path.parts if len(os.fsencode(p)) > NAME_MAX]
    if long:
        raise ConfigError(f"{text}: the name {long[0][:40]}... is longer than {NAME_MAX} bytes")
    return path


def _existing_ancestor(path: Path) -> Path:
    """The nearest of ``path``'s folders that exists (``path`` itself excluded)."""
    parent = path.absolute().parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    return parent


def _check_folder_writable(path: Path, target: Path) -> None:
    """``target`` (a file or folder to create) can be made below its nearest existing folder."""
    anc = _existing_ancestor(target)
    if not anc.is_dir():
        raise ConfigError(f"{path}: {anc} is a file, not a folder")
    try:
        fd, probe = tempfile.mkstemp(prefix=".robopfnn-probe-", dir=anc)
    except OSError as exc:
        raise ConfigError(f"{path}: cannot write in {anc} ({exc.strerror or exc})") from None
    os.close(fd)
    os.unlink(probe)


def check_output_file(
    path: str | Path, suffixes: tuple[str, ...] = (), beside: tuple[str, ...] = ()
) -> Path:
    """``path`` if a file can be written there, else :class:`ConfigError` saying why.

    Args:
        path: The file to write.
        suffixes: Extensions allowed (lower case, with the dot); empty: any.
        beside: Extensions of the files written next to it (same stem), checked too.
    """
    p = _plain(str(path))
    if suffixes and p.suffix.lower() not in suffixes:
        want = suffixes[0] if len(suffixes) == 1 else "one of " + ", ".join(suffixes)
        raise ConfigError(f"{p}: the file name must end in {want}")
    for target in (p, *(p.with_suffix(s) for s in beside)):
        if target.is_dir():
            raise ConfigError(f"{target} is a folder; name a file to write")
        if target.exists() and not target.is_file():
            raise ConfigError(f"{target} exists and is not a regular file")
        if target.is_file():
            try:
                with open(target, "ab"):
                    pass
            except OSError as exc:
                raise ConfigError(f"{target}: cannot write ({exc.strerror or exc})") from None
    _check_folder_writable(p, p)
    return p


def check_output_dir(path: str | Path) -> Path:
    """``path`` if it is (or can be made) a writable folder, else :class:`ConfigError`."""
    p = _plain(str(path))
    if p.exists() and not p.is_dir():
        raise ConfigError(f"{p} is a file, not a folder")
    _check_folder_writable(p, p / "x" if p.is_dir() else p)
    return p


def check_input(path: str | Path, *, folder_ok: bool = False, file_ok: bool = True) -> Path:
    """``path`` if it exists and can be read (a file, or with ``folder_ok`` a folder)."""
    p = _plain(str(path))
    if not p.exists():
        raise ConfigError(f"{p}: no such {'file' if not folder_ok else 'file or folder'}")
    if p.is_dir():
        if not folder_ok:
            raise ConfigError(f"{p} is a folder, not a file")
    elif not file_ok:
        raise ConfigError(f"{p} is a file, not a folder")
    elif not p.is_file():
        raise ConfigError(f"{p} is not a regular file")
    if not os.access(p, os.R_OK | (os.X_OK if p.is_dir() else 0)):
        raise ConfigError(f"{p}: permission denied")
    return p


def _argtype(check: Callable[[str], Path], name: str) -> Callable[[str], Path]:
    def parse(text: str) -> Path:
        try:
            return check(text)
        except ConfigError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    parse.__name__ = name  # argparse names the type in some messages
    return parse


def out_file(*suffixes: str, beside: tuple[str, ...] = ()) -> Callable[[str], Path]:
    """argparse type of a file to write (see :func:`check_output_file`)."""
    return _argtype(lambda t: check_output_file(t, suffixes, beside), "output file")


def out_dir() -> Callable[[str], Path]:
    """argparse type of a folder to write into (see :func:`check_output_dir`)."""
    return _argtype(check_output_dir, "output folder")


def in_file() -> Callable[[str], Path]:
    """argparse type of a file to read."""
    return _argtype(check_input, "input file")


def model_file(default_robot: str | None = None) -> Callable[[str], Path]:
    """argparse type of a PFNN model: a model file, or a robot's name for its shipped model
    (``default``: ``default_robot``'s; where that is None, the command's robot's, returned as
    the path ``default`` for the command to resolve)."""
    from robopfnn.models import default_model_path, shipped_robots

    def parse(text: str) -> Path:
        if text == "default" and default_robot is None:
            return Path("default")
        name = default_robot if text == "default" else text
        if name in shipped_robots() and not Path(text).exists():
            return default_model_path(str(name))
        return check_input(text)

    return _argtype(parse, "model")


def chosen_model(path: Path | None) -> Path | None:
    """The model file a ``--model`` of :func:`model_file` names; None: the task's shipped."""
    return None if path is None or path == Path("default") else path


def in_path() -> Callable[[str], Path]:
    """argparse type of a file or a folder to read."""
    return _argtype(lambda t: check_input(t, folder_ok=True), "input path")


def in_dir() -> Callable[[str], Path]:
    """argparse type of a folder to read."""
    return _argtype(lambda t: check_input(t, folder_ok=True, file_ok=False), "input folder")
