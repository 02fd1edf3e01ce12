"""The task registry: names resolved on first use, and a task added by another package's entry
point, run end to end by the CLI without editing robopfnn."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from robopfnn.errors import ConfigError
from sim import registry
from sim.task import Task

ROOT = Path(__file__).resolve().parents[2]

TOY_TASK = '''
"""A third-party task: the arm reaching among exactly one obstacle."""

from sim.arm.scenes import SceneConfig, scene_from_seed
from sim.arm.task import ArmReachTask


class OneObstacleReach(ArmReachTask):
    name = "one-obstacle-reach"

    def scene(self, seed, *, start_noise_rad=0.0):
        cfg = SceneConfig(n_obstacles=(1, 1), start_noise_rad=start_noise_rad)
        return scene_from_seed(self.robot, seed, cfg)
'''


def _install_toy(site: Path) -> None:
    """Install the toy package into ``site`` as an installer does: the module, and a
    ``.dist-info`` with its metadata and its entry point in the ``robopfnn.tasks`` group."""
    (site / "toyreach").mkdir(parents=True)
    (site / "toyreach" / "__init__.py").write_text("")
    (site / "toyreach" / "task.py").write_text(TOY_TASK)
    info = site / "toyreach-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: toyreach\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(
        f"[{registry.ENTRY_POINT_GROUP}]\ntoy-reach = toyreach.task:OneObstacleReach\n"
    )


def test_the_builtin_tasks_resolve_by_name() -> None:
    assert {"arm", "quadruped", "biped"} <= set(registry.task_names())
    for name in ("arm", "quadruped", "biped"):
        task = registry.task_for(name)
        assert isinstance(task, Task) and task.robot == name


def test_bad_names_and_targets_are_refused() -> None:
    with pytest.raises(ConfigError, match=r"no task for robot 'hexapod'; tasks exist for: arm"):
        registry.task_for("hexapod")
    with pytest.raises(ConfigError, match="is not 'module:factory'"):
        registry.resolve("sim.arm.task.ArmReachTask")
    with pytest.raises(ConfigError, match="does not import"):
        registry.resolve("sim.arm.task:NoSuchTask")
    registry.register("not-a-task", "sim.registry:task_names")
    try:
        with pytest.raises(ConfigError, match="made a tuple, not a Task"):
            registry.task_for("not-a-task")
    finally:
        registry._REGISTERED.pop("not-a-task")


@pytest.mark.timeout(300)
def test_a_task_installed_by_entry_point_runs_a_rollout(tmp_path: Path) -> None:
    site = tmp_path / "site"
    _install_toy(site)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(site), str(ROOT)])}
    listed = subprocess.run(
        [sys.executable, "-c", "import sim.registry as r; print(' '.join(r.task_names()))"],
        env=env, capture_output=True, text=True, check=True,
    )  # fmt: skip
    assert "toy-reach" in listed.stdout.split()
    out = tmp_path / "toy.json"
    run = subprocess.run(
        [sys.executable, "-m", "robopfnn", "rollout", "--robot", "toy-reach", "--seed", "5",
         "--expert", "--json", str(out)],
        env=env, capture_output=True, text=True, cwd=tmp_path, timeout=280,
    )  # fmt: skip
    assert run.returncode in (0, 1), run.stderr
    summary = json.loads(out.read_text())
    assert summary["obstacles"] == 1 and summary["controller"] == "expert"
    assert summary["seed"] == 5 and summary["steps"] > 0
    assert "rollout: goal" in run.stdout
    # and the same name is unknown without the package
    bare = subprocess.run(
        [sys.executable, "-m", "robopfnn", "rollout", "--robot", "toy-reach"],
        capture_output=True, text=True, cwd=ROOT,
    )  # fmt: skip
    assert bare.returncode == 2 and "invalid choice: 'toy-reach'" in bare.stderr
