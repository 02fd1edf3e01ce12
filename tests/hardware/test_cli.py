"""The hardware commands as a user runs them: subprocesses, a real pty, the stock SDK."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from dynamixel_sdk import COMM_SUCCESS, PacketHandler, PortHandler

from hardware.control_table import Reg
from hardware.log import load_log
from hardware.mock_rig import MockRig
from hardware.servo_map import ServoMap, load_servo_map

CLI = [sys.executable, "-m", "robopfnn"]


@pytest.fixture
def rig_process() -> Iterator[tuple[subprocess.Popen[str], str]]:
    proc = subprocess.Popen([*CLI, "mock-rig", "--robot", "arm"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    port = proc.stdout.readline().strip()
    yield proc, port
    if proc.poll() is None:
        proc.kill()
        proc.wait()


def test_mock_rig_command_serves_any_client_until_sigterm(
        rig_process: tuple[subprocess.Popen[str], str], arm_map: ServoMap) -> None:
    proc, port_path = rig_process
    assert port_path.startswith("/dev/")
    port = PortHandler(port_path)
    assert port.openPort() and port.setBaudRate(arm_map.baudrate)
    ph = PacketHandler(2.0)
    numbers = {1020: "XM430-W350", 1060: "XL430-W250", 1200: "XL330-M288"}
    for s in arm_map.servos:
        number, result, error = ph.ping(port, s.id)
        assert (result, error) == (COMM_SUCCESS, 0) and numbers[number] == s.model
    port.closePort()
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=10) == 0


def test_scan_lists_and_checks_servos(rig_process: tuple[subprocess.Popen[str], str]) -> None:
    _, port = rig_process
    out = subprocess.run([*CLI, "scan", "--port", port, "--robot", "arm"], capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    rows = [line.split() for line in out.stdout.splitlines()[1:8]]
    assert [r[0] for r in rows] == [str(i) for i in range(11, 18)]
    assert rows[0][1] == "XM430-W350" and rows[-1][1] == "XL330-M288"
    assert "all 7 servos of 'arm' match servos.toml" in out.stdout
    wrong = subprocess.run([*CLI, "scan", "--port", port, "--baud", "57600"],
                           capture_output=True, text=True, timeout=60)
    assert wrong.returncode == 2 and "no servo answered" in wrong.stderr
    assert "--find-baud" in wrong.stderr and "latency timer" in wrong.stderr
    find = subprocess.run([*CLI, "scan", "--port", port, "--find-baud"], capture_output=True,
                          text=True, timeout=120)
    assert find.returncode == 0, find.stderr
    lines = dict(line.strip().split(" baud: ") for line in find.stdout.splitlines())
    assert lines["1000000"] == "11, 12, 13, 14, 15, 16, 17"
    assert lines["57600"] == lines["4000000"] == "no servo"


def test_missing_port_says_what_to_check(tmp_path: Path) -> None:
    out = subprocess.run([*CLI, "scan", "--port", str(tmp_path / "ttyUSB7")],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2
    assert "does not exist: is the U2D2/USB adapter plugged in?" in out.stderr


def test_calibrate_writes_zero_offsets(rig_process: tuple[subprocess.Popen[str], str],
                                       tmp_path: Path) -> None:
    _, port = rig_process
    pose = tmp_path / "pose.json"
    pose.write_text(json.dumps({"shoulder_pan": 0.1, "elbow": 0.1}))
    out_toml = tmp_path / "servos.toml"
    out = subprocess.run([*CLI, "calibrate", "--robot", "arm", "--port", port, "--pose",
                          str(pose), "--out", str(out_toml), "--yes"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    new = load_servo_map(out_toml)
    # The rig's servos sit at the old zero offsets (2048); that position now reads 0.1 rad.
    assert new.by_joint("shoulder_pan").zero_offset == 2048 - 65
    assert new.by_joint("elbow").zero_offset == 2048 + 65  # direction -1
    assert new.by_joint("wrist_roll").zero_offset == 2048


def _trajectory(path: Path, servo_map: ServoMap, seconds: float) -> None:
    t = np.arange(0, seconds, 0.01)
    q = 0.2 * np.sin(2 * np.pi * 0.5 * t)[:, None] * np.ones(len(servo_map.servos))
    q = np.clip(q, servo_map.lower, servo_map.upper)
    np.savez(path, q=q, t_s=t, joint_names=np.array(servo_map.joint_names))


def test_deploy_dry_run_writes_log_plot_summary(arm_map: ServoMap, tmp_path: Path) -> None:
    traj = tmp_path / "traj.npz"
    _trajectory(traj, arm_map, 0.5)
    log_path = tmp_path / "run" / "log.csv"
    out = subprocess.run([*CLI, "deploy", "--robot", "arm", "--dry-run", "--trajectory",
                          str(traj), "--log", str(log_path)], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    summary = json.loads(log_path.with_suffix(".json").read_text())
    assert summary["reason"] == "done" and summary["ticks"] == 50
    assert log_path.with_suffix(".png").stat().st_size > 10_000
    lg = load_log(log_path)
    assert lg.q_meas.shape == (50, 7) and lg.valid.all()


def _wait_rows(path: Path, rows: int, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if path.exists() and len(path.read_text().splitlines()) > rows + 2:
            return
        time.sleep(0.05)
    raise AssertionError(f"{path} never reached {rows} rows")


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL], ids=["sigterm", "sigkill"])
def test_deploy_stopped_by_signal_leaves_rig_safe(
        sig: signal.Signals, arm_map: ServoMap, make_rig: Callable[..., MockRig],
        tmp_path: Path) -> None:
    rig = make_rig(arm_map)
    traj = tmp_path / "traj.npz"
    _trajectory(traj, arm_map, 30.0)
    log_path = tmp_path / "log.csv"
    proc = subprocess.Popen([*CLI, "deploy", "--robot", "arm", "--port", rig.port_path,
                             "--trajectory", str(traj), "--log", str(log_path),
                             "--latency-ms", "15"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        _wait_rows(log_path, 30)
        assert [rig.register(i, Reg.TORQUE_ENABLE) for i in arm_map.ids] == [1] * 7
        proc.send_signal(sig)
        rc = proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    lg = load_log(log_path)
    assert len(lg.tick) >= 30
    if sig is signal.SIGTERM:
        assert rc == 1 and lg.meta["end"]["reason"] == "signal"
        assert [rig.register(i, Reg.TORQUE_ENABLE) for i in arm_map.ids] == [0] * 7
    else:
        # Killed outright: no cleanup ran, but the Bus Watchdog (100 ms) stops every servo.
        assert rc == -signal.SIGKILL and "end" not in lg.meta
        time.sleep(0.3)
        assert [rig.register(i, Reg.BUS_WATCHDOG) for i in arm_map.ids] == [-1] * 7
        before = [rig.position(i) for i in arm_map.ids]
        time.sleep(0.1)
        assert [rig.position(i) for i in arm_map.ids] == before


def test_deploy_goal_feeds_measured_state_back(arm_map: ServoMap, tmp_path: Path,
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    """``--goal`` goes through the task's deploy source (``Task.deploy_source``) on the scene
    of the goal; a stand-in closed-loop source (a proportional step toward the scene's goal
    posture, done when the *measured* pose is there) proves the measured servo state reaches it
    every tick, and the summary's verdict, judged from the measured joints, says the goal was
    reached."""
    from robopfnn.cli import main
    from sim.arm.goals import scene_for_goal
    from sim.arm.task import ArmReachTask

    scene = scene_for_goal("arm", [0.2, 0.1, 0.3], obstacles=2, seed=4)
    q_goal = np.asarray(scene.q_goal)
    calls: dict[str, object] = {}

    def fake_source(
        task: ArmReachTask, stage: Any, model_path: Path | None, *, dry_run: bool = False
    ) -> Callable[[np.ndarray, np.ndarray], np.ndarray | None]:
        calls.update(robot=task.robot, goal=list(stage.scene.goal),
                     obstacles=len(stage.scene.obstacles), seed=stage.scene.seed)

        def source(q: np.ndarray, dq: np.ndarray) -> np.ndarray | None:
            if np.abs(q - q_goal).max() < 0.005:
                return None
            return q + 0.5 * (q_goal - q)

        return source

    monkeypatch.setattr(ArmReachTask, "deploy_source", fake_source)
    log_path = tmp_path / "log.csv"
    rc = main(["deploy", "--robot", "arm", "--dry-run", "--goal", "0.2,0.1,0.3", "--obstacles",
               "2", "--seed", "4", "--log", str(log_path), "--max-seconds", "5"])
    assert rc == 0
    assert calls == {"robot": "arm", "goal": [0.2, 0.1, 0.3], "obstacles": 2, "seed": 4}
    lg = load_log(log_path)
    assert lg.meta["end"]["reason"] == "done" and 5 < len(lg.tick) < 500
    np.testing.assert_allclose(lg.q_meas[-1], q_goal, atol=0.01)
    summary = json.loads(log_path.with_suffix(".json").read_text())
    assert summary["reached"] is True and summary["final_error_m"] < 0.02
    assert summary["goal_verdict"]["obstacles"] == 2


def test_deploy_without_sim_seam_points_to_trajectory(monkeypatch: pytest.MonkeyPatch,
                                                      tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]
                                                      ) -> None:
    from robopfnn.cli import main

    monkeypatch.setitem(sys.modules, "sim.deploy", None)  # import fails
    rc = main(["deploy", "--robot", "arm", "--dry-run", "--goal", "0.2,0.1,0.3", "--log",
               str(tmp_path / "log.csv")])
    assert rc == 2
    assert "(sim.deploy) is unavailable" in capsys.readouterr().err


def test_deploy_dry_run_with_fault_exits_nonzero(arm_map: ServoMap, tmp_path: Path) -> None:
    from robopfnn.cli import main

    traj = tmp_path / "traj.npz"
    _trajectory(traj, arm_map, 5.0)
    log_path = tmp_path / "log.csv"
    rc = main(["deploy", "--robot", "arm", "--dry-run", "--trajectory", str(traj), "--fault",
               "silent:13@150", "--log", str(log_path), "--latency-ms", "4"])
    assert rc == 1
    summary = json.loads(log_path.with_suffix(".json").read_text())
    assert summary["reason"] == "not_responding" and "[13]" in summary["message"]
    assert summary["torque_off_failed"] == [13]
