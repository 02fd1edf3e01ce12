"""Seeded legged scenes: determinism, free start and goal, distances, clean compiles, MJCF."""

from __future__ import annotations

import json
import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from robopfnn.errors import ConfigError
from sim import robot as robotlib
from sim.env import GeomClasses
from sim.legged.route import FloorRoute, obstacle_footprint
from sim.legged.scenes import (
    Footprint,
    LeggedScene,
    LeggedSceneConfig,
    compile_legged_scene,
    legged_scene_from_seed,
    load_legged_scene_json,
    robot_footprint,
    save_legged_mjcf,
)
from sim.scene import load_mjcf

EVAL_SEED_BASE = 1_000_000  # seeds from here on are held out for evaluation (sim)
SEEDS = [0, 1, 2, 3, 4, 5, 6, 7, EVAL_SEED_BASE, EVAL_SEED_BASE + 1]
TERRAIN = LeggedSceneConfig(terrain_amplitude_m=0.03)


@pytest.fixture(scope="module")
def footprint() -> Footprint:
    return robot_footprint(robotlib.load_model("quadruped"), robotlib.robot_info("quadruped"))


def test_same_seed_same_scene_other_seed_other_scene() -> None:
    a = legged_scene_from_seed("quadruped", 42)
    assert a == legged_scene_from_seed("quadruped", 42)
    assert a != legged_scene_from_seed("quadruped", 43)
    assert a.seed == 42
    t = legged_scene_from_seed("quadruped", 42, TERRAIN)
    assert t == legged_scene_from_seed("quadruped", 42, TERRAIN) and t.terrain is not None


def test_footprint_of_the_quadruped_matches_its_mjcf(footprint: Footprint) -> None:
    # trunk box 0.16 x 0.05; hip servos reach y = 0.05 + 0.02 + 0.017 = 0.087; thighs
    # (capsule r 0.012) sit at y = 0.095; the home key holds the trunk at 0.152 m
    assert footprint.half_width == pytest.approx(0.095 + 0.012 + 0.005, abs=0.01)
    assert footprint.half_length >= 0.16
    assert footprint.radius >= math.hypot(0.16, 0.05)
    assert footprint.base_height == pytest.approx(0.152)


@pytest.mark.parametrize("seed", SEEDS)
def test_scenes_are_free_spaced_and_routed(seed: int, footprint: Footprint) -> None:
    cfg = LeggedSceneConfig()
    sc = legged_scene_from_seed("quadruped", seed)
    assert isinstance(sc, LeggedScene)
    assert cfg.n_obstacles[0] <= len(sc.obstacles) <= cfg.n_obstacles[1]
    dist = float(np.linalg.norm(sc.goal_xy - sc.start_xy))
    assert cfg.goal_distance[0] <= dist <= cfg.goal_distance[1]
    assert sc.goal[2] == 0.0 and -math.pi <= sc.start[2] <= math.pi
    home = robotlib.load_model("quadruped").key_ctrl[0]
    np.testing.assert_allclose(sc.q_start, home)
    for ob in sc.obstacles:
        assert ob.kind in ("box", "cylinder")
        assert ob.top_z > footprint.base_height  # taller than a step, and than the trunk
        assert ob.pos[2] - (ob.size[2] if ob.kind == "box" else ob.size[1]) == pytest.approx(0)
        fp = obstacle_footprint(ob)
        for p in (sc.start_xy, sc.goal_xy):
            assert float(fp.distance(p)) >= footprint.radius + cfg.clearance_m
    route = FloorRoute(sc, footprint.half_width, cfg.route_margin_m)
    assert dist + 1e-3 < route.length(sc.start_xy) < math.inf  # must go round


@pytest.mark.parametrize("seed", [0, 5])
@pytest.mark.parametrize("cfg", [LeggedSceneConfig(), TERRAIN], ids=["flat", "terrain"])
def test_compiles_at_the_start_pose_and_stands_without_warnings(
    seed: int, cfg: LeggedSceneConfig
) -> None:
    sc = legged_scene_from_seed("quadruped", seed, cfg)
    model = compile_legged_scene(sc)
    data = mujoco.MjData(model)
    robotlib.reset_home(model, data)
    trunk = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "trunk")
    x, y, yaw = sc.start
    np.testing.assert_allclose(data.xpos[trunk][:2], [x, y], atol=1e-9)
    fwd = data.xmat[trunk].reshape(3, 3)[:, 0]
    assert math.atan2(fwd[1], fwd[0]) == pytest.approx(yaw, abs=1e-6)
    classes = GeomClasses(model)
    assert len(classes.obstacle) == len(sc.obstacles)
    for g in classes.obstacle:
        assert model.geom_contype[g] == robotlib.OBSTACLE_CONTYPE
        assert model.geom_conaffinity[g] == robotlib.OBSTACLE_CONAFFINITY
    for _ in range(1000):  # 2 s holding the home pose
        mujoco.mj_step(model, data)
    assert [w.number for w in data.warning] == [0] * len(data.warning)
    up = data.xmat[trunk].reshape(3, 3)[:, 2]
    assert up[2] > 0.99
    ground = float(sc.terrain.height(np.array([x, y]))) if sc.terrain else 0.0
    assert data.xpos[trunk][2] - ground == pytest.approx(0.15, abs=0.02)
    for i in range(data.ncon):
        c = data.contact[i]
        assert not (classes.is_obstacle[c.geom1] or classes.is_obstacle[c.geom2])


def test_terrain_heights_in_the_model_match_the_scene() -> None:
    sc = legged_scene_from_seed("quadruped", 9, TERRAIN)
    assert sc.terrain is not None
    model = compile_legged_scene(sc)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    floor = np.zeros(6, np.uint8)
    floor[robotlib.FLOOR_GROUP] = 1
    rng = np.random.default_rng(0)
    heights = []
    for xy in rng.uniform(-1.5, 1.5, (50, 2)) + np.asarray(sc.terrain.centre):
        d = mujoco.mj_ray(
            model, data, np.array([*xy, 1.0]), np.array([0, 0, -1.0]), floor, 1, -1, None
        )
        heights.append((1.0 - d, float(sc.terrain.height(xy))))
    h = np.array(heights)
    np.testing.assert_allclose(h[:, 0], h[:, 1], atol=1e-3)  # triangles vs bilinear
    assert h[:, 1].max() <= TERRAIN.terrain_amplitude_m + 1e-12 and h[:, 1].min() >= 0
    assert np.ptp(h[:, 1]) > 0.01  # it is not flat


@pytest.mark.parametrize("cfg", [LeggedSceneConfig(), TERRAIN], ids=["flat", "terrain"])
def test_mjcf_and_json_round_trip(tmp_path: Path, cfg: LeggedSceneConfig) -> None:
    sc = legged_scene_from_seed("quadruped", 21, cfg)
    path = save_legged_mjcf(sc, tmp_path / "scene.xml")
    assert load_legged_scene_json(path.with_suffix(".json")) == sc
    assert LeggedScene.from_json(json.loads(json.dumps(sc.to_json()))) == sc
    a, b = compile_legged_scene(sc), load_mjcf(path)
    assert (a.ngeom, a.nbody, a.nq, a.nhfield) == (b.ngeom, b.nbody, b.nq, b.nhfield)
    np.testing.assert_allclose(b.geom_pos, a.geom_pos, atol=1e-6)
    np.testing.assert_allclose(b.geom_size, a.geom_size, atol=1e-6)
    np.testing.assert_allclose(b.key_qpos, a.key_qpos, atol=1e-6)
    if a.nhfield:
        np.testing.assert_allclose(b.hfield_data, a.hfield_data, atol=1e-5)


def test_biped_scenes_are_drawn_with_its_own_footprint() -> None:
    sc = legged_scene_from_seed("biped", 4)
    assert sc.robot == "biped"
    model = compile_legged_scene(sc)
    data = mujoco.MjData(model)
    robotlib.reset_home(model, data)
    torso = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "torso")
    np.testing.assert_allclose(data.xpos[torso][:2], sc.start[:2], atol=1e-9)


def test_fixed_base_robot_is_refused() -> None:
    with pytest.raises(ConfigError, match="fixed base"):
        legged_scene_from_seed("arm", 0)


def test_bad_config_is_refused() -> None:
    with pytest.raises(ConfigError):
        LeggedSceneConfig(kinds=("sphere",))
    with pytest.raises(ConfigError):
        LeggedSceneConfig(goal_distance=(3.0, 2.0))
