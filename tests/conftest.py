"""Shared test fixtures, and the version-aware pins of closed-loop outcomes."""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from importlib.metadata import version
from pathlib import Path
from typing import Any

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

REPO = Path(__file__).resolve().parents[1]
SHARED_MOCAP = REPO.parent / "shared" / "mocap"
PINS_FILE = Path(__file__).with_name("pins.json")
"""Each pin's exact outcome and the package versions and CPU it was taken under."""

PIN_PACKAGES = ("mujoco", "numpy")
"""The packages a closed-loop outcome depends on to the step, unless a pin names others."""


@pytest.fixture(scope="session")
def shared_mocap() -> Path:
    """``../shared/mocap`` beside the repository; skips when it is absent."""
    if not SHARED_MOCAP.is_dir():
        pytest.skip(f"shared mocap not found at {SHARED_MOCAP}")
    return SHARED_MOCAP


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption(
        "--update-pins",
        action="store_true",
        help=f"record every pinned outcome as observed, with today's versions, in {PINS_FILE.name}",
    )


def host_cpu() -> str:
    """The CPU as LLVM names it (``znver4``, ``znver5``, ``sapphirerapids``...): numba compiles
    the legged features' kernels for it and numpy picks its SIMD paths by its features, so a
    closed loop's last bits, and after hundreds of steps its outcome, depend on it (the
    shipped quadruped's walk on scene 1,000,017: 1,014 steps on one AMD EPYC generation, 924 on
    the next, same packages)."""
    try:
        import llvmlite.binding as llvm
    except ImportError:
        import platform

        return platform.machine()
    return str(llvm.get_host_cpu_name())


def _versions(packages: Sequence[str]) -> dict[str, str]:
    return {**{p: version(p) for p in packages}, "cpu": host_cpu()}


def _fmt(versions: Mapping[str, str]) -> str:
    return ", ".join(f"{p} {v}" for p, v in versions.items())


@dataclass
class PinBook:
    """The pins of ``tests/pins.json``: an outcome is held exactly under the versions and on the
    CPU (:func:`host_cpu`) it was taken with, and within stated bands under any other (success
    and the like exactly, counts and distances within ``band``), with the difference named in
    the run's summary."""

    data: dict[str, Any]
    update: bool
    exact: list[str] = field(default_factory=list)
    banded: list[str] = field(default_factory=list)
    dirty: bool = False

    def check(
        self,
        name: str,
        observed: Mapping[str, Any],
        band: Mapping[str, float] = {},
        rel_band: Mapping[str, float] = {},
        packages: Sequence[str] = PIN_PACKAGES,
    ) -> None:
        """Hold ``observed`` to pin ``name``. Under other versions than the pin's, a numeric key
        may differ by ``band[key]`` plus ``rel_band[key]`` times the pinned value; keys in
        neither must match exactly."""
        now = _versions(packages)
        observed = dict(observed)
        if self.update:
            self.data[name] = {"versions": now, "outcome": observed}
            self.dirty = True
            self.exact.append(f"{name}: recorded under {_fmt(now)}")
            return
        if name not in self.data:
            pytest.fail(f"no pin {name!r} in {PINS_FILE.name}: record it with --update-pins")
        pinned, taken = self.data[name]["outcome"], self.data[name]["versions"]
        keys = sorted(observed), sorted(pinned)
        assert keys[0] == keys[1], f"pin {name}: keys {keys[0]} != pinned {keys[1]}"
        if taken == now:
            assert observed == pinned, (
                f"pin {name} (exact under {_fmt(now)}): observed {observed}, pinned {pinned}"
            )
            self.exact.append(name)
            return
        diffs, bad = [], []
        for key, want in pinned.items():
            got = observed[key]
            if got == want:
                continue
            tol = band.get(key, 0.0) + rel_band.get(key, 0.0) * abs(want)
            limit = f"band ±{tol:g}" if key in band or key in rel_band else "must match"
            if limit != "must match" and abs(got - want) <= tol:
                diffs.append(f"{key} {got} (pinned {want}, {limit})")
            else:
                bad.append(f"{key} {got} (pinned {want}, {limit})")
        where = f"under {_fmt(now)}, pinned under {_fmt(taken)}"
        assert not bad, f"pin {name} {where}: {'; '.join(bad)}"
        self.banded.append(f"{name} {where}: " + ("; ".join(diffs) or "same outcome"))


def _book(config: pytest.Config) -> PinBook:
    book: PinBook | None = getattr(config, "_pin_book", None)
    if book is None:
        data = json.loads(PINS_FILE.read_text()) if PINS_FILE.exists() else {}
        book = PinBook(data, bool(config.getoption("--update-pins")))
        config._pin_book = book  # type: ignore[attr-defined]
    return book


@pytest.fixture
def pins(request: pytest.FixtureRequest) -> PinBook:
    """The pin book (see :class:`PinBook`)."""
    return _book(request.config)


def pytest_sessionfinish(session: pytest.Session) -> None:
    book: PinBook | None = getattr(session.config, "_pin_book", None)
    if book is not None and book.dirty:
        text = json.dumps(dict(sorted(book.data.items())), indent=1, sort_keys=True)
        PINS_FILE.write_text(text + "\n")


def pytest_terminal_summary(terminalreporter: Any, config: pytest.Config) -> None:
    book: PinBook | None = getattr(config, "_pin_book", None)
    if book is None or not (book.exact or book.banded):
        return
    tr = terminalreporter
    tr.write_sep("-", "pins")
    verb = "recorded" if book.update else "held exactly"
    tr.write_line(f"{len(book.exact)} {verb}, {len(book.banded)} checked within their bands")
    for line in book.banded:
        tr.write_line(f"  {line}")
