"""The direction of imports between the top-level packages (docs: DESIGN.md, "Layout").

- the core (``robopfnn``, except its CLI) never imports ``sim`` or ``hardware``;
- ``hardware`` imports neither ``mujoco``, ``torch`` nor ``sim``, also through the parts of
  ``robopfnn`` it uses;
- ``robopfnn.pfnn.runtime`` (inference on a robot computer) never imports ``torch``, also
  through the modules it imports.

The rules are checked on the source, by parsing every ``import`` statement with :mod:`ast`
(those inside functions too, since they run when the function does; those under
``if TYPE_CHECKING:`` are skipped, since they never run), and once at run time, in a fresh
interpreter, on ``sys.modules``.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class Import:
    """One imported module name, where it is written."""

    module: str  # absolute dotted name
    path: Path
    line: int

    def __str__(self) -> str:
        return f"{self.path.relative_to(ROOT)}:{self.line} imports {self.module}"


def module_name(path: Path) -> str:
    """Dotted module name of a source file below ``ROOT``."""
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _nodes(tree: ast.AST) -> Iterator[ast.AST]:
    """Every node that runs at some time: all of them but the body of ``if TYPE_CHECKING``."""
    for node in ast.iter_child_nodes(tree):
        if isinstance(node, ast.If) and _is_type_checking(node.test):
            for child in node.orelse:
                yield child
                yield from _nodes(child)
            continue
        yield node
        yield from _nodes(node)


def imports_of(path: Path, text: str | None = None) -> list[Import]:
    """The absolute module names ``path`` imports (``from a import b`` gives ``a`` and ``a.b``).

    ``text``: the source, if not the file's (to parse a probe as if it lived at ``path``).
    """
    source = path.read_text(encoding="utf-8") if text is None else text
    tree = ast.parse(source, filename=str(path))
    package = module_name(path)
    if path.name != "__init__.py":
        package = package.rpartition(".")[0]
    found = []
    for node in _nodes(tree):
        if isinstance(node, ast.Import):
            found += [Import(a.name, path, node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                base = ".".join([*anchor, base] if base else anchor)
            found.append(Import(base, path, node.lineno))
            found += [Import(f"{base}.{a.name}", path, node.lineno) for a in node.names]
    return found


def source_of(module: str) -> Path | None:
    """The file of a module of this repository, or ``None`` (third-party, or a name in a module)."""
    base = ROOT.joinpath(*module.split("."))
    for candidate in (base.with_suffix(".py"), base / "__init__.py"):
        if candidate.is_file():
            return candidate
    return None


def reachable(start: Path) -> list[Import]:
    """Every import of ``start`` and of the repository's modules it reaches, packages included.

    Importing ``a.b.c`` runs ``a/__init__.py`` and ``a/b/__init__.py`` first, so those are
    followed too.
    """
    seen: set[Path] = set()
    todo = [start]
    found: list[Import] = []
    while todo:
        path = todo.pop()
        if path in seen:
            continue
        seen.add(path)
        for imp in imports_of(path):
            found.append(imp)
            parts = imp.module.split(".")
            for n in range(1, len(parts) + 1):
                src = source_of(".".join(parts[:n]))
                if src is not None and src not in seen:
                    todo.append(src)
    return found


def top(module: str) -> str:
    return module.split(".")[0]


def core_files() -> list[Path]:
    cli = ROOT / "robopfnn" / "cli"
    return sorted(p for p in (ROOT / "robopfnn").rglob("*.py") if cli not in p.parents)


def hardware_files() -> list[Path]:
    return sorted((ROOT / "hardware").rglob("*.py"))


def violations(imports: list[Import], forbidden: set[str]) -> list[str]:
    return sorted({str(i) for i in imports if top(i.module) in forbidden})


def test_the_parser_sees_every_kind_of_import() -> None:
    """The checks below can fail: each kind of import statement is found, none is invented."""
    code = (
        "import os, torch.nn as nn\n"
        "from typing import TYPE_CHECKING\n"
        "from . import phase\n"
        "from ..motion import bvh\n"
        "if TYPE_CHECKING:\n"
        "    import mujoco\n"
        "else:\n"
        "    import numpy\n"
        "def f():\n"
        "    from sim.rollout import run_episode\n"
    )
    probe = ROOT / "robopfnn" / "pfnn" / "_probe.py"  # parsed from the string, never written
    found = imports_of(probe, code)
    names = {i.module for i in found}
    assert {"os", "torch.nn", "typing", "numpy", "sim.rollout", "sim.rollout.run_episode"} <= names
    assert {"robopfnn.pfnn", "robopfnn.pfnn.phase", "robopfnn.motion.bvh"} <= names
    assert "mujoco" not in names
    assert violations(found, {"sim", "torch"}) == [
        "robopfnn/pfnn/_probe.py:1 imports torch.nn",
        "robopfnn/pfnn/_probe.py:10 imports sim.rollout",
        "robopfnn/pfnn/_probe.py:10 imports sim.rollout.run_episode",
    ]


def test_core_never_imports_sim_or_hardware() -> None:
    files = core_files()
    assert len(files) > 20
    found = [i for f in files for i in imports_of(f)]
    assert violations(found, {"sim", "hardware"}) == []


def test_hardware_never_imports_mujoco_torch_or_sim() -> None:
    files = hardware_files()
    assert len(files) > 5
    found = [i for f in files for i in reachable(f)]
    assert violations(found, {"mujoco", "torch", "sim"}) == []


def test_the_runtime_never_imports_torch() -> None:
    found = reachable(ROOT / "robopfnn" / "pfnn" / "runtime.py")
    assert any(i.module == "numpy" for i in found)  # the walk does see imports
    assert violations(found, {"torch", "mujoco", "sim", "hardware"}) == []


@pytest.mark.timeout(120)
def test_at_run_time_the_runtime_and_hardware_load_neither_torch_nor_mujoco() -> None:
    hardware = sorted(module_name(p) for p in hardware_files() if p.name != "__main__.py")
    code = (
        "import importlib, sys\n"
        f"for m in {['robopfnn', 'robopfnn.pfnn.runtime', *hardware]!r}:\n"
        "    importlib.import_module(m)\n"
        "print(' '.join(sorted({m.split('.')[0] for m in sys.modules} & "
        "{'torch', 'mujoco', 'sim'})))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True
    )
    assert out.stdout.strip() == "", out.stdout


LIBRARY = ("robopfnn", "sim", "hardware", "models_xml")


def import_graph() -> dict[str, set[str]]:
    """Library module -> the library modules it imports (the longest imported name that is a
    module of this repository; imports inside functions count, ``TYPE_CHECKING`` ones not)."""
    graph: dict[str, set[str]] = {}
    for pkg in LIBRARY:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            me = module_name(path)
            edges = graph.setdefault(me, set())
            for imp in imports_of(path):
                parts = imp.module.split(".")
                for n in range(len(parts), 0, -1):
                    src = source_of(".".join(parts[:n]))
                    if src is not None:
                        if module_name(src) != me:
                            edges.add(module_name(src))
                        break
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_the_cycle_finder_finds_a_cycle() -> None:
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycle_among_library_modules() -> None:
    graph = import_graph()
    assert len(graph) > 100 and graph["sim.arm.task"] >= {"sim.task", "sim.arm.scenes"}
    assert cycles(graph) == []


@pytest.mark.timeout(120)
def test_the_seam_and_the_cli_help_import_no_simulator() -> None:
    """Listing tasks or asking for help imports neither mujoco nor numba (a fresh interpreter)."""
    code = (
        "import contextlib, io, sys\n"
        "import sim.task, sim.registry\n"
        "assert 'arm' in sim.registry.task_names()\n"
        "from robopfnn.cli import main\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        "    assert main(['--help']) == 0\n"
        "print(' '.join(sorted({m.split('.')[0] for m in sys.modules} & {'mujoco', 'numba'})))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True
    )
    assert out.stdout.strip() == ""
