"""Dynamics changes of a legged scene (robustness conditions, domain randomisation) against
what MuJoCo then computes: actuator forces, the robot's total mass, contact friction."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from robopfnn.errors import ConfigError
from sim.config import DatagenConfig
from sim.datagen import resolve, run_datagen_episode
from sim.legged.dynamics import DynamicsChange, DynamicsRanges
from sim.legged.task import LeggedWalkTask

TASK = LeggedWalkTask("quadruped")


def _standing(change: DynamicsChange | None) -> tuple[mujoco.MjModel, mujoco.MjData, int]:
    stage = TASK.stage(TASK.scene(1_000_000))
    if change is not None:
        change.apply(stage.model, stage.spec.base_body)
    d = mujoco.MjData(stage.model)
    mujoco.mj_resetDataKeyframe(stage.model, d, 0)
    d.ctrl[:] = d.qpos[stage.spec.qpos_adr] + 0.1  # every servo 0.1 rad off its target
    mujoco.mj_forward(stage.model, d)
    return stage.model, d, stage.spec.base_body


def test_the_p_gain_scales_the_servo_force_and_nothing_else() -> None:
    m0, d0, _ = _standing(None)
    m1, d1, _ = _standing(DynamicsChange(p_gain=1.2))
    np.testing.assert_allclose(d1.actuator_force, 1.2 * d0.actuator_force, rtol=1e-12)
    np.testing.assert_array_equal(m1.body_mass, m0.body_mass)


def test_the_trunk_mass_adds_to_the_robot_and_friction_reaches_the_contacts() -> None:
    m0, d0, base = _standing(None)
    m1, d1, _ = _standing(DynamicsChange(trunk_mass=1.2, friction=0.6))
    extra = float(mujoco.mj_getTotalmass(m1) - mujoco.mj_getTotalmass(m0))
    assert extra == pytest.approx(0.2 * m0.body_mass[base], rel=1e-12)
    np.testing.assert_allclose(m1.body_inertia[base], 1.2 * m0.body_inertia[base], rtol=1e-12)
    for m, d in ((m0, d0), (m1, d1)):  # let it drop onto its feet
        d.ctrl[:] -= 0.1
        mujoco.mj_step(m, d, 250)
    assert d1.ncon > 0  # the feet stand on the floor
    np.testing.assert_allclose(d1.contact.friction[:, 0], 0.6)
    assert d0.ncon > 0 and np.all(d0.contact.friction[:, 0] != 0.6)


def test_draws_are_seeded_and_in_range() -> None:
    ranges = DynamicsRanges()
    a = [ranges.draw(np.random.default_rng([s, 2])) for s in range(200)]
    b = [ranges.draw(np.random.default_rng([s, 2])) for s in range(200)]
    assert a == b and len(set(a)) == 200
    for name in ("p_gain", "friction", "trunk_mass"):
        lo, hi = getattr(ranges, name)
        vals = np.array([getattr(c, name) for c in a])
        assert vals.min() >= lo and vals.max() <= hi and vals.max() - vals.min() > 0.8 * (hi - lo)


@pytest.mark.parametrize(
    "bad",
    [dict(p_gain=(1.2, 0.8)), dict(friction=(0.0, 1.0)), dict(trunk_mass=(-1.0, 1.0))],
)
def test_bad_ranges_and_changes_are_refused(bad: dict) -> None:  # type: ignore[type-arg]
    with pytest.raises(ConfigError):
        DynamicsRanges(**bad)
    with pytest.raises(ConfigError):
        DynamicsChange(p_gain=0.0)
    with pytest.raises(ConfigError):
        DynamicsChange(friction=-0.1)


def test_datagen_draws_each_episodes_dynamics_from_its_seed() -> None:
    cfg = DatagenConfig(robot="quadruped", randomize_dynamics=True)
    out = run_datagen_episode(3, cfg)
    drawn = out.summary["dynamics"]
    assert drawn == TASK.dynamics_ranges().draw(np.random.default_rng([3, 2])).to_json()
    assert out.ok, out.reason
    plain = run_datagen_episode(3, DatagenConfig(robot="quadruped"))
    assert "dynamics" not in plain.summary
    assert out.summary["steps"] != plain.summary["steps"]  # other physics, another walk


def test_a_task_without_dynamics_randomisation_refuses_it() -> None:
    with pytest.raises(ConfigError, match="no dynamics randomisation"):
        resolve(DatagenConfig(robot="arm", randomize_dynamics=True))
