"""The shape of the library's code, as STYLE.md asks it: small functions, and a CLI that asks
the task what differs per robot instead of comparing robot names."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LIBRARY = ("robopfnn", "sim", "hardware", "models_xml")
CLI = ROOT / "robopfnn" / "cli"
MAX_LINES = 80
"""Longest library function [lines], decorators excluded."""
MAX_CLI_LINES = 60
"""Longest function of the CLI [lines]."""
ROBOT_NAMES = {"arm", "biped", "quadruped"}


def _functions(path: Path) -> list[tuple[str, int]]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    return [
        (f"{path.name}:{n.lineno} {n.name}", n.end_lineno - n.lineno + 1)
        for n in ast.walk(tree)
        if isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef) and n.end_lineno is not None
    ]


def long_functions(paths: list[Path], limit: int) -> list[str]:
    return sorted(f"{name} ({n} lines)" for p in paths for name, n in _functions(p) if n > limit)


def robot_name_comparisons(path: Path, source: str | None = None) -> list[str]:
    """``x == "arm"``, ``"biped" != y``, ``r in ("arm", ...)``: each written comparison with a
    robot name."""
    tree = ast.parse(path.read_text(encoding="utf-8") if source is None else source)
    found = []
    for node in ast.walk(tree):
        if not isinstance(node, ast.Compare):
            continue
        for operand in [node.left, *node.comparators]:
            consts = [operand, *getattr(operand, "elts", [])]
            if any(isinstance(c, ast.Constant) and c.value in ROBOT_NAMES for c in consts):
                found.append(f"{path.name}:{node.lineno}")
                break
    return found


def test_the_checks_can_fail(tmp_path: Path) -> None:
    probe = tmp_path / "probe.py"
    probe.write_text("def f(r):\n" + "    r += 1\n" * 80 + "    return r\n")
    assert long_functions([probe], MAX_LINES) == ["probe.py:1 f (82 lines)"]
    assert long_functions([probe], 82) == []
    code = "if r == 'arm': pass\nif 'biped' != r: pass\nif r in ('quadruped', 'x'): pass\n"
    assert robot_name_comparisons(probe, code) == ["probe.py:1", "probe.py:2", "probe.py:3"]
    assert robot_name_comparisons(probe, "x = {'arm': 1}\nif r == 'hexapod': pass\n") == []


def test_no_library_function_is_longer_than_80_lines() -> None:
    files = [p for pkg in LIBRARY for p in sorted((ROOT / pkg).rglob("*.py"))]
    assert len(files) > 100
    assert long_functions(files, MAX_LINES) == []


def test_no_cli_function_is_longer_than_60_lines() -> None:
    assert long_functions(sorted(CLI.glob("*.py")), MAX_CLI_LINES) == []


def test_the_cli_compares_no_robot_names() -> None:
    found = [hit for p in sorted(CLI.glob("*.py")) for hit in robot_name_comparisons(p)]
    assert found == []
