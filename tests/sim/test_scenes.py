"""Scenes: seeded, within their ranges, start and goal free, MJCF round trip."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from robopfnn.errors import ConfigError
from sim.arm.scenes import SceneConfig, scene_from_seed
from sim.env import GeomClasses
from sim.robot import EE_SITE, OBSTACLE_GROUP
from sim.scene import Obstacle, Scene, compile_scene, load_mjcf, load_scene_json, save_mjcf

SEEDS = range(1_000_000, 1_000_006)


def _clearance_at(model: mujoco.MjModel, q: tuple[float, ...]) -> float:
    """Smallest robot-obstacle distance at pose q, by brute force over all geom pairs."""
    data = mujoco.MjData(model)
    data.qpos[model.jnt_qposadr[model.actuator_trnid[:, 0]]] = q
    mujoco.mj_forward(model, data)
    cls = GeomClasses(model)
    return min(
        mujoco.mj_geomDistance(model, data, int(r), int(o), 1.0, None)
        for r in cls.robot
        for o in cls.obstacle
    )


@pytest.mark.parametrize("seed", SEEDS)
def test_start_and_goal_are_free(seed: int) -> None:
    cfg = SceneConfig()
    scene = scene_from_seed("arm", seed, cfg)
    model = compile_scene(scene)
    assert cfg.n_obstacles[0] <= len(scene.obstacles) <= cfg.n_obstacles[1]
    assert int((model.geom_group == OBSTACLE_GROUP).sum()) == len(scene.obstacles)
    assert _clearance_at(model, scene.q_start) >= cfg.clearance_m - 1e-9
    assert _clearance_at(model, scene.q_goal) >= cfg.clearance_m - 1e-9
    # the witness pose really puts the end effector on the goal
    data = mujoco.MjData(model)
    data.qpos[model.jnt_qposadr[model.actuator_trnid[:, 0]]] = scene.q_goal
    mujoco.mj_forward(model, data)
    np.testing.assert_allclose(data.site(EE_SITE).xpos, scene.goal, atol=1e-4)
    np.testing.assert_allclose(data.site("goal").xpos, scene.goal, atol=1e-12)
    for ob in scene.obstacles:
        assert ob.distance_to_point(np.asarray(scene.goal)) >= cfg.clearance_m
        lo, hi = cfg.half_size
        assert all(lo - 1e-4 <= s <= hi + 1e-4 for s in ob.size if s)


def test_same_seed_same_scene_and_ranges_respected() -> None:
    a = scene_from_seed("arm", 7)
    b = scene_from_seed("arm", 7)
    assert a == b
    assert scene_from_seed("arm", 8) != a
    cfg = SceneConfig(n_obstacles=(2, 2), half_size=(0.03, 0.03), kinds=("sphere",))
    s = scene_from_seed("arm", 7, cfg)
    assert len(s.obstacles) == 2
    assert all(o.kind == "sphere" and o.size[0] == pytest.approx(0.03) for o in s.obstacles)
    with pytest.raises(ConfigError, match="obstacle kinds"):
        SceneConfig(kinds=("cone",))
    with pytest.raises(ConfigError, match="count range"):
        SceneConfig(n_obstacles=(4, 2))


def test_mjcf_round_trip(tmp_path: Path) -> None:
    scene = scene_from_seed("arm", 1_000_001)
    model = compile_scene(scene)
    path = save_mjcf(scene, tmp_path / "scene.xml")
    back = load_mjcf(path)
    assert back.ngeom == model.ngeom and back.nbody == model.nbody and back.nu == model.nu
    for name in ("geom_type", "geom_group", "geom_contype", "geom_conaffinity"):
        np.testing.assert_array_equal(getattr(back, name), getattr(model, name))
    for name in ("geom_pos", "geom_size", "body_pos", "geom_quat", "jnt_range", "body_mass"):
        np.testing.assert_allclose(getattr(back, name), getattr(model, name), atol=1e-6)
    # obstacle geometry is stored exactly
    obs = model.geom_group == OBSTACLE_GROUP
    np.testing.assert_array_equal(back.geom_pos[obs], model.geom_pos[obs])
    np.testing.assert_array_equal(back.geom_size[obs], model.geom_size[obs])
    assert load_scene_json(path.with_suffix(".json")) == scene
    # a second save of the loaded spec is a fixed point
    again = mujoco.MjSpec.from_file(str(path))
    assert again.to_xml() == path.read_text()


@pytest.mark.parametrize(
    ("ob", "point", "expected"),
    [
        (Obstacle("sphere", (0.0, 0.0, 0.0), (0.1, 0.0, 0.0)), (0.3, 0.0, 0.0), 0.2),
        (Obstacle("box", (0.0, 0.0, 0.0), (0.1, 0.2, 0.3)), (0.0, 0.5, 0.0), 0.3),
        (Obstacle("box", (0.0, 0.0, 0.0), (0.1, 0.2, 0.3)), (0.0, 0.0, 0.0), -0.1),
        (
            Obstacle("box", (0.0, 0.0, 0.0), (0.1, 0.1, 0.1), yaw=np.pi / 4),
            (0.3, 0.0, 0.0),
            0.3 - 0.1 * np.sqrt(2),
        ),
        (Obstacle("cylinder", (0.0, 0.0, 0.0), (0.1, 0.2, 0.0)), (0.4, 0.0, 0.0), 0.3),
        (Obstacle("cylinder", (0.0, 0.0, 0.0), (0.1, 0.2, 0.0)), (0.0, 0.0, 0.5), 0.3),
        (
            Obstacle("cylinder", (0.0, 0.0, 0.0), (0.1, 0.2, 0.0)),
            (0.4, 0.0, 0.6),
            np.hypot(0.3, 0.4),
        ),
    ],
)
def test_obstacle_point_distance_analytic(ob: Obstacle, point: tuple, expected: float) -> None:
    assert ob.distance_to_point(np.asarray(point)) == pytest.approx(expected, abs=1e-9)


def test_obstacle_point_distance_matches_mujoco() -> None:
    rng = np.random.default_rng(0)
    base = scene_from_seed("arm", 3)
    for kind in ("box", "cylinder", "sphere"):
        ob = Obstacle(kind, (0.2, 0.1, 0.1), (0.04, 0.03, 0.05), yaw=0.7 if kind == "box" else 0.0)
        model = compile_scene(Scene("arm", (ob,), base.goal, base.q_start))
        gid = int(np.flatnonzero(model.geom_group == OBSTACLE_GROUP)[0])
        for _ in range(5):
            p = np.array([0.2, 0.1, 0.1]) + rng.uniform(-0.15, 0.15, 3)
            # a tiny probe sphere at p: mj_geomDistance(obstacle, probe) + its radius
            d = _probe_distance(model, gid, p)
            if d > 0.002:
                assert ob.distance_to_point(p) == pytest.approx(d, abs=2e-4)


def _probe_distance(model: mujoco.MjModel, gid: int, p: np.ndarray) -> float:
    spec = mujoco.MjSpec()
    g = spec.worldbody.add_geom()
    g.type = model.geom_type[gid]
    g.size = model.geom_size[gid]
    g.pos = model.geom_pos[gid]
    g.quat = model.geom_quat[gid]
    probe = spec.worldbody.add_geom()
    probe.type = mujoco.mjtGeom.mjGEOM_SPHERE
    probe.size = [1e-4, 0, 0]
    probe.pos = p
    m = spec.compile()
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    return float(mujoco.mj_geomDistance(m, d, 0, 1, 1.0, None)) + 1e-4
