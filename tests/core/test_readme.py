"""The README's quick start stays true: CI runs exactly its test command."""

from __future__ import annotations

import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def _quick_start_commands() -> list[str]:
    text = (REPO / "README.md").read_text()
    block = re.search(r"## Quick start.*?```bash\n(.*?)```", text, re.S)
    assert block, "README has no bash block under '## Quick start'"
    return [ln for ln in block.group(1).splitlines() if ln.strip() and not ln.startswith("#")]


def test_quick_start_is_two_commands_and_ci_runs_its_test_command() -> None:
    main_job, tests = _quick_start_commands()
    assert "robopfnn " in main_job
    test_command = tests.split("&&")[-1].strip()
    assert "pytest" in test_command
    ci = [ln.strip() for ln in (REPO / ".ci" / "run").read_text().splitlines()]
    assert test_command in ci, f"{test_command!r} not run by .ci/run"
    # and it installs what CI installs: the exact versions of the constraints file
    setup = tests.split("&&")[0].split()
    assert setup[:2] == ["pip", "install"] and "-c" in setup, setup
    assert (REPO / setup[setup.index("-c") + 1]).is_file()
    installs = [ln.split()[5:] for ln in ci if ln.startswith("python -m pip install -q ")]
    assert setup[2:] in installs, f"{' '.join(setup)!r} is not how .ci/run installs"


def test_library_names_the_readme_gives_import() -> None:
    """Every dotted ``robopfnn.module.name`` in the README resolves, by its real module."""
    import importlib

    text = (REPO / "README.md").read_text()
    # module.name pairs (two parts after robopfnn; `robopfnn.json` is a file name)
    names = set(re.findall(r"`(robopfnn(?:\.[a-z_]+){2,})[.(`/]", text))
    assert {"robopfnn.motion.bvh.read_bvh", "robopfnn.motion.clip.load_clip"} <= names, names
    for dotted in sorted(names):
        parts = dotted.split(".")
        for cut in range(len(parts), 0, -1):
            try:
                obj: object = importlib.import_module(".".join(parts[:cut]))
            except ModuleNotFoundError:
                continue
            for attr in parts[cut:]:
                obj = getattr(obj, attr)
            break
        else:
            raise AssertionError(f"{dotted} does not import")
