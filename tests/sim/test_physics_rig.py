"""The MuJoCo plant of the mock rig (sim.physics_rig) against sim.env.Env and statics, and one
hardware-in-the-loop run end to end: ``mock-rig --physics`` and ``deploy`` as a user runs them."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

from hardware.mock_rig import PlantCommand
from sim.env import Env, EnvConfig
from sim.physics_rig import PhysicsPlant, bare_scene, physics_plant
from sim.registry import task_for
from sim.scene import compile_scene

CLI = [sys.executable, "-m", "robopfnn"]


def _command(plant: PhysicsPlant, q: np.ndarray, *, on: bool = True, scale: float = 1.0,
             limit: float | None = None) -> PlantCommand:
    n = len(plant.joint_names)
    lim = np.abs(plant.force0).max(axis=1) if limit is None else np.full(n, limit)
    return PlantCommand(np.asarray(q, float), np.full(n, on), np.full(n, scale), lim)


def test_factory_settings_are_the_rollout_physics() -> None:
    """Torque on, factory gain, stall-torque limit: step for step the physics of Env."""
    scene = task_for("arm").scene(1_000_000)
    plant = physics_plant(scene)
    env = Env(compile_scene(scene), EnvConfig(control_period_s=0.04))
    env.reset(np.asarray(scene.q_start))
    target = np.asarray(scene.q_start) + np.array([0.3, -0.2, 0.2, 0.1, -0.2, 0.1, 0.2])
    for _ in range(10):
        env.step(target)
        plant.command(_command(plant, target))
        plant.advance(0.04)
    s = plant.state()
    np.testing.assert_allclose(s.position_rad, env.state().q, atol=1e-9)
    np.testing.assert_allclose(s.velocity_rad_s, env.state().dq, atol=1e-7)
    np.testing.assert_allclose(s.torque_nm, env.data.actuator_force, atol=1e-7)


def _gravity_torque(plant: PhysicsPlant, q: np.ndarray) -> np.ndarray:
    d = mujoco.MjData(plant.model)
    d.qpos[plant.qpos_adr] = q
    mujoco.mj_forward(plant.model, d)
    return d.qfrc_bias[plant.dof_adr].copy()


def test_gain_scale_sets_the_static_sag() -> None:
    """A P-only position loop sags by gravity torque / stiffness: half the P gain, twice the
    sag (shoulder lift, held out level, where gravity loads it most)."""
    q = np.array([0.0, 1.2, -1.0, 0.0, 0.0, 0.0, 0.5])
    sags = []
    for scale in (1.0, 0.5):
        plant = PhysicsPlant(compile_scene(bare_scene("arm")), q)
        plant.command(_command(plant, q, scale=scale))
        plant.advance(3.0)
        sags.append(q[1] - plant.state().position_rad[1])
    tau_g = _gravity_torque(plant, q)[1]
    kp = plant.kp0[1]
    assert sags[0] == pytest.approx(tau_g / kp, rel=0.15)
    assert sags[1] == pytest.approx(2 * sags[0], rel=0.15)


def test_torque_off_is_limp_and_the_limit_caps_torque() -> None:
    q = np.array([0.0, 1.2, -1.0, 0.0, 0.0, 0.0, 0.5])
    plant = PhysicsPlant(compile_scene(bare_scene("arm")), q)
    plant.command(_command(plant, q, on=False))
    plant.advance(0.3)
    s = plant.state()
    assert np.all(s.torque_nm == 0.0)
    assert s.position_rad[1] - q[1] > 0.05  # the arm falls under its weight
    plant = PhysicsPlant(compile_scene(bare_scene("arm")), q)
    plant.command(_command(plant, q + 0.5, limit=0.1))
    for _ in range(20):
        plant.advance(0.01)
        assert np.abs(plant.state().torque_nm).max() <= 0.1 + 1e-12


def test_a_floating_base_remembers_where_the_servos_let_go() -> None:
    """The truth of a legged deploy is the pose the robot was held in when deploy turned the
    servos off at its end, not where it lies once it has slumped."""
    plant = physics_plant(bare_scene("quadruped"))
    q = plant.state().position_rad
    assert plant.release_pose is None
    plant.command(_command(plant, q))
    plant.advance(1.0)  # standing, held
    held = plant.base_pose()
    plant.command(_command(plant, q, on=False))
    plant.advance(1.0)  # slumped
    pos, quat = plant.release_pose  # type: ignore[misc]
    np.testing.assert_array_equal(pos, held[0])
    np.testing.assert_array_equal(quat, held[1])
    assert plant.base_pose()[0][2] < pos[2] - 0.02
    plant.command(_command(plant, q, on=False))  # still off: no new release
    np.testing.assert_array_equal(plant.release_pose[0], held[0])  # type: ignore[index]


def test_time_advances_in_whole_steps_and_carries_the_rest() -> None:
    plant = physics_plant(bare_scene("arm"))
    ts = float(plant.model.opt.timestep)
    plant.command(_command(plant, plant.state().position_rad))
    for _ in range(10):
        plant.advance(0.3 * ts)
    assert plant.time_s == pytest.approx(3 * ts)


def test_deploy_against_the_physics_rig_end_to_end(tmp_path: Path) -> None:
    """One held-out scene: rig and deploy in their own processes over a pty, the deploy's
    verdict judged from the measured joints."""
    seed = "1000001"
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    rig = subprocess.Popen([*CLI, "mock-rig", "--robot", "arm", "--physics", "--scene-seed",
                            seed], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                           env=env)
    try:
        assert rig.stdout is not None
        pty = rig.stdout.readline().strip()
        assert pty.startswith("/dev/"), rig.stderr.read() if rig.stderr else ""
        log = tmp_path / "run.csv"
        out = subprocess.run([*CLI, "deploy", "--robot", "arm", "--port", pty, "--scene-seed",
                              seed, "--max-seconds", "10", "--log", str(log)],
                             capture_output=True, text=True, timeout=120, env=env)
    finally:
        rig.terminate()
        rig.wait(timeout=30)
    assert out.returncode == 0, out.stdout + out.stderr
    first = json.loads(out.stdout.splitlines()[0])
    assert first["reason"] == "done" and first["reached"] is True
    assert first["final_error_m"] < 0.02
    assert "deploy: goal reached, final error" in out.stdout
    summary = json.loads(log.with_suffix(".json").read_text())
    verdict = summary["goal_verdict"]
    assert verdict["success"] and verdict["obstacle_contact_ticks"] == 0
    assert verdict["scene_seed"] == int(seed) and verdict["obstacles"] >= 3
