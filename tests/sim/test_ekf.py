"""The legged base's Kalman filter (sim.legged.ekf): its models against finite differences,
the filter against analytic cases (a standing robot, a constant walk with known truth), and
against the trunk of a PFNN walk in rollout physics beside leg odometry."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import mujoco
import numpy as np
import pytest

from hardware import opencr as oc
from hardware.control_table import RAD_S_PER_VELOCITY_UNIT, TICKS_PER_REV
from robopfnn.errors import ConfigError
from robopfnn.geometry import quat_to_rpy, rpy_to_quat
from sim.legged import ekf as E
from sim.legged.odometry import ImuBaseState, ImuLegOdometry, imu_odometry
from sim.legged.task import LeggedWalkTask
from sim.registry import task_for
from sim.rollout import run_episode

GRAVITY = np.array([0.0, 0.0, -9.81])


def _random_state(rng: np.random.Generator, n_feet: int = 3) -> E.EkfState:
    return E.EkfState(
        position=rng.normal(0, 1, 3),
        velocity=rng.normal(0, 0.5, 3),
        rotation=E.so3_exp(rng.normal(0, 1, 3)),
        acc_bias=rng.normal(0, 0.2, 3),
        gyro_bias=rng.normal(0, 0.05, 3),
        feet=rng.normal(0, 0.3, (n_feet, 3)),
    )


def test_so3_maps_and_the_error_state_round_trip() -> None:
    rng = np.random.default_rng(0)
    for _ in range(20):
        w = rng.normal(0, 1, 3)
        assert np.allclose(E.so3_log(E.so3_exp(w)), w, atol=1e-9) or np.linalg.norm(w) > np.pi
        d = 1e-6 * rng.normal(0, 1, 3)
        lhs = E.so3_exp(w + d)
        rhs = E.so3_exp(w) @ E.so3_exp(E.so3_right_jacobian(w) @ d)
        assert np.abs(lhs - rhs).max() < 1e-11
        jinv = E.so3_right_jacobian_inv(w)
        assert np.allclose(jinv @ E.so3_right_jacobian(w), np.eye(3), atol=1e-9)
    x = _random_state(rng)
    dx = rng.normal(0, 0.1, x.dim)
    assert np.allclose(E.boxminus(E.boxplus(x, dx), x), dx, atol=1e-12)


def _fd_columns(f: Any, x: E.EkfState, eps: float = 1e-6) -> np.ndarray:
    """Central differences of ``f(boxplus(x, dx))`` (a vector) over the error coordinates."""
    cols = []
    for j in range(x.dim):
        e = np.zeros(x.dim)
        e[j] = eps
        cols.append((f(E.boxplus(x, e)) - f(E.boxplus(x, -e))) / (2 * eps))
    return np.array(cols).T


def _process_error(x: E.EkfState, gyro: np.ndarray, acc: np.ndarray, dt: float) -> float:
    """Largest gap between :func:`process_jacobian` and the finite differences."""
    nominal = E.propagate(x, gyro, acc, dt, GRAVITY)
    fd = _fd_columns(lambda y: E.boxminus(E.propagate(y, gyro, acc, dt, GRAVITY), nominal), x)
    return float(np.abs(E.process_jacobian(x, gyro, acc, dt) - fd).max())


def _measurement_error(x: E.EkfState, m: E.Measurement) -> float:
    """Largest gap between :func:`measure`'s Jacobian and the finite differences of ``h``."""
    _, H = E.measure(x, m)
    fd = _fd_columns(lambda y: -E.measure(y, m)[0], x)  # h = z - y
    return float(np.abs(H - fd).max())


def test_the_process_jacobian_is_the_models_by_finite_differences() -> None:
    rng = np.random.default_rng(1)
    for _ in range(5):
        gyro, acc = rng.normal(0, 2, 3), rng.normal(0, 5, 3) + np.array([0, 0, 9.81])
        assert _process_error(_random_state(rng), gyro, acc, 0.02) < 1e-7


def test_the_measurement_jacobian_is_the_models_by_finite_differences() -> None:
    """Kinematics of two stance feet, their heights and the IMU's attitude (away from the
    estimate, where ``J_r^-1`` differs from the identity)."""
    rng = np.random.default_rng(2)
    for _ in range(5):
        x = _random_state(rng)
        m = E.Measurement(np.array([0, 2]), rng.normal(0, 0.3, (3, 3)), rng.normal(0, 0.1, 3),
                          x.rotation @ E.so3_exp(rng.normal(0, 0.3, 3)))  # fmt: skip
        assert E.measure(x, m)[1].shape == (3 * 2 + 2 + 3, x.dim)
        assert _measurement_error(x, m) < 1e-7


def _walk(ekf: E.LegEkf, ticks: int, v_true: np.ndarray, dt: float = 0.02,
          step_ticks: int = 10) -> np.ndarray:  # fmt: skip
    """A synthetic walk: the base at constant velocity ``v_true``, level, three feet on the
    floor, each in turn in the air for half of ``step_ticks`` and put down as far ahead as
    the base goes in a cycle; the IMU reads gravity's reaction and no turn, the kinematics
    are exact. The filter's position errors ``(T, 3)`` [m]."""
    feet = np.array([[0.1, 0.1, 0.0], [0.1, -0.1, 0.0], [-0.1, 0.0, 0.0]])
    r = np.array([0.0, 0.0, 0.2])
    truth = []
    swing = -1
    for k in range(ticks):
        stance = np.ones(3, bool)
        if k % step_ticks == 0:
            swing = (swing + 1) % 3
            feet[swing] += v_true * dt * step_ticks * 3
        stance[swing] = (k % step_ticks) >= step_ticks // 2
        if k:
            r = r + v_true * dt
            ekf.predict(np.zeros(3), -GRAVITY, dt, E.slip_std(ekf.noise, stance, None))
        if (k % step_ticks) == step_ticks // 2:
            ekf.touchdown(swing, feet[swing] - r)
        floor = np.zeros(3)
        ekf.correct(E.Measurement(np.flatnonzero(stance), feet - r, floor, np.eye(3)))
        truth.append(ekf.x.position - r)
    return np.array(truth)


def _filter(velocity: float = 0.0) -> E.LegEkf:
    noise = E.EkfNoise()
    x = E.EkfState(np.array([0.0, 0.0, 0.2]), np.array([velocity, 0, 0]), np.eye(3),
                   np.zeros(3), np.zeros(3), np.array([[0.1, 0.1, 0.0], [0.1, -0.1, 0.0],
                                                       [-0.1, 0.0, 0.0]]))  # fmt: skip
    P = E.initial_covariance(3, noise)
    P[E.N_BASE :, E.N_BASE :] = 1e-8 * np.eye(9)  # the feet start where they are
    return E.LegEkf(x, P, noise, GRAVITY)


def test_a_standing_robot_stays_put() -> None:
    ekf = _filter()
    _walk(ekf, 200, np.zeros(3))
    assert np.abs(ekf.x.position - [0, 0, 0.2]).max() < 1e-6
    assert np.abs(ekf.x.velocity).max() < 1e-6
    assert np.abs(E.so3_log(ekf.x.rotation)).max() < 1e-9


def test_a_constant_walk_is_followed_from_a_wrong_start_velocity() -> None:
    """Started at rest while the base walks at 0.2 m/s: the kinematics correct the velocity
    within a second, and the feet placed anew at each touchdown carry the position on. What
    the start's wrong velocity was taken for (the feet slipping) stays as an offset of a few
    millimetres; it does not grow."""
    ekf = _filter()
    err = np.linalg.norm(_walk(ekf, 150, np.array([0.2, 0.0, 0.0])), axis=1)
    assert abs(ekf.x.velocity[0] - 0.2) < 1e-3
    assert err.max() < 4e-3 and abs(err[-1] - err[50]) < 2e-4


def test_noise_settings_are_checked() -> None:
    with pytest.raises(ConfigError, match="foot"):
        E.EkfNoise(foot=0.0)
    with pytest.raises(ConfigError, match="firm_contact"):
        E.EkfNoise(firm_contact=0.5)


def test_a_foot_slips_most_where_the_pfnn_is_least_sure_of_it() -> None:
    noise = E.EkfNoise()
    walk = E.slip_std(noise, np.array([True, True, True, False]),
                      np.array([1.0, noise.firm_contact, 0.5, 1.0]))  # fmt: skip
    np.testing.assert_allclose(walk, [noise.foot, noise.foot, noise.loose_foot, E.SWING_WALK])


def test_a_sphere_rolls_and_a_box_tips_about_its_lowest_point() -> None:
    turn = E.so3_exp(np.array([0.0, 0.1, 0.0]))  # pitch forward
    prev = np.tile(np.eye(3), (2, 1, 1))
    now = np.stack([turn, turn])
    soles = np.array([[0.0, 0.0, -0.014], [0.06, 0.0, -0.005]])  # a ball; a box on its toe
    moved = E.pivot(prev, now, soles)
    assert moved[0, 0] == pytest.approx(0.014 * np.sin(0.1))  # rolled forward r * theta
    toe = soles[1]
    assert np.allclose(moved[1] + turn @ toe, toe)  # the toe stayed where it was


class _PlantImu:
    """What the physics rig's OpenCR reads off the simulated trunk, through its registers."""

    def __init__(self) -> None:
        self.data: mujoco.MjData | None = None
        self.model: mujoco.MjModel | None = None

    def read(self) -> oc.ImuReading:
        m, d = self.model, self.data
        assert m is not None and d is not None
        mujoco.mj_rnePostConstraint(m, d)
        acc = np.zeros(6)
        mujoco.mj_objectAcceleration(m, d, mujoco.mjtObj.mjOBJ_BODY, 1, acc, 1)
        r = oc.ImuReading(d.qvel[3:6].copy(), acc[3:].copy(), np.array(quat_to_rpy(d.qpos[3:7])))
        return oc.decode_imu_block(oc.encode_imu_block(r))


def _walked(robot: str, seed: int, terrain_m: float = 0.0) -> dict[str, Any]:
    """The PFNN's walk to the goal of scene ``seed`` (on terrain ``terrain_m`` [m] high) in
    rollout physics, the EKF and the leg odometry fed the same joints (quantised as the
    servos' registers), IMU registers and predicted contacts: their final errors on the floor
    [m], the EKF's worst height error (``"z"``) and attitude error (``"attitude"``) and the
    distance walked [m]."""
    task: Any = task_for(robot)
    if terrain_m:
        task = LeggedWalkTask(robot, replace(task.scene_config, terrain_amplitude_m=terrain_m))
    scene: Any = task.scene(seed)
    stage: Any = task.stage(scene)
    policy = stage.pfnn()
    imu = _PlantImu()
    imu.model = stage.model
    bases: dict[str, ImuBaseState] = {
        "ekf": E.imu_ekf(stage, policy, imu), "odometry": imu_odometry(stage, policy, imu)
    }  # fmt: skip
    jnt = stage.model.actuator_trnid[:, 0]
    qa, va = stage.model.jnt_qposadr[jnt], stage.model.jnt_dofadr[jnt]
    tick, vel = 2 * np.pi / TICKS_PER_REV, RAD_S_PER_VELOCITY_UNIT  # the registers' units
    err: dict[str, float] = {}

    def hook(model: mujoco.MjModel, data: mujoco.MjData) -> None:
        imu.data = data
        q, dq = np.round(data.qpos[qa] / tick) * tick, np.round(data.qvel[va] / vel) * vel
        for name, base in bases.items():
            err[name] = float(np.linalg.norm(base(q, dq).position[:2] - data.qpos[0:2]))
        z = abs(float(bases["ekf"].trace[-1].position[2] - data.qpos[2]))
        err["z"] = max(err.get("z", 0.0), z)
        err["attitude"] = max(err.get("attitude", 0.0), 2 * float(np.arccos(min(1.0, abs(
            np.dot(bases["ekf"].trace[-1].quat, data.qpos[3:7]))))))  # fmt: skip

    result = run_episode(scene, policy, task.rollout_config(), stage=stage, on_frame=hook)
    assert result.success
    ekf = bases["ekf"]
    assert isinstance(ekf, E.ImuLegEkf)
    return {**err, "walked": float(stage.route.length(np.asarray(scene.start[:2]))),
            "estimate_walked": ekf.walked_m, "stop_margin": ekf.stop_margin_m}  # fmt: skip


def test_the_ekf_follows_the_quadrupeds_walk_where_odometry_drifts() -> None:
    """The quadruped PFNN walks a validation scene (a 2.70 m route) in rollout physics; its
    feet slip (forward while loading, back while unloading): leg odometry ends 14.4 cm off
    (5.3 % of the way), the filter, which trusts a foot only where the PFNN is sure of its
    contact and bridges the rest with the accelerometer, 5.7 cm (2.1 %), under MuJoCo 4.2.0;
    the bound is the target, 3 % of the way. The attitude it gives is the IMU's."""
    w = _walked("quadruped", 900_000)
    assert w["ekf"] < 0.03 * w["walked"] < w["odometry"]
    assert w["attitude"] < 0.005  # the IMU's attitude to a few register units
    # the estimate walked the route (a walk sways round it), so a deploy would stop the most
    # inside the tolerance it may: half of it, 7.5 cm
    assert w["walked"] < w["estimate_walked"] < 1.2 * w["walked"]
    assert w["stop_margin"] == pytest.approx(0.075)


def test_what_the_ekf_reaches_on_the_bipeds_walk() -> None:
    """In rollout physics the biped's feet grip but for their first tick, and leg odometry
    ends 0.6 cm off on this scene (0.3 % of a 2.17 m route); the filter ends 4.0 cm off
    (1.8 %), within the 3 % target but no better: what it gains on the physics rig, where the
    feet the PFNN calls in contact slip more (docs/benchmarks.md), is not to be had here.
    Pinned as it is."""
    w = _walked("biped", 900_000)
    assert w["ekf"] < 0.03 * w["walked"]
    assert w["odometry"] < 0.01 * w["walked"]


def test_on_terrain_the_floor_is_where_the_feet_first_stood() -> None:
    """No flat floor to measure the feet against (a 2 cm height field): the filter takes the
    floor where the stance feet stood on the first tick, as the odometry does; without it the
    height drifted 18 cm in this walk. It holds within 1.0 cm here."""
    w = _walked("quadruped", 900_001, terrain_m=0.02)
    assert w["z"] < 0.015
    assert w["ekf"] < 0.03 * w["walked"]


def test_the_rig_estimator_is_chosen_by_name() -> None:
    from sim.legged.ekf import DEFAULT_ESTIMATOR, ESTIMATORS, rig_base_state

    task = task_for("quadruped")
    stage = task.stage(task.scene(900_000))
    policy = stage.pfnn()
    assert isinstance(rig_base_state(stage, policy, "odometry"), ImuLegOdometry)
    assert isinstance(rig_base_state(stage, policy, "ekf"), E.ImuLegEkf)
    assert DEFAULT_ESTIMATOR in ESTIMATORS
    with pytest.raises(ConfigError, match="estimators: ekf, odometry"):
        rig_base_state(stage, policy, "kalman")
    source = task.deploy_source(stage, None, estimator="odometry")
    assert isinstance(source.base_state, ImuLegOdometry)
    assert DEFAULT_ESTIMATOR == "ekf"  # the filter, with its stop margin (docs/benchmarks.md)
    assert isinstance(task.deploy_source(stage, None).base_state, E.ImuLegEkf)
    with pytest.raises(ConfigError, match="fixed base"):
        arm = task_for("arm")
        arm.deploy_source(arm.stage(arm.scene(0)), None, estimator="ekf")


def test_the_ekf_attitude_is_the_imus_turned_to_the_start_heading() -> None:
    """A standing quadruped whose IMU reads a level trunk at yaw 1 rad: the state's attitude
    is the scene's start heading, its position the start's on the floor."""

    class Level:
        def read(self) -> oc.ImuReading:
            return oc.ImuReading(np.zeros(3), np.array([0, 0, 9.81]), np.array([0, 0, 1.0]))

    task = task_for("quadruped")
    stage = task.stage(task.scene(900_000))
    base = E.imu_ekf(stage, stage.pfnn(), Level())
    q = np.asarray(stage.scene.q_start, dtype=float)
    for _ in range(50):
        s = base(q, np.zeros_like(q))
    start_quat = stage.model.qpos0[3:7]
    assert abs(np.dot(s.quat, start_quat)) > 1 - 1e-9
    assert np.allclose(s.quat * np.sign(s.quat[0]), rpy_to_quat(quat_to_rpy(start_quat)))
    assert np.linalg.norm(s.position[:2] - stage.model.qpos0[0:2]) < 1e-4
    assert np.abs(s.lin_vel).max() < 1e-3
    assert base.walked_m < 1e-3 and base.stop_margin_m == E.ImuLegEkf.MIN_STOP_MARGIN_M


def test_the_stop_margin_grows_with_the_walk_up_to_its_bound() -> None:
    """3 % of the distance the estimate walked, between 2 cm and half the tolerance."""
    task = task_for("biped")
    stage = task.stage(task.scene(900_000))
    base = E.imu_ekf(stage, stage.pfnn())
    assert base.max_stop_margin_m == pytest.approx(0.075)  # the biped's tolerance: 15 cm
    for walked, margin in ((0.0, 0.02), (0.5, 0.02), (1.0, 0.03), (2.0, 0.06), (4.0, 0.075)):
        base.walked_m = walked
        assert base.stop_margin_m == pytest.approx(margin)


def test_deploy_takes_an_estimator_for_a_legged_robot_only(
    tmp_path: Any, capsys: pytest.CaptureFixture[str]
) -> None:
    from robopfnn.cli import main

    rc = main(["deploy", "--robot", "arm", "--dry-run", "--goal", "0.2,0.1,0.3", "--estimator",
               "ekf", "--log", str(tmp_path / "log.csv")])  # fmt: skip
    assert rc == 2
    assert "--estimator chooses how a legged robot's PFNN knows its base" in capsys.readouterr().err
