"""A legged robot's base state on a rig: the physics plant's IMU against its trunk, the
OpenCR's registers against the plant, leg odometry against the simulated walk, and a short
deploy of the quadruped PFNN on the physics rig through the bus."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pytest

import models_xml
from hardware import opencr as oc
from hardware.bus import Bus
from hardware.mock_rig import MockRig, MockRigConfig
from hardware.mock_rig.opencr import VirtualOpenCR
from hardware.port import open_port
from hardware.servo_map import load_servo_map
from hardware.stream import StopReason, StreamConfig, Streamer
from robopfnn.command.command import Command
from robopfnn.command.watchdog import CommandWatchdog
from robopfnn.errors import ConfigError
from robopfnn.geometry import quat_to_rpy
from sim.deploy import CommandedTargetSource, PFNNTargetSource, judge_trajectory
from sim.legged.odometry import imu_odometry
from sim.legged.stand_up import StandUp
from sim.physics_rig import physics_plant
from sim.registry import task_for
from sim.rollout import run_episode

TASK = task_for("quadruped")
SEED = 1_000_000
# the streaming loop's software watchdog for the physics-rig deploys: a tick waits on the rig's
# reply, and the rig steps the physics first, so on a loaded two-core machine one tick took
# 0.67 s; the watchdog itself is tested in tests/hardware/test_stream.py
WATCHDOG_S = 5.0


def _walked_plant(steps: int = 40):
    """The physics plant of the scene, its trunk tilted and spinning a little, stepped."""
    plant = physics_plant(TASK.scene(SEED))
    d = plant.data
    d.qvel[3:6] = [0.4, -0.3, 0.8]  # free joint: body-frame angular velocity
    for _ in range(steps):
        mujoco.mj_step(plant.model, d)
    return plant


def test_the_plants_imu_is_its_trunk() -> None:
    plant = _walked_plant()
    d = plant.data
    r = plant.imu()
    assert np.array_equal(r.gyro, d.qvel[3:6])
    assert np.allclose(oc.rpy_to_quat(r.rpy) * np.sign(d.qpos[3]), d.qpos[3:7], atol=1e-12)
    # standing still on the floor: the accelerometer reads gravity's reaction, base frame
    rest = physics_plant(TASK.scene(SEED))
    for _ in range(1500):
        mujoco.mj_step(rest.model, rest.data)
    rot = rest.data.xmat[rest.model.jnt_bodyid[0]].reshape(3, 3)
    assert np.allclose(rest.imu().acc, rot.T @ [0, 0, 9.81], atol=0.1)


def test_the_opencr_registers_hold_the_plant_up_to_resolution() -> None:
    plant = _walked_plant()
    board = VirtualOpenCR(source=plant.imu)
    _, data = board.read(*oc.IMU_BLOCK)
    r, truth = oc.decode_imu_block(data), plant.imu()
    assert np.all(np.abs(r.gyro - truth.gyro) <= oc.GYRO_UNIT_RAD_S / 2 + 1e-12)
    assert np.all(np.abs(r.acc - truth.acc) <= oc.ACC_UNIT_M_S2 / 2 + 1e-12)
    assert np.all(np.abs(r.rpy - truth.rpy) <= oc.RPY_UNIT_RAD / 2 + 1e-12)


class _RegisterImu:
    """The simulated trunk through the OpenCR's registers (quantised as on the wire)."""

    def __init__(self, model: mujoco.MjModel) -> None:
        self.model = model
        self.data: mujoco.MjData | None = None

    def read(self) -> oc.ImuReading:
        assert self.data is not None
        d = self.data
        truth = oc.ImuReading(d.qvel[3:6].copy(), np.zeros(3), np.array(quat_to_rpy(d.qpos[3:7])))
        return oc.decode_imu_block(oc.encode_imu_block(truth))


def test_odometry_follows_the_simulated_walk() -> None:
    """The PFNN walks the scene in physics to its goal; the driver, fed the measured joints and
    the IMU's registers, matches the trunk: attitude and gyro to register resolution, the
    position within 10 % of the distance walked."""
    scene = TASK.scene(SEED)
    stage = TASK.stage(scene)
    policy = stage.pfnn()
    imu = _RegisterImu(stage.model)
    base = imu_odometry(stage, policy, imu)
    jnt = stage.model.actuator_trnid[:, 0]
    qa, va = stage.model.jnt_qposadr[jnt], stage.model.jnt_dofadr[jnt]
    worst = {"att": 0.0, "gyro": 0.0, "pos": 0.0, "z": 0.0}

    def hook(model: mujoco.MjModel, data: mujoco.MjData) -> None:
        imu.data = data
        b = base(data.qpos[qa].copy(), data.qvel[va].copy())
        dq = np.abs(np.dot(b.quat, data.qpos[3:7]))
        worst["att"] = max(worst["att"], 2 * np.arccos(min(1.0, dq)))
        worst["gyro"] = max(worst["gyro"], float(np.abs(b.gyro - data.qvel[3:6]).max()))
        worst["pos"] = max(worst["pos"], float(np.linalg.norm(b.position - data.qpos[0:3])))
        worst["z"] = max(worst["z"], abs(float(b.position[2] - data.qpos[2])))

    cfg = TASK.rollout_config(max_time_s=3.0)
    run_episode(scene, policy, cfg, stage=stage, on_frame=hook)
    walked = float(np.linalg.norm(base.trace[-1].position[:2] - base.trace[0].position[:2]))
    assert walked > 0.3
    assert worst["att"] < 1.5 * np.sqrt(3) * oc.RPY_UNIT_RAD
    assert worst["gyro"] <= oc.GYRO_UNIT_RAD_S / 2 + 1e-12
    # the simulated feet slip (their contact points move 7.5 cm/s on average while in
    # contact): 12.5 cm of the 2.31 m walked measured with the model that follows routes and
    # commands, 5.6 cm with the route-only one; an odometry that stood still would be off by
    # all of it
    assert worst["pos"] < 0.1 * walked
    # the height from the stance feet on the floor: their penetration and the band
    assert worst["z"] < 0.01


def _rig_deploy(scene: Any, slump_s: float = 0.0) -> tuple[Any, ...]:
    """A physics rig of ``scene`` with the OpenCR on its bus (the plant first left limp for
    ``slump_s``), the bus opened to it, and the shipped PFNN's deploy source with its stand-up:
    ``(plant, rig, bus, stage, base state, stand-up, source)``."""
    plant = physics_plant(scene)
    if slump_s:
        plant.advance(slump_s)  # as a rig stands before deploy starts: servos limp, it slumps
    servo_map = load_servo_map(models_xml.servos_toml("quadruped"))
    rig = MockRig.from_servo_map(servo_map, MockRigConfig(baudrate=servo_map.baudrate),
                                 plant=plant, devices=[VirtualOpenCR(source=plant.imu)])
    rig.start()
    stage = TASK.stage(scene)
    policy = stage.pfnn()
    base = imu_odometry(stage, policy)
    stand = StandUp(np.asarray(scene.q_start), 0.02)
    source = PFNNTargetSource(stage, policy, base_state=base, stand_up=stand)
    bus = Bus(open_port(rig.port_path, servo_map.baudrate, 20.0), servo_map)
    return plant, rig, bus, stage, base, stand, source


def test_a_short_legged_deploy_on_the_physics_rig(tmp_path: Path) -> None:
    """The quadruped PFNN through dynamixel-sdk, the streaming loop and the OpenCR's IMU on
    the bus of a physics rig: it walks, its estimate follows the simulated trunk."""
    scene = TASK.scene(SEED)
    plant, rig, bus, stage, base, stand, source = _rig_deploy(scene, slump_s=3.0)
    slumped = plant.base_pose()[0][2]
    try:
        bus.verify()
        base.imu = oc.OpenCRImu(bus)
        base.imu.verify()
        limits = bus.configure()
        cfg = StreamConfig(rate_hz=50, max_step_rad=0.12, max_ticks=stand.ticks + 100,
                           watchdog_s=WATCHDOG_S)
        streamer = Streamer(bus, cfg, tmp_path / "log.csv", limits)
        result = streamer.run(source)
        true = plant.base_pose()[0]
    finally:
        bus.close()
        rig.close()
    assert result.reason is StopReason.MAX_TICKS and result.torque_off_failed == ()
    assert len(base.trace) == len(source.q_trace) == 100  # the walk's ticks: after standing up
    start = base.trace[0].position
    # up from the slump: the task's judge on the deploy's joints and base sees no fall (begun
    # from the slump, the PFNN walked crouched, its knees on the floor: 570 of 1,400 ticks)
    verdict = judge_trajectory(scene, np.array(source.q_trace),
                            np.array([np.r_[b.position, b.quat] for b in base.trace]))
    assert verdict["fall_ticks"] == 0
    assert slumped < 0.75 * stage.standing_z < true[2]
    assert np.linalg.norm(true[:2] - start[:2]) > 0.1  # it walked
    assert np.linalg.norm(base.trace[-1].position[:2] - true[:2]) < 0.1
    # the height comes from the feet on the floor, not from the scene's start height
    assert abs(base.trace[-1].position[2] - true[2]) < 0.015


def test_stand_up_ramps_to_the_start_pose_then_hands_over() -> None:
    q0, q1 = np.zeros(3), np.array([0.5, -1.0, 0.2])
    stand = StandUp(q1, dt=0.02, ramp_s=0.2, hold_s=0.1)
    assert stand.ticks == 15
    out = [stand(q0 + 0.01 * k) for k in range(16)]  # the measured pose moves: ignored
    ramp = np.array(out[:10])
    u = (ramp - q0) / (q1 - q0)
    assert np.all(np.diff(u, axis=0) > 0) and np.allclose(u[:, 0], u[:, 1])  # one smoothstep
    np.testing.assert_allclose(ramp[-1], q1)
    assert all(np.array_equal(o, q1) for o in out[10:15]) and out[15] is None and stand.done
    # smooth: the first and the last steps are the smallest
    steps = np.abs(np.diff(np.vstack([q0, ramp]), axis=0))[:, 0]
    assert steps[0] < steps[4] and steps[-1] < steps[4]
    with pytest.raises(ConfigError):
        StandUp(q1, dt=0.0)


def test_the_floor_height_is_the_scenes_plane_and_unknown_on_terrain() -> None:
    from dataclasses import replace

    from sim.legged.odometry import floor_height
    from sim.legged.task import LeggedWalkTask

    assert floor_height(TASK.stage(TASK.scene(SEED)).model) == 0.0
    rough = LeggedWalkTask(
        "quadruped", replace(TASK.scene_config, terrain_amplitude_m=0.02)
    )
    assert floor_height(rough.stage(rough.scene(SEED)).model) is None


def test_the_goal_verdict_names_what_touched_the_floor_in_a_fall() -> None:
    """A base estimate sunk into the floor: every tick a fall, the trunk among the geoms."""
    scene = TASK.scene(SEED)
    q = np.tile(np.asarray(scene.q_start), (3, 1))
    base = np.tile(np.r_[scene.start[0], scene.start[1], 0.02, 1.0, 0.0, 0.0, 0.0], (3, 1))
    verdict = judge_trajectory(scene, q, base)
    assert verdict["fall_ticks"] == 3 and verdict["first_fall_tick"] == 0
    assert verdict["fall_floor_geoms"].get("trunk") == 3 and not verdict["success"]


class _SilentAfter:
    """Speaks ``cmd`` until ``quiet_s`` into the walk, then nothing (a gamepad unplugged)."""

    def __init__(self, cmd: Command, quiet_s: float) -> None:
        self.cmd, self.quiet_s = cmd, quiet_s

    def poll(self, t_s: float) -> Command | None:
        return self.cmd if t_s < self.quiet_s else None

    def finished(self, t_s: float) -> bool:
        return False


def test_a_silent_command_source_stops_the_robot_on_the_physics_rig(tmp_path: Path) -> None:
    """Steered forward by commands through the bus of a physics rig, the quadruped walks; its
    source goes silent, 0.3 s later the watchdog's stop reaches the PFNN's trajectory input and
    the trunk comes to rest, standing."""
    scene = TASK.command_scene(0)
    plant, rig, bus, stage, base, stand, inner = _rig_deploy(scene)
    source = CommandedTargetSource(inner, _SilentAfter(Command(0.15, 0.0, 0.0), 2.0),
                                   CommandWatchdog(0.3), 0.02)
    where: list[np.ndarray] = []

    def traced(q: np.ndarray, dq: np.ndarray) -> np.ndarray | None:
        where.append(plant.base_pose()[0].copy())
        return source(q, dq)

    try:
        bus.verify()
        base.imu = oc.OpenCRImu(bus)
        limits = bus.configure()
        cfg = StreamConfig(rate_hz=50, max_step_rad=0.12, max_ticks=stand.ticks + 225,
                           watchdog_s=WATCHDOG_S)
        result = Streamer(bus, cfg, tmp_path / "log.csv", limits).run(traced)
    finally:
        bus.close()
        rig.close()
    assert result.reason is StopReason.MAX_TICKS
    assert source.watchdog.trips == 1
    times = [t for t, _ in source.command_log]
    assert times[0] == 0.0 and times[-1] == pytest.approx(1.98 + 0.3)  # 0.3 s after the last
    assert source.command_log[-1][1].stop
    xy = np.array(where)[stand.ticks :, :2]
    walked = np.linalg.norm(xy[100] - xy[0])  # the first 2 s, commanded at 0.15 m/s
    after = np.linalg.norm(xy[-1] - xy[-50])  # the last second, stopped
    assert walked > 0.05 and after < 0.5 * walked  # from a stand, the blend ramps up
    assert np.array(where)[-1][2] > 0.75 * stage.standing_z  # standing


class _HeldAt:
    """A base state held still at ``position``, stating a stop margin."""

    def __init__(self, position: np.ndarray, quat: np.ndarray, stop_margin_m: float) -> None:
        from sim.deploy import BaseState

        self.state = BaseState(np.asarray(position, float), np.asarray(quat, float),
                               np.zeros(3), np.zeros(3))  # fmt: skip
        self.stop_margin_m = stop_margin_m

    def __call__(self, q: np.ndarray, dq: np.ndarray) -> Any:
        return self.state


@pytest.mark.parametrize(("away_m", "margin_m", "stops"),
                         [(0.12, 0.0, True), (0.12, 0.02, True), (0.12, 0.05, False),
                          (0.05, 1.0, True)])  # fmt: skip
def test_a_deploy_stops_inside_the_tolerance_by_its_estimators_margin(
    away_m: float, margin_m: float, stops: bool
) -> None:
    """The trunk estimated 12 cm from the goal: inside the 15 cm tolerance, so a deploy on an
    estimate with no margin (or 2 cm) has arrived; one whose estimator states 5 cm walks on.
    A margin larger than the tolerance is held to half of it: 5 cm away has arrived."""
    scene = TASK.scene(SEED)
    stage = TASK.stage(scene)
    model = stage.model
    goal = np.asarray(scene.goal[:2], float)
    start = np.array(model.qpos0[0:3])
    away = (start[:2] - goal) / np.linalg.norm(start[:2] - goal)
    base = _HeldAt(np.r_[goal + away_m * away, start[2]], model.qpos0[3:7], margin_m)
    source = PFNNTargetSource(stage, stage.pfnn(), base_state=base)
    q = np.asarray(scene.q_start, float)
    assert (source(q, np.zeros_like(q)) is None) == stops
