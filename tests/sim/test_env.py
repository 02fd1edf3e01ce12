"""Environment: control/physics period, determinism, instability, contact classes."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from robopfnn.errors import ConfigError, SimulationError
from sim.arm.scenes import scene_from_seed
from sim.arm.task import ArmExpertPolicy, ArmReachTask
from sim.env import Env, EnvConfig, substeps_for
from sim.robot import load_model
from sim.rollout import RolloutConfig, run_episode
from sim.scene import Scene, compile_scene

# A one-joint pendulum with a position servo, a floor, an obstacle (group 1) and a second link
# that can fold onto the base: every contact class in a few lines.
PENDULUM = """
<mujoco>
  <option timestep="0.002"/>
  <worldbody>
    <geom name="floor" type="plane" size="1 1 0.1" contype="2" conaffinity="1"/>
    <geom name="wall" type="box" size="0.02 0.2 0.03" pos="0.25 0 0.35" group="1"
          contype="2" conaffinity="1"/>
    <body name="base" pos="0 0 0.35">
      <geom name="base_geom" type="sphere" size="0.03" contype="1" conaffinity="1"/>
      <body name="link" pos="0 0 0">
        <joint name="hinge" axis="0 1 0" range="-3 3" damping="1" armature="0.01"/>
        <geom name="rod" type="capsule" fromto="0.07 0 0 0.2 0 0" size="0.02"
              contype="1" conaffinity="1"/>
        <body name="tip" pos="0.2 0 0">
          <joint name="fold" axis="0 1 0" range="-3 3" damping="1" armature="0.01"/>
          <geom name="tip_geom" type="capsule" fromto="0.02 0 0 0.15 0 0" size="0.02"
                contype="1" conaffinity="1"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position joint="hinge" kp="20" ctrlrange="-3 3"/>
    <position joint="fold" kp="20" ctrlrange="-3 3"/>
  </actuator>
</mujoco>
"""


def _model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(PENDULUM)


def test_control_period_must_be_whole_multiple_of_timestep() -> None:
    m = _model()
    assert substeps_for(m, 0.04) == 20
    assert Env(m, EnvConfig(control_period_s=0.01)).n_substeps == 5
    with pytest.raises(ConfigError, match=r"not a whole multiple of the physics timestep 0.002"):
        Env(m, EnvConfig(control_period_s=0.005))
    with pytest.raises(ConfigError, match="must be > 0"):
        substeps_for(m, 0.0)
    with pytest.raises(ConfigError, match="not a whole multiple"):
        substeps_for(m, 0.001)


def test_one_control_step_spans_the_control_period() -> None:
    env = Env(load_model("arm"), EnvConfig(control_period_s=0.04))
    home = env.reset()
    target = home.q.copy()
    target[0] += 0.2
    s = env.step(target)
    assert s.t == pytest.approx(0.04)
    assert env.n_substeps == round(0.04 / env.model.opt.timestep)
    for _ in range(40):
        s = env.step(target)
    assert s.q[0] == pytest.approx(target[0], abs=0.02)  # the pan servo tracks its target
    assert np.abs(s.dq).max() < 0.05


def test_instability_is_reported_not_returned() -> None:
    env = Env(_model(), EnvConfig(control_period_s=0.04, max_joint_speed=50.0))
    env.reset(np.zeros(2))
    with pytest.raises(SimulationError, match="NaN or inf"):
        env.step(np.array([np.nan, 0.0]))
    env.reset(np.zeros(2))
    env.data.qvel[:] = 1e6  # an exploded state
    with pytest.raises(SimulationError, match=r"exploded|unstable"):
        env.step(np.zeros(2))
    slow = Env(_model(), EnvConfig(control_period_s=0.04, max_joint_speed=0.5))
    slow.reset(np.array([0.6, 0.0]))
    with pytest.raises(SimulationError, match=r"exploded at t = 0.040 s: joint speed"):
        slow.step(np.array([2.0, 0.0]))
    env.reset(np.zeros(2))
    env.data.qpos[0] = np.inf
    with pytest.raises(SimulationError, match="non-finite"):
        env.step(np.zeros(2))  # MuJoCo resets such a state itself; the warning tells
    with pytest.raises(SimulationError, match="shape"):
        env.step(np.zeros(3))


def test_contacts_are_classified() -> None:
    m = _model()
    env = Env(m)
    assert [m.geom(int(g)).name for g in env.classes.obstacle] == ["wall"]
    assert [m.geom(int(g)).name for g in env.classes.floor] == ["floor"]
    # the base is welded to the world: it is no robot geom, so resting on things never counts
    assert "base_geom" not in {m.geom(int(g)).name for g in env.classes.robot}
    env.reset(np.array([0.0, 0.0]))  # rod horizontal: it passes through the wall
    c = env.contacts()
    assert c.obstacle >= 1 and c.floor == 0 and c.self_ == 0
    env.reset(np.array([1.45, 0.0]))  # hanging down: the tip is in the floor
    c = env.contacts()
    assert c.floor >= 1 and c.obstacle == 0
    env.reset(np.array([0.6, 0.0]))  # clear of everything
    assert env.contacts() == type(c)(0, 0, 0)


def _expert(scene: Scene, model: mujoco.MjModel, cfg: RolloutConfig) -> ArmExpertPolicy:
    return ArmReachTask().stage(scene, model).expert(cfg.settings())


def test_same_seed_gives_identical_trace() -> None:
    scene = scene_from_seed("arm", 1_000_003)
    cfg = RolloutConfig(max_time_s=1.2)
    traces = []
    for _ in range(2):
        model = compile_scene(scene)
        res = run_episode(scene, _expert(scene, model, cfg), cfg, model=model, record=True)
        traces.append(
            (np.array([o.q for o in res.observations]), np.array(res.targets), res.summary())
        )
    np.testing.assert_array_equal(traces[0][0], traces[1][0])
    np.testing.assert_array_equal(traces[0][1], traces[1][1])
    assert traces[0][2] == traces[1][2]
    assert len(traces[0][0]) > 10
    # and the noise of datagen is reproducible from its generator
    runs = []
    for _ in range(2):
        model = compile_scene(scene)
        res = run_episode(
            scene,
            _expert(scene, model, cfg),
            cfg,
            model=model,
            record=True,
            action_noise=0.02,
            rng=np.random.default_rng(5),
        )
        runs.append(np.array([o.q for o in res.observations]))
    np.testing.assert_array_equal(runs[0], runs[1])
    assert not np.array_equal(runs[0], traces[0][0])
