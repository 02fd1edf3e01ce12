"""What both hardware-in-the-loop benches run, each command in its own process as a user runs
it: ``robopfnn rollout`` for a scene, and ``robopfnn mock-rig --physics`` on that scene with
``robopfnn deploy`` streaming to its pty. The benches pick what they report from the JSON.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

CLI = [sys.executable, "-m", "robopfnn"]


def rollout(robot: str, seed: int, out: Path) -> dict[str, Any]:
    """``robopfnn rollout --robot robot --seed seed``'s JSON summary."""
    path = out / f"rollout_{seed}.json"
    proc = subprocess.run([*CLI, "rollout", "--robot", robot, "--seed", str(seed),
                           "--json", str(path)], capture_output=True, text=True, timeout=300)
    if not path.exists():
        raise RuntimeError(f"rollout {seed} failed: {proc.stderr[-500:]}")
    return dict(json.loads(path.read_text()))


def deploy_on_rig(robot: str, seed: int, out: Path, rig_args: list[str],
                  deploy_args: list[str], timeout_s: float) -> tuple[dict[str, Any], int, float]:
    """Deploy to a physics rig of scene ``seed``: (deploy's JSON summary, its exit code, its
    wall time [s]). ``rig_args`` and ``deploy_args`` go after each command's own flags."""
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    rig = subprocess.Popen([*CLI, "mock-rig", "--robot", robot, "--physics", "--scene-seed",
                            str(seed), *rig_args], stdout=subprocess.PIPE,
                           stderr=subprocess.DEVNULL, text=True, env=env)
    try:
        assert rig.stdout is not None
        pty = rig.stdout.readline().strip()
        if not pty:
            raise RuntimeError(f"mock-rig {seed} printed no port")
        log = out / f"deploy_{seed}.csv"
        t0 = time.monotonic()
        proc = subprocess.run([*CLI, "deploy", "--robot", robot, "--port", pty, "--scene-seed",
                               str(seed), "--log", str(log), *deploy_args],
                              capture_output=True, text=True, timeout=timeout_s, env=env)
        wall = time.monotonic() - t0
    finally:
        rig.terminate()
        rig.wait(timeout=30)
    summary_path = log.with_suffix(".json")
    if not summary_path.exists():
        raise RuntimeError(f"deploy {seed} wrote no summary: {proc.stderr[-800:]}")
    return dict(json.loads(summary_path.read_text())), proc.returncode, wall


def cpu_model() -> str:
    """The CPU's model name (Linux), else what :mod:`platform` knows."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine() -> dict[str, Any]:
    """The machine a bench ran on."""
    return {"platform": platform.platform(), "python": platform.python_version(),
            "cpus": os.cpu_count(), "processor": platform.processor()}
