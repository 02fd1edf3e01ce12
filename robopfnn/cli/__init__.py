"""The ``robopfnn`` command line.

Each command group lives in its own module of this package and exposes
``register(subparsers)``, which adds its subcommands; a subcommand sets ``func`` (taking the
parsed ``argparse.Namespace`` and returning an exit code). Handlers import their heavy
dependencies (torch, mujoco, dynamixel-sdk) inside the handler so ``robopfnn --help`` stays fast.

Every error a user can cause prints as one line, ``robopfnn CMD: error: ...``, with exit code 2
and no usage text: argparse's own errors (through :class:`Parser`), a
:class:`robopfnn.errors.RobopfnnError` raised by a handler, and an ``OSError`` of the file
system (a full disk, a vanished folder). Numbers and paths are checked while parsing
(:mod:`robopfnn.params`, :mod:`robopfnn.cli._paths`), before any work starts.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import re
import sys
from collections.abc import Sequence
from typing import NoReturn

from robopfnn import __version__
from robopfnn.cli._common import headless_rendering
from robopfnn.errors import RobopfnnError

# One line per command group; keep sorted.
_COMMAND_MODULES: tuple[str, ...] = (
    "robopfnn.cli.hardware",
    "robopfnn.cli.motion",
    "robopfnn.cli.pfnn",
    "robopfnn.cli.play",
    "robopfnn.cli.replay",
    "robopfnn.cli.robots",
    "robopfnn.cli.scene",
    "robopfnn.cli.sim",
)

_OWN_LOGGERS = ("robopfnn", "sim", "hardware")

log = logging.getLogger(__name__)


class UsageError(Exception):
    """An argparse error of the parser named ``prog`` (e.g. ``"robopfnn label"``)."""

    def __init__(self, prog: str, message: str) -> None:
        super().__init__(message)
        self.prog = prog


class Parser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are raised as :class:`UsageError` (no usage dump, no
    ``SystemExit`` in the middle of a caller); its subparsers are of this class too."""

    def error(self, message: str) -> NoReturn:
        raise UsageError(self.prog, message)


def build_parser() -> Parser:
    """The full parser with every command group registered."""
    parser = Parser(
        prog="robopfnn",
        description="Phase-Functioned Neural Networks for Dynamixel robots in MuJoCo and on servos",
    )
    parser.add_argument("--version", action="version", version=f"robopfnn {__version__}")
    parser.add_argument(
        "-v", "--verbose", action="count", default=0, help="more log output (-vv for debug)"
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in _COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    for command in sub.choices.values():  # the global flags also where a user types them
        command.add_argument(
            "-v", "--verbose", action="count", default=argparse.SUPPRESS,
            help="more log output (-vv for debug)",
        )  # fmt: skip
    return parser


_NUMPY_REPR = re.compile(r"\bnp\.(?:float|int|uint|bool|str)_?\d*\(([^()]*)\)")
_ARRAY_REPR = re.compile(r"\barray\((\[[^()]*\])(?:,\s*dtype=\w+)?\)")


def one_line(message: str) -> str:
    """``message`` as one line of prose: its lines joined with ``"; "`` and numpy reprs
    (``np.float64(0.5)``, ``array([1, 2])``) written as plain numbers."""
    text = "; ".join(part.strip() for part in str(message).splitlines() if part.strip())
    text = _NUMPY_REPR.sub(r"\1", text)
    text = _ARRAY_REPR.sub(lambda m: " ".join(m.group(1).split()), text)
    return text


def _fail(prog: str, message: str) -> int:
    print(f"{prog}: error: {one_line(message)}", file=sys.stderr)
    return 2


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``robopfnn`` console script; returns the exit code."""
    headless_rendering()  # before any command module can import mujoco
    parser = build_parser()
    try:
        args, extra = parser.parse_known_args(argv)
    except UsageError as exc:
        return _fail(exc.prog, str(exc))
    except SystemExit as exc:  # --help, --version
        return exc.code if isinstance(exc.code, int) else 0
    if extra:  # named after the subcommand they were given to, not after the top level
        where = f"robopfnn {args.command}" if getattr(args, "command", None) else "robopfnn"
        return _fail(where, f"unrecognized arguments: {' '.join(extra)}")
    # Our own packages log at INFO by default; third-party loggers (OpenGL, matplotlib) stay at
    # WARNING unless -vv asks for everything.
    logging.basicConfig(
        level=logging.DEBUG if args.verbose >= 2 else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )
    for name in _OWN_LOGGERS:
        logging.getLogger(name).setLevel(logging.DEBUG if args.verbose else logging.INFO)
    if not getattr(args, "func", None):
        parser.print_help(sys.stderr)
        return 2
    prog = f"robopfnn {args.command}"
    try:
        return int(args.func(args) or 0)
    except (RobopfnnError, UsageError) as exc:
        return _fail(prog, str(exc))
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # The reader (e.g. `| head`) went away: not an error of ours. Point stdout at devnull so
        # the interpreter's final flush does not raise again.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0
    except OSError as exc:  # the file system refused (disk full, folder removed meanwhile)
        log.debug("%s failed", prog, exc_info=True)
        where = f": {exc.filename}" if exc.filename else ""
        return _fail(prog, f"{exc.strerror or exc}{where}")


if __name__ == "__main__":
    sys.exit(main())
