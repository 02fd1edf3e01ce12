"""Every subcommand x generated bad values for each flag and path: one line, exit 2, quickly.

Each case is (command, flag, kind of bad value). The command starts from a valid invocation on
tiny inputs (the shipped arm model, a 40-row dataset, a 10-frame BVH, a 5-tick trajectory),
then one flag gets a bad value drawn by hypothesis: a number below or above the range the
command must declare, not finite, not a number, a fraction for a count; a path that is an
existing folder where a file is meant, lies under a file, cannot be written, has an extension
nobody can write, or an input that is missing, a folder, empty or garbage. The call, in-process
(``robopfnn.cli.main``, with the working directory in a fresh sandbox), must

- return exit code 2 without starting the work it was asked for: no simulation step, no
  training step, no worker pool, no read of standard input (each guarded, see :func:`_guarded`),
  and within the hang guard :data:`BOUND_S`, a bound far above any refusal's time, not a speed
  target (refusals are checked by what they must not do, not by how long they take),
- print exactly one line on stderr, ``robopfnn CMD: error: ...``, naming the flag or the value,
  with no traceback, no progress bar and no numpy repr,
- leave nothing behind in the sandbox.

The ranges here are written down independently of the commands' declarations: they are what a
user may expect (seeds >= 0, counts >= 1 with a cap, durations > 0 with a cap, frame rates
with a cap, workers near the cores). Cases that fail in commands outside the CLI's own modules
are marked ``xfail(strict=True)`` in :data:`XFAIL` with the reason: the owner fixes the command
and removes the mark. ``bench/bench_cli_fuzz.py`` runs the same cases with many more examples.
"""

from __future__ import annotations

import contextlib
import io
import json
import logging
import math
import os
import signal
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from types import FrameType
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from robopfnn.cli import main

BOUND_S = 60.0
"""Hang guard [s]: a refusal still running after it has hung (a bound, not a speed target:
a refusal on a loaded machine may take any fraction of it)."""

CORES = os.cpu_count() or 1


# -- tiny valid inputs ----------------------------------------------------------------------

_BVH = """HIERARCHY
ROOT Hips
{
  OFFSET 0 90 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Spine
  {
    OFFSET 0 20 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT Head
    {
      OFFSET 0 30 0
      CHANNELS 3 Zrotation Xrotation Yrotation
      End Site
      {
        OFFSET 0 10 0
      }
    }
  }
  JOINT LeftUpLeg
  {
    OFFSET 10 0 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT LeftFoot
    {
      OFFSET 0 -85 0
      CHANNELS 3 Zrotation Xrotation Yrotation
      End Site
      {
        OFFSET 0 -5 10
      }
    }
  }
  JOINT RightUpLeg
  {
    OFFSET -10 0 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT RightFoot
    {
      OFFSET 0 -85 0
      CHANNELS 3 Zrotation Xrotation Yrotation
      End Site
      {
        OFFSET 0 -5 10
      }
    }
  }
}
MOTION
Frames: 10
Frame Time: 0.0333333
"""


@dataclass(frozen=True)
class Inputs:
    """Paths of the valid inputs every base invocation uses (never written to)."""

    root: Path
    model: Path
    dataset: Path
    bvh: Path
    clips: Path
    trajectory: Path
    pose: Path

    def subst(self, token: str) -> str:
        return str(getattr(self, token[1:])) if token.startswith("@") else token


def make_inputs(root: Path) -> Inputs:
    """Write the tiny inputs into ``root``."""
    from hardware.servo_map import load_servo_map
    from models_xml import servos_toml
    from robopfnn.dataset import Dataset
    from robopfnn.layout import Layout
    from robopfnn.models import default_model_path

    root.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(0)
    ds = Dataset(
        X=rng.normal(size=(40, 4)).astype(np.float32),
        Y=rng.normal(size=(40, 3)).astype(np.float32),
        P=np.linspace(0, 6, 40, dtype=np.float32),
        input_layout=Layout.of(("x", 4)),
        output_layout=Layout.of(("y", 3)),
        meta={"robot": "arm", "control_period_s": 0.04, "joint_names": []},
    )
    dataset = ds.save(root / "data.npz")
    frames = [
        " ".join(f"{v:.3f}" for v in (0.0, 90.0, 3.0 * k, *([0.0] * 3), *([5.0 * (-1) ** k] * 15)))
        for k in range(10)
    ]
    bvh = root / "walk.bvh"
    bvh.write_text(_BVH + "\n".join(frames) + "\n")
    clips = root / "clips"
    clips.mkdir(exist_ok=True)
    names = load_servo_map(servos_toml("arm")).joint_names
    trajectory = root / "traj.npz"
    np.savez(trajectory, q=np.zeros((5, len(names))), joint_names=np.array(names))
    pose = root / "pose.json"
    pose.write_text(json.dumps({n: 0.0 for n in names}))
    return Inputs(root, default_model_path("arm"), dataset, bvh, clips, trajectory, pose)


# -- what every command must refuse -----------------------------------------------------------

BASE: dict[str, list[str]] = {
    "label": ["label", "@bvh", "-o", "clips", "--no-plots"],
    "dataset": ["dataset", "@clips", "-o", "d.npz"],
    "train": ["train", "@dataset", "-o", "m.npz", "--epochs", "1", "--hidden", "4"],
    "ensemble": ["ensemble", "@model", "@model", "-o", "e.npz"],
    "export": ["export", "@model", "--format", "pfnn-bin", "bin"],
    "inspect": ["inspect", "@model"],
    "stand": ["stand", "--robot", "arm", "--seconds", "0.05", "-o", "s.png"],
    "rollout": ["rollout", "--max-time", "0.05", "--obstacles", "1", "--seed", "0"],
    "datagen": ["datagen", "--episodes", "1", "--workers", "1", "-o", "gen"],
    "evaluate": ["evaluate", "--episodes", "1", "-o", "eval"],
    "scene": ["scene", "--robot", "arm", "--seed", "0", "-o", "c.toml"],
    "scan": ["scan", "--port", "loop://"],
    "calibrate": ["calibrate", "--robot", "arm", "--port", "loop://", "--yes", "--out", "s.toml"],
    "mock-rig": ["mock-rig", "--robot", "arm"],
    "deploy": [
        "deploy", "--robot", "arm", "--dry-run", "--trajectory", "@trajectory",
        "--max-seconds", "0.05", "--log", "log.csv",
    ],
}
"""A valid invocation of every subcommand (``@name``: an :class:`Inputs` path)."""


@dataclass(frozen=True)
class Num:
    """A number flag: valid values in ``lo..hi`` (``lo_open``: ``lo`` itself is not)."""

    lo: float | None
    hi: float | None
    integer: bool = False
    lo_open: bool = False


@dataclass(frozen=True)
class PathArg:
    """A path argument: ``out_file``, ``out_dir``, ``in_file`` or ``in_path`` (file or
    folder); ``suffix`` of a valid file name to write."""

    role: str
    suffix: str = ""


BIG = 1e7
"""A cap every count, duration and rate must have at least (a sane cap is far below)."""

SEED = Num(0, 2**32 - 1, integer=True)
FLAGS: dict[str, dict[str, Num | PathArg]] = {
    "label": {
        "@bvh": PathArg("in_path"), "-o": PathArg("out_dir"),
        "--scale": Num(0, 1000, lo_open=True), "--fps": Num(0, 480, lo_open=True),
    },
    "dataset": {
        "@clips": PathArg("in_path"), "-o": PathArg("out_file", ".npz"),
        "--fps": Num(0, 480, lo_open=True), "--samples": Num(2, 120, integer=True),
    },
    "train": {
        "@dataset": PathArg("in_file"), "-o": PathArg("out_file", ".npz"),
        "--run-dir": PathArg("out_dir"), "--threads": Num(0, CORES, integer=True),
        "--hidden": Num(1, 65536, integer=True), "--epochs": Num(1, 100_000, integer=True),
        "--batch-size": Num(1, 1_000_000, integer=True), "--lr": Num(0, None, lo_open=True),
        "--gamma": Num(0, None), "--keep-prob": Num(0, 1, lo_open=True),
        "--weight-decay": Num(0, None), "--restart-period": Num(1, None, integer=True),
        "--restart-mult": Num(1, 100, integer=True), "--val-fraction": Num(0, 1),
        "--seed": SEED, "--patience": Num(0, None, integer=True),
    },
    "ensemble": {"@model": PathArg("in_file"), "-o": PathArg("out_file", ".npz")},
    "export": {"@model": PathArg("in_file"), "bin": PathArg("out_dir")},
    "inspect": {"@model": PathArg("in_file")},
    "stand": {"-o": PathArg("out_file", ".png"), "--seconds": Num(0, 600, lo_open=True)},
    "rollout": {
        "--model": PathArg("in_file"), "--json": PathArg("out_file", ".json"),
        "--video": PathArg("out_file", ".mp4"), "--seed": SEED, "--scene": PathArg("in_file"),
        "--obstacles": Num(0, 64, integer=True), "--max-time": Num(0, BIG, lo_open=True),
    },
    "scene": {
        "-o": PathArg("out_file", ".toml"), "--png": PathArg("out_file", ".png"),
        "--scene": PathArg("in_file"), "--seed": SEED, "--obstacles": Num(0, 64, integer=True),
    },
    "datagen": {
        "-o": PathArg("out_dir"), "--append": PathArg("in_file"),
        "--handover-model": PathArg("in_file"), "--seed": SEED,
        "--episodes": Num(1, BIG, integer=True), "--workers": Num(1, 4 * CORES, integer=True),
        "--action-noise": Num(0, 1), "--expert-clearance": Num(0, None),
        "--append-stride": Num(1, 1000, integer=True),
    },
    "evaluate": {
        "-o": PathArg("out_dir"), "--json": PathArg("out_file", ".json"),
        "--model": PathArg("in_file"), "--seed": SEED, "--episodes": Num(1, BIG, integer=True),
        "--scene": PathArg("in_path"),
    },
    "scan": {"--baud": Num(9600, 4_500_000, integer=True), "--latency-ms": Num(0, 1000)},
    "calibrate": {
        "--pose": PathArg("in_file"), "--out": PathArg("out_file", ".toml"),
        "--baud": Num(9600, 4_500_000, integer=True), "--latency-ms": Num(0, 1000),
    },
    "mock-rig": {"--baud": Num(9600, 4_500_000, integer=True), "--seed": SEED},
    "deploy": {
        "--trajectory": PathArg("in_file"), "--model": PathArg("in_file"),
        "--log": PathArg("out_file", ".csv"), "--seed": SEED,
        "--obstacles": Num(0, 64, integer=True), "--rate": Num(0, 1000, lo_open=True),
        "--max-step": Num(0, 3.2, lo_open=True), "--max-seconds": Num(0, BIG, lo_open=True),
        "--baud": Num(9600, 4_500_000, integer=True), "--latency-ms": Num(0, 1000),
    },
}  # fmt: skip
"""Every number and path argument of every subcommand, with what a valid value is."""

LOGIC: dict[str, tuple[list[str], str]] = {
    "train-resume": (["train", "@dataset", "-o", "m.npz", "--resume"], "--resume"),
    "ensemble-one": (["ensemble", "@model", "-o", "e.npz"], "two or more"),
    "datagen-clearance": (BASE["datagen"] + ["--handover-clearance", "0.05"], "handover-model"),
    "deploy-fault": (
        ["deploy", "--robot", "arm", "--port", "loop://", "--trajectory", "@trajectory",
         "--fault", "silent"], "--dry-run",
    ),
    "rollout-goal-obstacles": (
        ["rollout", "--goal=0.1,0.1,0.2", "--seed", "-1", "--max-time", "0.05"], "seed",
    ),
}
"""Invocations that are wrong as a whole (a flag that needs another one, a missing
checkpoint), with a word the message must contain."""


def _num_kinds(spec: Num) -> list[str]:
    kinds = ["garbage", "nonfinite"]
    if spec.lo is not None:
        kinds.append("below")
    if spec.hi is not None:
        kinds.append("above")
    if spec.integer:
        kinds.append("fraction")
    return kinds


_PATH_KINDS = {
    "out_file": ("existing_dir", "under_file", "unwritable", "bad_suffix"),
    "out_dir": ("is_file", "under_file", "unwritable"),
    "in_file": ("missing", "is_dir", "empty", "garbage_bytes"),
    "in_path": ("missing", "empty", "garbage_bytes"),
}


def all_cases() -> list[tuple[str, str, str]]:
    """``(command, flag, kind)`` of every case."""
    cases = []
    for command, flags in FLAGS.items():
        for flag, spec in flags.items():
            kinds = _num_kinds(spec) if isinstance(spec, Num) else _PATH_KINDS[spec.role]
            cases += [(command, flag, kind) for kind in kinds]
    return cases


# -- bad values -------------------------------------------------------------------------------


def _parses(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _fmt(v: float, integer: bool) -> str:
    return str(int(v)) if integer and float(v).is_integer() else repr(float(v))


def number_values(spec: Num, kind: str) -> st.SearchStrategy[str]:
    """Text of a value outside ``spec`` of the given kind."""
    if kind == "garbage":
        alphabet = st.characters(blacklist_categories=("Cs",), blacklist_characters="\0")
        return st.text(alphabet, max_size=12).filter(lambda s: not _parses(s))
    if kind == "nonfinite":
        return st.sampled_from(["nan", "inf", "-inf", "NaN", "Infinity", "1e999", "-1e999"])
    if kind == "fraction":
        lo, hi = spec.lo or 0.0, spec.hi if spec.hi is not None else 1e6
        return st.floats(lo, hi).filter(lambda v: not v.is_integer()).map(repr)
    if kind == "below":
        assert spec.lo is not None
        if spec.integer:
            top = int(spec.lo) if spec.lo_open else int(spec.lo) - 1
            return st.integers(max_value=top, min_value=top - 10**12).map(str)
        lo = spec.lo - 1e12
        return st.floats(max_value=spec.lo, min_value=lo, exclude_max=not spec.lo_open).map(repr)
    assert kind == "above" and spec.hi is not None
    if spec.integer:
        return st.integers(min_value=math.floor(spec.hi) + 1, max_value=10**15).map(str)
    return st.floats(min_value=spec.hi, max_value=1e15, exclude_min=True).map(repr)


def path_values(kind: str) -> st.SearchStrategy[str]:
    """A file name stem for a bad path of ``kind`` (:func:`make_path` builds it)."""
    del kind
    return st.text(st.sampled_from("abcxyz019_-"), min_size=1, max_size=8)


def make_path(sandbox: Path, spec: PathArg, kind: str, stem: str) -> str:
    """Build the bad path ``kind`` in ``sandbox`` (what exists before the call) and return it."""
    name = stem + (spec.suffix if spec.role == "out_file" else "")
    if kind in ("existing_dir", "is_dir"):
        (sandbox / name).mkdir()
        return str(sandbox / name)
    if kind == "under_file":
        (sandbox / "f").write_bytes(b"x")
        return str(sandbox / "f" / name)
    if kind == "unwritable":
        return f"/proc/robopfnn-{name}"
    if kind == "bad_suffix":
        return str(sandbox / f"{stem}.txt")
    if kind == "is_file":
        (sandbox / name).write_bytes(b"x")
        return str(sandbox / name)
    if kind == "missing":
        return str(sandbox / "missing" / f"{name}.npz")
    if kind == "empty":
        (sandbox / f"{name}.npz").write_bytes(b"")
        return str(sandbox / f"{name}.npz")
    assert kind == "garbage_bytes"
    rng = np.random.default_rng(len(stem))
    (sandbox / f"{name}.npz").write_bytes(rng.bytes(64))
    return str(sandbox / f"{name}.npz")


def with_value(argv: list[str], flag: str, value: str) -> list[str]:
    """``argv`` with ``flag`` set to ``value`` (a positional ``@name`` or ``name`` token is
    replaced where it stands; an option becomes ``--flag=value``, replacing its old value)."""
    if not flag.startswith("-"):
        i = argv.index(flag)
        return [*argv[:i], value, *argv[i + 1 :]]
    out, skip = [], False
    for k, tok in enumerate(argv):
        if skip:
            skip = False
            continue
        if tok == flag and k + 1 < len(argv):
            skip = True
            continue
        out.append(tok)
    return [*out, f"{flag}={value}"]


# -- one invocation ---------------------------------------------------------------------------


class Overrun(BaseException):
    """The command ran past :data:`BOUND_S` (a BaseException, so no handler swallows it)."""


class StartedWork(BaseException):
    """The command started the work a refusal must not start (a BaseException, so no handler
    swallows it); its message says which."""


@dataclass
class Outcome:
    """What one in-process invocation did."""

    argv: list[str]
    code: int | None
    started: str | None
    stderr: str
    seconds: float
    left_behind: list[str]

    def problems(self, names: tuple[str, ...]) -> list[str]:
        """What is wrong with this outcome of a bad invocation (empty: all is well); the
        message must contain one of ``names``."""
        out = []
        if self.started is not None:
            out.append(f"started {self.started} before refusing")
        elif self.code is None:
            out.append(f"still running after {BOUND_S} s (a hang guard, not a speed target)")
        elif self.code != 2:
            out.append(f"exit code {self.code}, not 2")
        lines = self.stderr.strip("\n").split("\n")
        command = self.argv[0]
        if len(lines) != 1 or "\r" in self.stderr:
            out.append(f"{len(lines)} lines on stderr, not one")
        if not lines[-1].startswith((f"robopfnn {command}: error: ", "robopfnn: error: ")):
            out.append("stderr does not end in 'robopfnn CMD: error: ...'")
        for bad in ("Traceback", "np.float", "np.int", "array(", "usage:"):
            if bad in self.stderr:
                out.append(f"{bad!r} on stderr")
        if not any(n in self.stderr for n in names if n):
            out.append(f"the message names none of {', '.join(map(repr, names))}")
        if self.left_behind:
            out.append(f"left behind {', '.join(self.left_behind[:3])}")
        return out


def _tree(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*")}


class _NoInput(io.StringIO):
    """Standard input that a refusal must not read."""

    def read(self, size: int | None = -1) -> str:
        raise StartedWork("reading standard input")

    def readline(self, size: int | None = -1) -> str:
        raise StartedWork("reading standard input")


@contextlib.contextmanager
def _guarded() -> Iterator[None]:
    """Make the starts of real work raise :class:`StartedWork`: a MuJoCo simulation step, a
    training step, a worker pool, a read of standard input."""
    import concurrent.futures as cf
    import sys

    import mujoco
    import torch

    def refuse(what: str) -> Any:
        def start(*args: Any, **kwargs: Any) -> Any:
            raise StartedWork(what)

        return start

    saved = [
        (mujoco, "mj_step", mujoco.mj_step),
        (torch.optim.Optimizer, "step", torch.optim.Optimizer.step),
        (torch.optim.AdamW, "step", torch.optim.AdamW.step),
        (cf.ProcessPoolExecutor, "__init__", cf.ProcessPoolExecutor.__init__),
        (sys, "stdin", sys.stdin),
    ]
    mujoco.mj_step = refuse("a simulation step (mujoco.mj_step)")
    torch.optim.Optimizer.step = refuse("a training step")  # type: ignore[method-assign]
    torch.optim.AdamW.step = refuse("a training step")  # type: ignore[method-assign]
    cf.ProcessPoolExecutor.__init__ = refuse("a worker pool")  # type: ignore[method-assign]
    sys.stdin = _NoInput()
    try:
        yield
    finally:
        for owner, name, value in saved:
            setattr(owner, name, value)


@contextlib.contextmanager
def _isolated(sandbox: Path) -> Iterator[io.StringIO]:
    """cwd in ``sandbox``, stdout dropped, stderr (and log records) captured, signal handlers
    (mock-rig installs its own) and the root logger restored, a timer at :data:`BOUND_S`, the
    work a refusal must not start guarded (:func:`_guarded`)."""
    err = io.StringIO()
    handler = logging.StreamHandler(err)
    handler.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))
    root = logging.getLogger()
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM, signal.SIGALRM)}
    cwd = os.getcwd()

    shots = iter(range(5))

    def overrun(signum: int, frame: FrameType | None) -> None:
        if next(shots, None) is None:  # five raised and the command still runs: let it be
            signal.setitimer(signal.ITIMER_REAL, 0)
            return
        raise Overrun

    root.addHandler(handler)
    os.chdir(sandbox)
    signal.signal(signal.SIGALRM, overrun)
    # repeats: an Overrun raised inside a callback (a weakref's) is lost, the next one is not
    signal.setitimer(signal.ITIMER_REAL, BOUND_S, 0.1)
    try:
        with (
            contextlib.redirect_stdout(io.StringIO()),
            contextlib.redirect_stderr(err),
            _guarded(),
        ):
            yield err
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        for s, h in saved.items():
            signal.signal(s, h)
        os.chdir(cwd)
        root.removeHandler(handler)


def invoke(argv: list[str], sandbox: Path) -> Outcome:
    """Run ``robopfnn ARGV`` in-process with ``sandbox`` as the working directory."""
    before = _tree(sandbox)
    t0 = time.perf_counter()
    code: int | None = None
    started: str | None = None
    with _isolated(sandbox) as err:
        try:
            code = main(argv)
        except Overrun:
            code = None
        except StartedWork as exc:
            started = str(exc)
        except SystemExit as exc:  # pragma: no cover - main must not exit
            code = exc.code if isinstance(exc.code, int) else -1
            err.write("SystemExit escaped main\n")
        except Exception as exc:
            code = -1
            err.write(f"Traceback (escaped main): {type(exc).__name__}: {exc}\n")
    seconds = time.perf_counter() - t0
    left = sorted(_tree(sandbox) - before)
    return Outcome(argv, code, started, err.getvalue(), seconds, left)


def run_case(
    inputs: Inputs, sandbox: Path, command: str, flag: str, kind: str, drawn: str
) -> tuple[Outcome, list[str]]:
    """Build the bad invocation of a case from a drawn value and run it; returns the outcome
    and what its problems are (empty: none)."""
    spec = FLAGS[command][flag]
    value = make_path(sandbox, spec, kind, drawn) if isinstance(spec, PathArg) else drawn
    base = [inputs.subst(t) if t != flag else t for t in BASE[command]]
    argv = with_value(base, flag, value)
    outcome = invoke([inputs.subst(t) for t in argv], sandbox)
    return outcome, outcome.problems(names_for(flag, value))


def names_for(flag: str, value: str) -> tuple[str, ...]:
    """What a message about ``flag`` = ``value`` may say to name the problem."""
    word = flag.lstrip("-@")
    names = [word, word.replace("-", "_"), word.replace("-", " ")]
    if len(value) >= 3:
        names.append(value)
    return tuple(names) if len(word) > 1 else (*names[3:], "argument -o/")


def warm_imports() -> None:
    """Import what the commands' handlers import, once, so that the cases spend their time in
    the commands and not in the first import of torch or mujoco."""
    import importlib

    for name in (
        "torch", "mujoco", "matplotlib.pyplot", "dynamixel_sdk", "robopfnn.pfnn.training",
        "robopfnn.pfnn.modelfile", "robopfnn.motion.labelling", "robopfnn.motion.features",
        "sim.stand", "sim.rollout", "sim.datagen", "sim.evaluate", "sim.render",
        "hardware.bus", "hardware.mock_rig", "hardware.stream", "hardware.trajectory",
    ):  # fmt: skip
        with contextlib.suppress(ImportError):
            importlib.import_module(name)


# -- the tests ------------------------------------------------------------------------------

XFAIL: dict[tuple[str, str, str], str] = {
}
"""Cases that fail in commands outside the CLI's own modules (robopfnn/cli/sim.py and
robopfnn/cli/hardware.py), with the reason; the owner removes the mark with the fix."""

NOT_RUN: dict[tuple[str, str, str], str] = {
}
"""Failing cases that must not run in-process until fixed."""

COUNT = {"invocations": 0, "cases": 0}


@pytest.fixture(scope="module")
def inputs(tmp_path_factory: pytest.TempPathFactory) -> Inputs:
    """The tiny inputs, and every command's heavy imports done once."""
    warm_imports()
    return make_inputs(tmp_path_factory.mktemp("fuzz-inputs"))


def _params() -> list[Any]:
    out = []
    for case in all_cases():
        marks = []
        if case in NOT_RUN:
            marks.append(pytest.mark.xfail(run=False, reason=NOT_RUN[case]))
        elif case in XFAIL:
            marks.append(pytest.mark.xfail(strict=True, reason=XFAIL[case]))
        out.append(pytest.param(*case, id="-".join(case).replace("@", ""), marks=marks))
    return out


FUZZ = settings(
    max_examples=2,
    deadline=None,
    derandomize=True,
    database=None,
    phases=(Phase.explicit, Phase.generate),
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


@pytest.mark.timeout(60)
@pytest.mark.parametrize(("command", "flag", "kind"), _params())
def test_bad_value_is_refused_in_one_line(
    inputs: Inputs, tmp_path: Path, command: str, flag: str, kind: str
) -> None:
    spec = FLAGS[command][flag]
    values = number_values(spec, kind) if isinstance(spec, Num) else path_values(kind)
    COUNT["cases"] += 1
    counter = iter(range(10**6))

    @FUZZ
    @given(drawn=values)
    def check(drawn: str) -> None:
        sandbox = tmp_path / f"s{next(counter)}"
        sandbox.mkdir()
        COUNT["invocations"] += 1
        outcome, problems = run_case(inputs, sandbox, command, flag, kind, drawn)
        assert not problems, f"robopfnn {' '.join(outcome.argv)}: {'; '.join(problems)}\n" + (
            outcome.stderr[-600:]
        )

    check()


LOGIC_XFAIL: dict[str, str] = {}


@pytest.mark.timeout(60)
@pytest.mark.parametrize(
    "name",
    [
        pytest.param(n, marks=[pytest.mark.xfail(strict=True, reason=LOGIC_XFAIL[n])])
        if n in LOGIC_XFAIL
        else n
        for n in LOGIC
    ],
)
def test_wrong_combination_is_refused_in_one_line(
    inputs: Inputs, tmp_path: Path, name: str
) -> None:
    argv, word = LOGIC[name]
    COUNT["invocations"] += 1
    outcome = invoke([inputs.subst(t) for t in argv], tmp_path)
    problems = outcome.problems((word,))
    assert not problems, f"robopfnn {' '.join(outcome.argv)}: {'; '.join(problems)}\n" + (
        outcome.stderr[-600:]
    )


def test_parser_errors_are_one_line_for_every_subcommand(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """argparse's own errors (unknown flag, missing argument, bad choice) as one line."""
    assert main(["no-such-command"]) == 2
    assert capsys.readouterr().err.startswith("robopfnn: error: argument COMMAND: invalid choice")
    for command in BASE:
        assert main([command, "--no-such-flag"]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith(f"robopfnn {command}: error: "), err
    assert main(["label", "-o", str(tmp_path)]) == 2
    assert capsys.readouterr().err == (
        "robopfnn label: error: the following arguments are required: BVH_OR_DIR\n"
    )
    assert main(["--version"]) == 0


def test_messages_read_as_prose() -> None:
    from robopfnn.cli import one_line

    text = one_line("x np.float64(0.25) and\n  array([1., 2.]) np.int64(3)")
    assert text == "x 0.25 and; [1., 2.] 3"


def test_output_paths_are_probed_not_trusted(tmp_path: Path) -> None:
    from robopfnn.cli._paths import check_output_dir, check_output_file
    from robopfnn.errors import ConfigError

    assert check_output_file(tmp_path / "new" / "deep" / "m.npz", (".npz",)).name == "m.npz"
    assert list(tmp_path.iterdir()) == []  # the probe leaves nothing
    (tmp_path / "m.json").mkdir()
    with pytest.raises(ConfigError, match=r"m\.json is a folder; name a file"):
        check_output_file(tmp_path / "m.png", (".png",), beside=(".json",))
    with pytest.raises(ConfigError, match="longer than 255 bytes"):
        check_output_dir(tmp_path / ("x" * 300))
    with pytest.raises(ConfigError, match="cannot write in /proc"):
        check_output_dir("/proc/robopfnn-out")


def test_checkpoint_name_matches_training() -> None:
    from robopfnn.cli.pfnn import CHECKPOINT
    from robopfnn.pfnn.training import CHECKPOINT as TRAINED

    assert CHECKPOINT == TRAINED


def test_requires_names_both_flags() -> None:
    from dataclasses import dataclass as dc

    from robopfnn.errors import ConfigError
    from robopfnn.params import check_fields, param

    @dc(frozen=True)
    class _C:
        model: str | None = param(None, "a model")
        clearance: float = param(0.0, "needs a model", ge=0, requires="model")

        def __post_init__(self) -> None:
            check_fields(self, "c")

    _C(model="m", clearance=1.0)
    _C()
    with pytest.raises(ConfigError, match=r"^c clearance=1 needs model \(--clearance needs "
                       r"--model\)$"):
        _C(clearance=1.0)


def test_zz_enough_invocations() -> None:
    """The whole module ran at least 300 invocations (when every case ran)."""
    if COUNT["cases"] < len(all_cases()) - len(NOT_RUN):
        pytest.skip("only some cases ran")
    assert COUNT["invocations"] >= 300, COUNT


@pytest.mark.parametrize(
    ("command", "work"),
    [
        ("stand", "a simulation step (mujoco.mj_step)"),
        ("train", "a training step"),
        ("datagen", "a worker pool"),
    ],
)
def test_the_guard_stops_a_valid_command_at_the_start_of_its_work(
    inputs: Inputs, tmp_path: Path, command: str, work: str
) -> None:
    """The guards that the refusals are checked with can fail: a valid command is stopped at
    the first step of its work and reported so."""
    argv = [inputs.subst(t) for t in BASE[command]]
    if command == "datagen":
        argv = [*argv[: argv.index("--workers") + 1], "2", *argv[argv.index("--workers") + 2 :]]
    outcome = invoke(argv, tmp_path)
    assert outcome.started == work
    assert f"started {work} before refusing" in outcome.problems((command,))
