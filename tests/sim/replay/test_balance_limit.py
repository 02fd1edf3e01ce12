"""The IK's balance limit: its rows against a numerical centre of mass and finite
differences, and a standing biped whose torso is pulled sideways, on both feet and then on
one: the CoM stays over the stance feet with the limit and leaves them without it."""

from __future__ import annotations

import mink
import mujoco
import numpy as np
import pytest

from robopfnn.cli.replay import joint_speeds
from sim.replay.balance_limit import BalanceLimit
from sim.replay.maps import load_map, replay_model, shipped_map_path
from sim.replay.pins import pin_pose_here, pose_pin
from sim.replay.step import JointBox, Posture, Target, solve_step
from sim.replay.support import convex_hull, margin, sole_points
from sim.robot import home_key_id, robot_info

INFO = robot_info("biped")


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return replay_model("biped", load_map(shipped_map_path("biped", "bandai")))


def _numerical_com(model: mujoco.MjModel, data: mujoco.MjData, root: int) -> np.ndarray:
    """The mass-weighted mean of the bodies' CoMs under ``root`` (xipos), summed here."""
    bodies = [b for b in range(model.nbody) if _under(model, b, root)]
    m = model.body_mass[bodies]
    return np.asarray(m @ data.xipos[bodies] / m.sum())


def _under(model: mujoco.MjModel, b: int, root: int) -> bool:
    while b > 0:
        if b == root:
            return True
        b = int(model.body_parentid[b])
    return False


def _home(model: mujoco.MjModel) -> mink.Configuration:
    conf = mink.Configuration(model)
    conf.update(model.key_qpos[home_key_id(model)].copy())
    return conf


def test_the_rows_are_the_numerical_coms_motion_across_each_edge(model: mujoco.MjModel) -> None:
    """Both feet on the floor at home: the polygon of their soles has an inside, the CoM
    is inside it, and ``G dq`` is how far a small displacement moves the numerical CoM
    across each edge (central differences, the feet held by the polygon fixed)."""
    conf = _home(model)
    base = model.body(INFO.base_body).id
    feet = [model.geom(g).id for g in INFO.foot_geoms]
    lim = BalanceLimit(model, base, margin_m=0.01, gain=1.0)
    lim.stance_geoms = feet
    c = _numerical_com(model, conf.data, base)
    np.testing.assert_allclose(conf.data.subtree_com[base], c, atol=1e-12)
    hull = lim.polygon(conf.data)
    assert len(hull) >= 4
    s = lim.slack(conf.data)
    assert margin(c[:2], hull) == pytest.approx(s.min() + 0.01, abs=1e-12)
    cons = lim.compute_qp_inequalities(conf, 0.02)
    assert cons.G is not None and cons.h is not None
    np.testing.assert_allclose(cons.h, s, atol=1e-12)  # gain 1: the whole slack
    rng = np.random.default_rng(0)
    q0 = conf.q.copy()
    d = np.roll(hull, -1, axis=0) - hull
    normal = np.column_stack([d[:, 1], -d[:, 0]]) / np.linalg.norm(d, axis=1)[:, None]
    for _ in range(5):
        dq = rng.normal(0, 1, model.nv)
        eps = 1e-6
        cs = []
        for sign in (1, -1):
            q = q0.copy()
            mujoco.mj_integratePos(model, q, sign * eps * dq, 1.0)
            conf.update(q)
            cs.append(_numerical_com(model, conf.data, base)[:2])
        moved = normal @ ((cs[0] - cs[1]) / (2 * eps))
        np.testing.assert_allclose(cons.G @ dq, moved, rtol=1e-5, atol=1e-8)
        conf.update(q0)


def test_feet_spanning_no_area_give_no_rows() -> None:
    """The quadruped's ball paws: none or two of them down span no area (a trot is held by
    its motion), three do."""
    model = replay_model("quadruped", load_map(shipped_map_path("quadruped", "dog")))
    info = robot_info("quadruped")
    conf = _home(model)
    lim = BalanceLimit(model, model.body(info.base_body).id)
    paws = [model.geom(g).id for g in info.foot_geoms]
    for down, rows in (([], 0), (paws[:1], 0), ([paws[0], paws[3]], 0), (paws[:3], 3)):
        lim.stance_geoms = down
        cons = lim.compute_qp_inequalities(conf, 0.02)
        assert (0 if cons.G is None else len(cons.G)) == rows


def _pull(model: mujoco.MjModel, stance: list[str], shift_m: float, balance: bool,
          steps: int = 150) -> tuple[float, np.ndarray]:  # fmt: skip
    """The biped at home, its stance feet pinned in their pose, its torso pulled
    ``shift_m`` to its left; IK steps with or without the balance limit: the CoM's margin
    in the stance feet's polygon at the end [m] and the torso's move [m]."""
    conf = _home(model)
    base = model.body(INFO.base_body).id
    pins = []
    for name in stance:
        body = model.body(model.geom_bodyid[model.geom(name).id]).name
        pin = pose_pin(body, "body")
        pin_pose_here(pin, conf)
        pins.append(pin)
    torso = Target(model, INFO.base_body, "body", position_cost=1.0, orientation_cost=0.0)
    start = conf.data.xpos[base].copy()
    left = conf.data.xmat[base].reshape(3, 3)[:, 1]
    torso.set_target(mink.SE3.from_translation(start + shift_m * left))
    posture = Posture(model, cost=1e-3)
    posture.set_target(conf.q.copy())
    lim = BalanceLimit(model, base, margin_m=0.02)
    lim.stance_geoms = [model.geom(g).id for g in stance]
    box = JointBox(model, joint_speeds("biped"))  # the servos' speeds, as the retargeting's
    for _ in range(steps):
        v = solve_step(conf, [torso, posture], 0.02, box.bounds(conf.q, 0.02, True),
                       [lim] if balance else [], pins)  # fmt: skip
        conf.integrate_inplace(v, 0.02)
    hull = convex_hull(sole_points(model, conf.data, lim.stance_geoms)[:, :2])
    return margin(conf.data.subtree_com[base][:2], hull), conf.data.xpos[base] - start


@pytest.mark.parametrize("stance", [["left_foot", "right_foot"], ["left_foot"]])
def test_a_torso_pulled_aside_keeps_the_centre_of_mass_over_the_stance_feet(
    model: mujoco.MjModel, stance: list[str]
) -> None:
    """Pulled 20 cm to the left, past the left foot: without the limit the CoM leaves the
    polygon; with it the CoM stops 2 cm inside (the margin) and the torso still moves as
    far as that allows. On the left foot alone it is the weight shift onto one foot."""
    free, _ = _pull(model, stance, 0.20, balance=False)
    held, moved = _pull(model, stance, 0.20, balance=True)
    assert free < 0
    assert held == pytest.approx(0.02, abs=0.003)
    assert np.linalg.norm(moved[:2]) > 0.02  # it leaned what it could
