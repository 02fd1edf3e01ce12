"""Balance in physics against independent references: convex hulls and distances worked by
hand, the floor's forces on a robot at rest (their centre of pressure is its centre of mass),
the feet's forward kinematics for the balance layer's base rotation, pushed robots in
physics, and the first frame of a shared Bandai clip (skipped without ../shared/mocap)."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from sim.env import Env, EnvConfig
from sim.replay.balance import BalanceFeedback, BalanceGains
from sim.replay.support import convex_hull, floor_contacts, margin, static_margins
from sim.replay.trace import PhysicsTrace
from sim.robot import load_model, robot_info

LEGGED = ("biped", "quadruped")


def test_hull_and_margin_match_the_square_worked_by_hand() -> None:
    rng = np.random.default_rng(0)
    square = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [0.0, 1.0]])
    pts = np.vstack([square, rng.uniform([0.1, 0.1], [1.9, 0.9], (20, 2)), [[1.0, 0.0]]])
    hull = convex_hull(rng.permutation(pts))
    assert len(hull) == 4 and {tuple(p) for p in hull} == {tuple(p) for p in square}
    area = 0.5 * np.sum(hull[:, 0] * np.roll(hull[:, 1], -1) - np.roll(hull[:, 0], -1) * hull[:, 1])
    assert area == pytest.approx(2.0)  # counter-clockwise
    assert margin(np.array([0.5, 0.3]), hull) == pytest.approx(0.3)
    assert margin(np.array([1.9, 0.5]), hull) == pytest.approx(0.1)
    assert margin(np.array([3.0, 2.0]), hull) == pytest.approx(-np.hypot(1.0, 1.0))
    assert margin(np.array([1.0, -0.25]), hull) == pytest.approx(-0.25)
    assert margin(np.array([1.0, 1.0]), convex_hull(square[:2])) == pytest.approx(-1.0)
    assert np.isnan(margin(np.zeros(2), convex_hull(np.zeros((0, 2)))))


def _standing(robot: str, seconds: float = 1.0) -> Env:
    model = load_model(robot)
    env = Env(model, EnvConfig(control_period_s=0.02))
    home = model.key_qpos[0]
    env.reset(home[env.qpos_adr])
    env.data.qpos[:7] = home[:7]
    mujoco.mj_forward(model, env.data)
    for _ in range(round(seconds / 0.02)):
        env.step(home[env.qpos_adr])
    return env


@pytest.mark.parametrize("robot", LEGGED)
def test_floor_forces_of_a_robot_at_rest_carry_its_weight_at_its_centre_of_mass(robot: str) -> None:
    env = _standing(robot)
    model, data = env.model, env.data
    fc = floor_contacts(model, data, env.classes)
    weight = mujoco.mj_getTotalmass(model) * -model.opt.gravity[2]
    assert fc.normal_force.sum() == pytest.approx(weight, rel=0.02)
    cop = fc.centre_of_pressure()
    assert cop is not None
    base = model.body(robot_info(robot).base_body).id
    np.testing.assert_allclose(cop, data.subtree_com[base, :2], atol=2e-3)
    # the kinematic margin of the home pose: inside, and the physics one agrees within 5 mm
    feet = [model.geom(g).id for g in robot_info(robot).foot_geoms]
    kin, down = static_margins(model, model.key_qpos[:1], base, feet)
    assert down.all() and kin[0] > 0.01
    assert margin(data.subtree_com[base, :2], convex_hull(fc.points[:, :2])) == pytest.approx(
        kin[0], abs=5e-3
    )


def _base_turn_with_feet_fixed(robot: str, w: np.ndarray) -> np.ndarray:
    """The base rotation [rad] (base frame) that the balance layer's joint change for ``w``
    makes when the feet stay where they are: from the feet's orientations (a biped) or, for
    point feet, the best rotation of their positions (Kabsch), by forward kinematics."""
    model = load_model(robot)
    info = robot_info(robot)
    home = model.key_qpos[0].copy()
    dq = BalanceFeedback(model, info.base_body, info.foot_geoms).turn_base(home, w)
    moved = home.copy()
    moved[model.jnt_qposadr[model.actuator_trnid[:, 0]]] += dq
    data = mujoco.MjData(model)
    base = model.body(info.base_body).id
    feet = [model.geom(g).id for g in info.foot_geoms]
    rel = []
    for qp in (home, moved):
        data.qpos[:] = qp
        mujoco.mj_kinematics(model, data)
        rot = data.xmat[base].reshape(3, 3)
        pts = (data.geom_xpos[feet] - data.xpos[base]) @ rot
        frame = rot.T @ data.geom_xmat[feet[0]].reshape(3, 3)
        rel.append((pts - pts.mean(axis=0), frame))
    if robot == "biped":
        turn = rel[0][1] @ rel[1][1].T  # feet fixed: the base turns by the foot's inverse turn
    else:
        u, _, vt = np.linalg.svd(rel[1][0].T @ rel[0][0])
        turn = (u @ vt).T
    return np.array([turn[2, 1] - turn[1, 2], turn[0, 2] - turn[2, 0], turn[1, 0] - turn[0, 1]]) / 2


@pytest.mark.parametrize("robot", LEGGED)
@pytest.mark.parametrize("axis", [0, 1])
def test_balance_layer_turns_the_base_as_asked_with_the_feet_still(robot: str, axis: int) -> None:
    w = np.zeros(3)
    w[axis] = 0.04
    np.testing.assert_allclose(_base_turn_with_feet_fixed(robot, w), w, atol=4e-3)


def test_tilt_error_is_the_measured_tilt_in_the_base_frame() -> None:
    model = load_model("biped")
    bf = BalanceFeedback(model, "torso", robot_info("biped").foot_geoms)
    level = np.array([1.0, 0.0, 0.0, 0.0])
    pitched = np.array([np.cos(0.05), 0.0, np.sin(0.05), 0.0])  # 0.1 rad about +y
    np.testing.assert_allclose(bf.tilt_error(level, pitched), [0.0, 0.1, 0.0], atol=1e-9)
    yawed = np.array([np.cos(0.3), 0.0, 0.0, np.sin(0.3)])
    np.testing.assert_allclose(bf.tilt_error(level, yawed), 0.0, atol=1e-12)  # heading: not ours


def _pushed(robot: str, force_n: float, axis: int, gains: BalanceGains | None,
            sign: float = 1.0) -> tuple[float, float]:  # fmt: skip
    """Largest tilt [deg] of the base of ``robot`` standing at home, pushed for 0.1 s with
    ``force_n`` [N] along world ``axis``, and its tilt 1 s after the push; ``sign`` -1
    applies the balance correction the wrong way round."""
    model = load_model(robot)
    info = robot_info(robot)
    env = _standing(robot, 0.0)
    home = model.key_qpos[0]
    bal = None if gains is None else BalanceFeedback(model, info.base_body, info.foot_geoms, gains)
    base = model.body(info.base_body).id
    tilt = []
    for i in range(100):
        env.data.xfrc_applied[base, axis] = force_n if 10 <= i < 15 else 0.0
        fix = 0.0 if bal is None else sign * bal.correction(home, *bal.imu(env.data))
        env.step(home[env.qpos_adr] + fix)
        tilt.append(np.degrees(np.arccos(np.clip(env.data.xmat[base, 8], -1, 1))))
    return max(tilt), tilt[65]


@pytest.mark.parametrize(
    ("robot", "force_n", "axis"), [("biped", 7.0, 0), ("biped", 7.0, 1), ("quadruped", 15.0, 1)]
)
def test_a_pushed_robot_is_pushed_back(robot: str, force_n: float, axis: int) -> None:
    free, free_after = _pushed(robot, force_n, axis, None)
    held, held_after = _pushed(robot, force_n, axis, BalanceGains())
    assert free > 2.0  # the push tips it
    assert held < 0.9 * free, (held, free)
    assert held_after < free_after, (held_after, free_after)  # and levelled after it
    flipped, _ = _pushed(robot, force_n, axis, BalanceGains(), sign=-1.0)
    assert flipped > free, (flipped, free)  # the same feedback the wrong way round tips it more


def test_trace_of_a_robot_at_rest_reports_nothing_wrong() -> None:
    env = _standing("biped", 0.0)
    home = env.model.key_qpos[0]
    ref = np.tile(home, (50, 1))
    info = robot_info("biped")
    trace = PhysicsTrace(env, ref, info.base_body, info.foot_geoms)
    for i in range(50):
        env.step(home[env.qpos_adr])
        trace(i, home[env.qpos_adr])
    s = trace.summary(0.02)
    assert s["time_to_fall_s"] is None and s["self_contact_steps"] == 0
    assert all(v is None for k, v in s["first_step"].items() if k != "servo_saturated")
    assert trace.feet_down.all() and trace.reference_feet_down.all()
    assert s["com_margin_min_m"] > 0.01
    assert max(s["lag_max_rad"].values()) < 0.05  # servos sag a little under the weight


def test_first_frame_of_a_clip_is_solved_before_it_starts(shared_mocap: Path) -> None:
    # from home the first frame's IK once alternated between two poses and stopped 6 cm off;
    # the second frame then threw the base 7 cm in 0.13 s, and the robot over
    from robopfnn.cli.replay import crop, joint_speeds
    from robopfnn.motion.labelling import label_file
    from sim.replay.maps import load_map, replay_model, shipped_map_path
    from sim.replay.metrics import frame_positions
    from sim.replay.pipeline import retarget_clip

    bvh = shared_mocap / "bandai1" / "data" / "dataset-1_bye_masculinity_001.bvh"
    clip = crop(label_file(bvh), 0.0, 1.0)
    rmap = load_map(shipped_map_path("biped", "bandai"))
    rc = retarget_clip(clip, "biped", replay_model("biped", rmap), rmap, joint_speeds("biped"))
    torso = [t.frame for t in rc.targets.targets].index("torso")
    err = np.linalg.norm(frame_positions(rc.model, rc.qpos[:1], rc)[0, torso]
                         - rc.targets.positions[0, torso])  # fmt: skip
    assert err < 0.02, err
    assert np.linalg.norm(rc.qpos[1, :2] - rc.qpos[0, :2]) < 0.015
