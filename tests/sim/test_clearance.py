"""The soft clearance task: its Jacobian against finite differences, and what it does."""

from __future__ import annotations

import mink
import numpy as np
import pytest

from robopfnn.errors import ConfigError
from sim.arm.clearance import ClearanceTask
from sim.arm.features import link_obstacle_geometry
from sim.arm.scenes import scene_from_seed
from sim.scene import compile_scene

DIST = 0.06


def _near_configuration() -> tuple[mink.Configuration, ClearanceTask, np.ndarray]:
    """A configuration of a real scene with at least one link within DIST of an obstacle
    (and none touching), found by sampling around the start pose."""
    scene = scene_from_seed("arm", 1_000_003)
    model = compile_scene(scene)
    task = ClearanceTask(model, DIST, cost=1.0)
    conf = mink.Configuration(model)
    adr = model.jnt_qposadr[model.actuator_trnid[:, 0]]
    rng = np.random.default_rng(0)
    for _ in range(2000):
        q = model.qpos0.copy()
        q[adr] = np.asarray(scene.q_start) + rng.normal(0.0, 0.6, len(adr))
        conf.update(q)
        dist = link_obstacle_geometry(model, conf.data, task.spec)[0]
        if 0.005 < dist.min() < DIST - 0.01 and (dist < DIST).sum() < len(dist):
            return conf, task, q
    raise AssertionError("no configuration near an obstacle found")


def test_error_is_the_shortfall_and_far_links_have_zero_rows() -> None:
    conf, task, _ = _near_configuration()
    dist = link_obstacle_geometry(conf.model, conf.data, task.spec)[0]
    err = task.compute_error(conf)
    jac = task.compute_jacobian(conf)
    near = dist < DIST
    np.testing.assert_allclose(err[near], dist[near] - DIST)
    assert np.all(err[~near] == 0.0)
    assert np.all(jac[~near] == 0.0)
    assert np.all(np.abs(jac[near]).sum(axis=1) > 0)


def test_jacobian_matches_finite_differences_of_the_distance() -> None:
    conf, task, q = _near_configuration()
    model = conf.model
    jac = task.compute_jacobian(conf)
    near = np.flatnonzero(task.compute_error(conf) < 0)
    eps = 1e-6
    fd = np.zeros((len(near), model.nv))
    for j in range(model.nv):
        dq = np.zeros(model.nv)
        dq[j] = eps
        vals = []
        for sign in (1.0, -1.0):
            conf.update(q.copy())
            conf.integrate_inplace(sign * dq, 1.0)
            vals.append(link_obstacle_geometry(model, conf.data, task.spec)[0][near])
        fd[:, j] = (vals[0] - vals[1]) / (2 * eps)
    np.testing.assert_allclose(jac[near], fd, atol=2e-3, rtol=1e-2)


def test_a_step_of_the_task_alone_moves_the_links_away() -> None:
    conf, task, _ = _near_configuration()
    before = link_obstacle_geometry(conf.model, conf.data, task.spec)[0]
    v = mink.solve_ik(conf, [task], 0.04, "daqp", damping=1e-3)
    conf.integrate_inplace(v, 0.04)
    after = link_obstacle_geometry(conf.model, conf.data, task.spec)[0]
    assert after.min() > before.min() + 1e-3


@pytest.mark.parametrize(
    ("distance", "cost", "gain"), [(0.0, 1.0, 0.3), (0.05, -1.0, 0.3), (0.05, 1.0, 0.0)]
)
def test_bad_settings_are_refused(distance: float, cost: float, gain: float) -> None:
    model = compile_scene(scene_from_seed("arm", 1_000_003))
    with pytest.raises(ConfigError):
        ClearanceTask(model, distance, cost, gain)
