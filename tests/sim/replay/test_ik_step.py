"""The IK step's pieces against second implementations: DAQP called directly against qpsolvers,
the posture diagonal against mink's stacked rows, the floor limit's lowest points against
MuJoCo's distances, the collision broadphase and the pair selection against measuring every
pair, base-frame positions against a rigidly moved base."""

from __future__ import annotations

import mink
import mujoco
import numpy as np
import pytest
import qpsolvers

from sim.replay.collision import (
    CollisionLimit,
    FloorLimit,
    _on_one_chain,
    _sample_reach,
    self_collision_pairs,
)
from sim.replay.retarget import servo_range_model
from sim.replay.step import Posture, Target, objective, solve_qp
from sim.robot import home_key_id, load_model

SHAPES = """
<mujoco>
  <worldbody>
    <geom name="floor" type="plane" size="5 5 0.1"/>
    <body name="b" pos="0 0 1">
      <freejoint/>
      <geom name="sphere" type="sphere" size="0.05" pos="0.3 0 0"/>
      <geom name="capsule" type="capsule" size="0.04 0.1" pos="0 0.3 0" euler="30 10 0"/>
      <geom name="cylinder" type="cylinder" size="0.06 0.08" pos="-0.3 0 0" euler="0 40 20"/>
      <geom name="box" type="box" size="0.05 0.07 0.03" pos="0 -0.3 0" euler="15 25 35"/>
      <geom name="ellipsoid" type="ellipsoid" size="0.03 0.04 0.05" pos="0 0 0.3"/>
    </body>
  </worldbody>
</mujoco>
"""


def test_direct_daqp_matches_qpsolvers_and_reports_infeasible() -> None:
    rng = np.random.default_rng(3)
    n = 8
    for _ in range(20):
        M = rng.normal(size=(n, n))
        H = M @ M.T + 1e-2 * np.eye(n)
        c = rng.normal(size=n)
        G, h = rng.normal(size=(3, n)), rng.uniform(0.0, 0.5, 3)
        A, b = rng.normal(size=(2, n)), rng.normal(size=2) * 0.1
        lb, ub = -rng.uniform(0.2, 1.0, n), rng.uniform(0.2, 1.0, n)
        ref = qpsolvers.solve_qp(H, c, G, h, A, b, lb, ub, solver="daqp")
        got = solve_qp(H, c, G, h, A, b, lb, ub)
        assert ref is not None and got is not None
        np.testing.assert_allclose(got, ref, atol=1e-9)
        box_only = solve_qp(H, c, None, None, None, None, lb, ub)
        box_ref = qpsolvers.solve_qp(H, c, lb=lb, ub=ub, solver="daqp")
        assert box_only is not None and box_ref is not None
        np.testing.assert_allclose(box_only, box_ref, atol=1e-9)
    A = np.ones((2, n))
    assert solve_qp(np.eye(n), np.zeros(n), None, None, A, np.array([0.0, 1.0]),
                    -np.ones(n), np.ones(n)) is None  # fmt: skip


def test_posture_diagonal_matches_minks_stacked_rows() -> None:
    model = load_model("quadruped")
    conf = mink.Configuration(model, model.key_qpos[home_key_id(model)])
    q = conf.q.copy()
    q[7:] += np.random.default_rng(0).uniform(-0.3, 0.3, model.nq - 7)
    conf.update(q)
    frame = mink.FrameTask("trunk", "body", position_cost=1.0, orientation_cost=0.5,
                           lm_damping=1e-2)  # fmt: skip
    frame.set_target(mink.SE3.from_translation(np.array([0.1, 0.0, 0.3])))
    for task_type in (Posture, mink.PostureTask):
        posture = task_type(model, cost=0.02, lm_damping=0.1)
        posture.set_target(model.key_qpos[home_key_id(model)])
        if task_type is Posture:
            H, c = objective(conf, [frame, posture], 1e-3)
        else:  # mink's residual rows, stacked
            rows = [t.compute_qp_residual(conf) for t in (frame, posture)]
            W = np.vstack([r[0] for r in rows])
            H_ref = W.T @ W + (1e-3 + sum(r[2] for r in rows)) * np.eye(model.nv)
            c_ref = -np.concatenate([r[1] for r in rows]) @ W
    np.testing.assert_allclose(H, H_ref, atol=1e-12)
    np.testing.assert_allclose(c, c_ref, atol=1e-12)


def test_position_target_residual_is_world_error_with_its_finite_difference_jacobian() -> None:
    model = load_model("quadruped")
    conf = mink.Configuration(model, model.key_qpos[home_key_id(model)])
    goal = np.array([0.3, 0.1, 0.05])
    task = Target(model, "fl_foot", "site", position_cost=20.0, orientation_cost=0.0,
                  gain=0.7, lm_damping=1e-2)  # fmt: skip
    task.set_target(mink.SE3.from_translation(goal))
    W, r, mu = task.compute_qp_residual(conf)
    site = model.site("fl_foot").id
    p0 = conf.data.site_xpos[site].copy()
    np.testing.assert_allclose(r, 20.0 * 0.7 * (goal - p0), atol=1e-12)
    assert mu == pytest.approx(1e-2 * float(r @ r))
    eps = 1e-6
    for j in range(model.nv):  # W / cost is d(site position)/dq, column by column
        v = np.zeros(model.nv)
        v[j] = eps
        q = conf.q.copy()
        mujoco.mj_integratePos(model, q, v, 1.0)
        c = mink.Configuration(model, q)
        np.testing.assert_allclose((c.data.site_xpos[site] - p0) / eps, W[:, j] / 20.0,
                                   atol=1e-5)  # fmt: skip
    task.set_costs(np.array([20.0, 20.0, 20.0, 1.0, 1.0, 1.0]))  # with orientation: mink's
    ref = mink.FrameTask("fl_foot", "site", position_cost=20.0, orientation_cost=1.0, gain=0.7,
                         lm_damping=1e-2)  # fmt: skip
    ref.set_target(mink.SE3.from_translation(goal))
    got, want = task.compute_qp_residual(conf), ref.compute_qp_residual(conf)
    np.testing.assert_allclose(got[0], want[0], atol=1e-12)
    np.testing.assert_allclose(got[1], want[1], atol=1e-12)
    assert got[2] == pytest.approx(want[2])


def test_lowest_points_of_every_shape_match_mujoco() -> None:
    model = mujoco.MjModel.from_xml_string(SHAPES)
    data = mujoco.MjData(model)
    names = ("sphere", "capsule", "cylinder", "box", "ellipsoid")
    geoms = [model.geom(n).id for n in names]
    limit = FloorLimit(model, geoms)
    floor = model.geom("floor").id
    rng = np.random.default_rng(1)
    for _ in range(30):
        quat = rng.normal(size=4)
        data.qpos[3:7] = quat / np.linalg.norm(quat)
        mujoco.mj_kinematics(model, data)
        z = limit.lowest_points(data)[:, 2]
        exact = [mujoco.mj_geomDistance(model, data, g, floor, 10.0, None) for g in geoms[:4]]
        np.testing.assert_allclose(z[:4], exact, atol=1e-9)
        g = geoms[4]  # no exact lowest point: its bounding sphere's, a lower bound
        assert z[4] == pytest.approx(data.geom_xpos[g][2] - model.geom_rbound[g])


def _quadruped_pairs() -> tuple[mujoco.MjModel, np.ndarray]:
    model = servo_range_model(load_model("quadruped"))
    return model, np.array(self_collision_pairs(model))


def _random_configurations(model: mujoco.MjModel, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    jnt = model.actuator_trnid[:, 0]
    lo, hi = model.jnt_range[jnt].T
    out = np.tile(model.key_qpos[home_key_id(model)], (n, 1))
    out[:, model.jnt_qposadr[jnt]] = rng.uniform(lo, hi, size=(n, len(jnt)))
    return out


def test_pair_selection_matches_measuring_every_pair_in_every_sample() -> None:
    model, pairs = _quadruped_pairs()
    within, samples = 0.015, 150
    data = mujoco.MjData(model)
    near = np.zeros(len(pairs), dtype=bool)
    qs = np.vstack([model.key_qpos[home_key_id(model)],
                    _random_configurations(model, samples, seed=0)])  # fmt: skip
    for q in qs:  # the same draws as the sampler's: home, then uniform per sample
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        for i, (a, b) in enumerate(pairs):
            near[i] |= mujoco.mj_geomDistance(model, data, a, b, within, None) < within
    got = set(_sample_reach(model, pairs, within, samples, np.random.default_rng(0)))
    sampled = {(int(a), int(b)) for a, b in pairs[near]}
    assert sampled <= got  # and the search adds pairs of two limbs only
    assert all(not _on_one_chain(model, a, b) for a, b in got - sampled)
    assert 0 < len(got) < len(pairs)


TWO_ARMS = """
<mujoco>
  <worldbody>
    <body name="a" pos="-0.3 0 0">
      <joint name="a" type="hinge" axis="0 0 1" range="-3.1 3.1"/>
      <geom name="a" type="capsule" fromto="0 0 0 0.285 0 0" size="0.01"/>
    </body>
    <body name="b" pos="0.3 0 0">
      <joint name="b" type="hinge" axis="0 0 1" range="-3.1 3.1"/>
      <geom name="b" type="capsule" fromto="0 0 0 -0.285 0 0" size="0.01"/>
    </body>
  </worldbody>
  <actuator>
    <position joint="a"/>
    <position joint="b"/>
  </actuator>
  <keyframe>
    <key name="home" qpos="3.0 -3.0"/>
  </keyframe>
</mujoco>
"""


def test_pair_of_two_limbs_that_meet_only_when_both_turn_to_each_other_is_kept() -> None:
    # the tips come within 1.5 cm only with both joints within a few hundredths of a radian
    # of 0: 40 uniform samples all but never draw that, the search from the nearest does
    model = mujoco.MjModel.from_xml_string(TWO_ARMS)
    pair = np.array([[model.geom("a").id, model.geom("b").id]])
    assert not _on_one_chain(model, *map(int, pair[0]))
    assert _sample_reach(model, pair, 0.015, 40, np.random.default_rng(0)) == [tuple(pair[0])]
    far = mujoco.MjModel.from_xml_string(TWO_ARMS.replace("0.285 0 0", "0.2 0 0"))
    assert _sample_reach(far, pair, 0.015, 40, np.random.default_rng(0)) == []


def test_collision_rows_match_measuring_every_pair_and_skip_held_pairs() -> None:
    model, pairs = _quadruped_pairs()
    distmax = 0.03
    limit = CollisionLimit(model, geom_pairs=[([a], [b]) for a, b in pairs.tolist()],
                           collision_detection_distance=distmax)  # fmt: skip
    conf = mink.Configuration(model)
    body = model.geom_bodyid
    held = frozenset({int(body[pairs[0, 0]]), int(body[pairs[0, 1]])})
    rows = 0
    for q in _random_configurations(model, 40, seed=2):
        conf.update(q)
        for hold in (frozenset(), held):
            limit.held_bodies = hold
            G, _ = limit.compute_qp_inequalities(conf, 0.01)
            ref = sum(
                mujoco.mj_geomDistance(model, conf.data, a, b, distmax, None) < distmax - 1e-12
                and not (body[a] in hold and (body[b] in hold or body[b] == 0))
                for a, b in pairs.tolist()
            )
            assert (0 if G is None else len(G)) == ref
            rows += ref
    assert rows > 0


def test_base_frame_positions_ignore_a_rigid_move_of_the_base() -> None:
    from types import SimpleNamespace

    from sim.replay.metrics import frame_positions

    model = load_model("quadruped")
    q = model.key_qpos[home_key_id(model)].copy()
    moved = q.copy()
    moved[:3] += [1.0, -2.0, 0.1]
    yaw = np.array([np.cos(0.3), 0.0, 0.0, np.sin(0.3)])
    mujoco.mju_mulQuat(moved[3:7], yaw, q[3:7].copy())
    targets = [SimpleNamespace(frame=n, frame_type="site") for n in ("fl_foot", "hr_foot")]
    rc = SimpleNamespace(targets=SimpleNamespace(targets=targets))
    base = model.body("trunk").id
    world = frame_positions(model, np.array([q, moved]), rc)  # type: ignore[arg-type]
    local = frame_positions(model, np.array([q, moved]), rc, base)  # type: ignore[arg-type]
    assert np.linalg.norm(world[1] - world[0], axis=1).min() > 1.0
    np.testing.assert_allclose(local[1], local[0], atol=1e-9)
