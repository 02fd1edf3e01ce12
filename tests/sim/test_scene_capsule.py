"""Vertical capsule obstacles wherever a scene is read: the obstacle's geometry against MuJoCo's,
scene files and MJCF courses that give the same scene, the arm's features and expert, the legged
robots' ray fan and route, and the refusals, each naming the file and the key or geom."""

from __future__ import annotations

import itertools
import math
import re
from dataclasses import replace
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pytest

from robopfnn.cli._scene import resolve_scene
from robopfnn.errors import ConfigError
from sim import robot as robotlib
from sim.arm.scenes import _Checker
from sim.legged import kernels
from sim.legged.features import LeggedFeatureConfig, base_pose, obstacle_fan, terrain_heights
from sim.legged.route import obstacle_footprint
from sim.registry import task_for
from sim.rollout import run_episode
from sim.scene import ALL_KINDS, GEOM_TYPE, KINDS, Obstacle, Scene, compile_scene
from sim.scene_file import load_scene, write_scene_file
from sim.scene_plot import obstacle_outline, obstacle_top, plot_scene

HEADER = 'format = "robopfnn-scene"\nversion = 1\n'
PROBE_R = 1e-4
"""Radius [m] of the sphere that stands for a point in MuJoCo's distance queries."""

ARM_GOAL = (0.15, 0.2, 0.2)
ARM_CAPSULE = Obstacle("capsule", (0.185, 0.1, 0.1), (0.02, 0.08, 0.0))
"""A post standing on the floor across the end effector's straight path from home to
:data:`ARM_GOAL` (that path passes 1.6 cm inside it)."""
ARM_TOML = """robot = "arm"

[goal]
x = 0.15
y = 0.2
z = 0.2

[[obstacles]]
kind = "capsule"
pos = [0.185, 0.1, 0.1]
size = [0.02, 0.08]
"""
ARM_XML = """<mujoco model="arm course">
  <worldbody>
    <geom name="floor" type="plane" size="2 2 0.1"/>
    <body name="stand" pos="0.185 0.1 0">
      <geom name="post" type="capsule" fromto="0 0 0.02 0 0 0.18" size="0.02"/>
    </body>
  </worldbody>
</mujoco>
"""

LEGGED_GOAL = (2.0, 0.5)
LEGGED_CAPSULE = Obstacle("capsule", (1.0, 0.25, 0.27), (0.12, 0.15, 0.0))
"""A post 0.54 m tall standing on the floor halfway along the straight line to the goal."""
LEGGED_TOML = """robot = "{robot}"

[goal]
x = 2.0
y = 0.5

[[obstacles]]
kind = "capsule"
pos = [1.0, 0.25]         # z left out: standing on the floor
size = [0.12, 0.15]
"""
LEGGED_XML = """<mujoco model="legged course">
  <worldbody>
    <geom name="floor" type="plane" size="5 5 0.1"/>
    <geom name="post" type="capsule" fromto="1 0.25 0.42 1 0.25 0.12" size="0.12"/>
  </worldbody>
</mujoco>
"""


def _write(path: Path, text: str) -> Path:
    path.write_text(HEADER + text, encoding="utf-8")
    return path


def _exactly(message: str) -> str:
    return "^" + re.escape(message) + "$"


def _stage(task: Any, scene: Scene) -> Any:
    """The task's stage of ``scene`` (its robot family's own class, with its ``route``, ...)."""
    return task.stage(scene)


def _arm_start_ee() -> np.ndarray:
    """The arm's end effector at its home pose, world frame [m]."""
    scene = task_for("arm").default_scene()
    model = compile_scene(Scene("arm", (), scene.goal, scene.q_start))
    data = mujoco.MjData(model)
    data.qpos[model.jnt_qposadr[model.actuator_trnid[:, 0]]] = scene.q_start
    mujoco.mj_kinematics(model, data)
    return np.array(data.site(robotlib.EE_SITE).xpos)


# --- 1. the obstacle ------------------------------------------------------------------------


def test_capsule_is_representable_but_not_drawn() -> None:
    assert KINDS == ("box", "cylinder", "sphere")  # what seeded arm scenes draw, unchanged
    assert ALL_KINDS == (*KINDS, "capsule")
    assert GEOM_TYPE["capsule"] == mujoco.mjtGeom.mjGEOM_CAPSULE


def _mujoco_distance(ob: Obstacle, points: np.ndarray) -> tuple[np.ndarray, float]:
    """Signed distances [m] from ``points`` ``(N, 3)`` to ``ob`` by ``mj_geomDistance`` (a tiny
    probe sphere at each point, its radius added back), and the top of the compiled geom's
    bounding box [m]."""
    scene = Scene("arm", (ob,), (0.0, 0.0, 1.0), ())
    spec = mujoco.MjSpec()
    spec.worldbody.add_site(name=robotlib.GOAL_SITE)
    model_scene = compile_scene(scene, lambda: spec)
    g = int(np.flatnonzero(model_scene.geom_type == int(mujoco.mjtGeom.mjGEOM_CAPSULE))[0])
    data_scene = mujoco.MjData(model_scene)
    mujoco.mj_kinematics(model_scene, data_scene)
    top = float(
        data_scene.geom_xpos[g][2] + model_scene.geom_aabb[g][2] + model_scene.geom_aabb[g][5]
    )
    probe_spec = mujoco.MjSpec()
    cap = probe_spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_CAPSULE)
    cap.size, cap.pos = list(model_scene.geom_size[g]), list(model_scene.geom_pos[g])
    cap.quat = list(model_scene.geom_quat[g])
    probe = probe_spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[PROBE_R, 0, 0])
    out = []
    for p in points:
        probe.pos = list(p)
        m = probe_spec.compile()
        d = mujoco.MjData(m)
        mujoco.mj_kinematics(m, d)
        out.append(mujoco.mj_geomDistance(m, d, 0, 1, 10.0, None) + PROBE_R)
    return np.array(out), top


@pytest.mark.parametrize(
    "ob",
    [
        Obstacle("capsule", (0.2, -0.1, 0.3), (0.05, 0.12, 0.0)),
        Obstacle("capsule", (-1.0, 2.0, 0.5), (0.2, 0.03, 0.0)),
    ],
    ids=["tall", "squat"],
)
def test_capsule_distance_and_top_match_mujoco(ob: Obstacle) -> None:
    rng = np.random.default_rng(4)
    r, h = ob.size[0], ob.size[1]
    centre = np.array(ob.pos)
    spread = np.array([2 * r, 2 * r, h + 2 * r])
    around = rng.uniform(-1.0, 1.0, (40, 3)) * spread
    within = rng.uniform(-0.5, 0.5, (10, 3)) * [r, r, 2 * h + r]  # at most 0.71 r off the axis
    pts = centre + np.concatenate([around, within])
    ours = np.array([ob.distance_to_point(p) for p in pts])
    theirs, top = _mujoco_distance(ob, pts)
    outside, inside = ours > 2 * PROBE_R, ours < -2 * PROBE_R
    assert outside.sum() >= 10 and inside.sum() >= 10
    np.testing.assert_allclose(ours[outside], theirs[outside], atol=1e-6)
    assert np.all(theirs[inside] < 0)
    np.testing.assert_allclose(ours[inside], theirs[inside], atol=1e-6)
    assert ob.top_z == pytest.approx(top, abs=1e-12)
    assert ob.top_z == obstacle_top(ob)  # the scene picture's height of it
    # exact by construction: on the axis above the cap, beside the straight part, at the centre
    assert ob.distance_to_point(centre + np.array([0, 0, h + r + 0.1])) == pytest.approx(0.1)
    assert ob.distance_to_point(centre + np.array([0.3 + r, 0, h])) == pytest.approx(0.3)
    assert ob.distance_to_point(centre) == pytest.approx(-r)


@pytest.mark.parametrize("kind", ALL_KINDS)
def test_the_arm_checker_probe_is_the_compiled_obstacle(kind: str) -> None:
    """The checker's parked probe of each kind, moved and resized by hand (size, bounding box
    and sphere), is the geom MuJoCo compiles for the obstacle and measures the same clearance
    from the arm."""
    q = np.asarray(task_for("arm").default_scene().q_start)
    ee = _arm_start_ee()
    size = {"box": (0.02, 0.03, 0.05), "sphere": (0.02, 0.0, 0.0)}.get(kind, (0.01, 0.1, 0.0))
    ob = Obstacle(kind, (ee[0] + 0.04, ee[1], ee[2] + 0.14), size, 0.4 if kind == "box" else 0.0)
    chk = _Checker.from_spec(robotlib.robot_spec("arm"))
    clearance = chk.obstacle_clearance(ob, q, 0.2)
    compiled = _Checker(compile_scene(Scene("arm", (ob,), (0.2, 0.1, 0.25), tuple(q))))
    g, probe = int(compiled.classes.obstacle[0]), chk.probes[kind]
    assert compiled.model.geom_type[g] == chk.model.geom_type[probe] == GEOM_TYPE[kind]
    np.testing.assert_allclose(chk.model.geom_size[probe], compiled.model.geom_size[g])
    np.testing.assert_allclose(chk.model.geom_aabb[probe], compiled.model.geom_aabb[g], atol=1e-9)
    assert chk.model.geom_rbound[probe] == pytest.approx(compiled.model.geom_rbound[g], abs=1e-9)
    assert compiled.pose(q) == pytest.approx(ee, abs=1e-9)
    want = compiled.clearance(compiled.classes.obstacle, 0.2)
    assert 0.0 < want < 0.2
    assert clearance == pytest.approx(want, abs=1e-6)  # build_spec rounds the yaw quat


# --- 2. scene files and MJCF courses --------------------------------------------------------


def test_an_arm_capsule_file_comes_back_from_its_file_equal(tmp_path: Path) -> None:
    _, scene = load_scene(_write(tmp_path / "arm.toml", ARM_TOML))
    assert scene.obstacles == (ARM_CAPSULE,)
    back = load_scene(write_scene_file(scene, tmp_path / "again.toml"))[1]
    assert back == scene
    assert "size = [0.02, 0.08]" in (tmp_path / "again.toml").read_text()


@pytest.mark.parametrize("robot", ["quadruped", "biped"])
def test_a_legged_capsule_file_stands_on_the_floor_and_comes_back_equal(
    robot: str, tmp_path: Path
) -> None:
    _, scene = load_scene(_write(tmp_path / "c.toml", LEGGED_TOML.format(robot=robot)))
    assert scene.obstacles == (LEGGED_CAPSULE,)  # z = half length + radius: on the floor
    assert scene.obstacles[0].top_z == pytest.approx(0.54)
    back = load_scene(write_scene_file(scene, tmp_path / "again.toml"))[1]
    assert back == scene and type(back) is type(scene)


def _same_scene(a: Any, b: Any) -> None:
    assert (a.robot, a.goal, a.q_start) == (b.robot, b.goal, b.q_start)
    assert getattr(a, "start", None) == getattr(b, "start", None)
    assert len(a.obstacles) == len(b.obstacles) == 1
    oa, ob = a.obstacles[0], b.obstacles[0]
    assert (oa.kind, oa.yaw) == (ob.kind, ob.yaw) == ("capsule", 0.0)
    assert oa.pos == pytest.approx(ob.pos, abs=1e-12)
    assert oa.size == pytest.approx(ob.size, abs=1e-12)
    assert len(a.q_goal) == len(b.q_goal)
    np.testing.assert_allclose(a.q_goal, b.q_goal, atol=1e-6)


@pytest.mark.parametrize(
    ("robot", "toml", "xml", "goal"),
    [
        ("arm", ARM_TOML, ARM_XML, "0.15,0.2,0.2"),
        ("quadruped", LEGGED_TOML.format(robot="quadruped"), LEGGED_XML, "2,0.5"),
        ("biped", LEGGED_TOML.format(robot="biped"), LEGGED_XML, "2,0.5"),
    ],
)
def test_an_mjcf_capsule_course_reads_into_the_scene_of_the_same_toml(
    robot: str, toml: str, xml: str, goal: str, tmp_path: Path
) -> None:
    course = tmp_path / "course.xml"
    course.write_text(xml)
    task, from_xml, label = resolve_scene(robot, course, goal, None, None)
    assert task.robot == robot
    assert label == f"MJCF course {course} (--scene {course} --goal={goal})"
    _, from_toml, _ = resolve_scene(None, _write(tmp_path / "c.toml", toml), None, None, None)
    _same_scene(from_xml, from_toml)


# --- 3. the arm sees a capsule and reaches round it -----------------------------------------


def test_the_arm_features_see_a_capsule_and_the_expert_reaches_round_it(tmp_path: Path) -> None:
    task = task_for("arm")
    _, scene = load_scene(_write(tmp_path / "arm.toml", ARM_TOML))
    start, goal = _arm_start_ee(), np.array(ARM_GOAL)
    path = [start + t * (goal - start) for t in np.linspace(0.0, 1.0, 101)]
    assert min(ARM_CAPSULE.distance_to_point(p) for p in path) < -0.01  # it is in the way
    stage: Any = task.stage(scene)
    data = mujoco.MjData(stage.model)
    data.qpos[stage.qpos_adr] = scene.q_start
    mujoco.mj_forward(stage.model, data)
    obs = stage.observe(data)
    seen = np.flatnonzero(obs.obst_dist < stage.spec.distmax)
    assert len(seen) >= 3  # the links near the post, the rest out of range
    pos = data.xpos[stage.spec.base_body]
    rot = data.xmat[stage.spec.base_body].reshape(3, 3)
    for i in seen:  # each link's nearest point lies that far from the capsule
        on_link = pos + rot @ obs.obst_point[i]
        assert ARM_CAPSULE.distance_to_point(on_link) == pytest.approx(obs.obst_dist[i], abs=1e-5)
        on_capsule = on_link + rot @ (obs.obst_dist[i] * obs.obst_dir[i])
        assert ARM_CAPSULE.distance_to_point(on_capsule) == pytest.approx(0.0, abs=1e-5)
    bare: Any = task.stage(Scene("arm", (), scene.goal, scene.q_start, scene.q_goal))
    np.testing.assert_array_equal(bare.observe(data).obst_dist, stage.spec.distmax)
    cfg = task.rollout_config()
    s = run_episode(scene, stage.expert(cfg.settings()), cfg, stage=stage).summary()
    assert s["success"] is True and s["collisions"] == 0, s
    assert 0.0 < s["min_clearance_m"] < 0.05, s  # it passed near the post


# --- 4. the legged robots see a capsule and walk round it -----------------------------------


def test_the_ray_fan_sees_a_capsule_and_the_route_goes_round_it(tmp_path: Path) -> None:
    task = task_for("quadruped")
    _, scene = load_scene(_write(tmp_path / "q.toml", LEGGED_TOML.format(robot="quadruped")))
    cfg = LeggedFeatureConfig()
    fans = []
    for sc in (scene, replace(scene, obstacles=())):
        stage: Any = task.stage(sc)
        data = mujoco.MjData(stage.model)
        robotlib.reset_home(stage.model, data)
        mujoco.mj_forward(stage.model, data)
        fans.append(obstacle_fan(stage.model, data, stage.spec, base_pose(data, stage.spec), cfg))
    with_post, without = fans
    ahead = int(np.argmin(np.abs(cfg.fan_angles())))  # the start faces the goal, the post
    np.testing.assert_array_equal(without, cfg.fan_range_m)
    # the ray ahead runs through the post's axis at the base's height (its straight part)
    assert with_post[ahead] == pytest.approx(math.hypot(1.0, 0.25) - 0.12, abs=0.01)
    assert np.all(with_post <= without) and with_post[ahead] < without[ahead]

    route = _stage(task, scene).route
    straight = math.hypot(*LEGGED_GOAL)
    assert route.length(np.zeros(2)) > straight + 0.05
    pts = route.path(np.zeros(2))
    dense = np.concatenate(
        [a + np.linspace(0.0, 1.0, 50)[:, None] * (b - a) for a, b in itertools.pairwise(pts)]
    )
    clear = obstacle_footprint(LEGGED_CAPSULE).distance(dense)
    assert clear.min() >= route.inflate - 1e-6  # round the post, never through it


@pytest.mark.parametrize("compiled", [True, False])
def test_the_height_rays_meet_a_capsules_dome_as_mj_ray_does(
    compiled: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Low posts of both round kinds, rays straight down all over them: the heights the
    primitives give at once (the compiled kernel, or numpy without numba) are one mj_ray's
    per point, on the capsules' domes too."""
    if compiled and not kernels.AVAILABLE:
        pytest.skip("numba is not installed")
    monkeypatch.setattr(kernels, "AVAILABLE", compiled)
    task = task_for("quadruped")
    posts = (Obstacle("capsule", (0.8, 0.0, 0.1), (0.1, 0.04, 0.0)),
             Obstacle("capsule", (1.2, 0.3, 0.07), (0.06, 0.02, 0.0)),
             Obstacle("cylinder", (1.0, -0.3, 0.05), (0.08, 0.05, 0.0)))  # fmt: skip
    scene = replace(task.scene(1_000_000), obstacles=posts)
    stage: Any = task.stage(scene)
    assert stage.spec.height_prims is not None  # capsules no longer leave the rays to mj_ray
    assert stage.spec.height_prims.cyl_cap.tolist() == [1.0, 1.0, 0.0]
    rays = replace(stage.spec, height_prims=None)
    data = mujoco.MjData(stage.model)
    mujoco.mj_resetDataKeyframe(stage.model, data, 0)
    mujoco.mj_forward(stage.model, data)
    rng = np.random.default_rng(3)
    domes = 0
    for _ in range(40):
        pose = np.r_[rng.uniform(0.6, 1.4), rng.uniform(-0.5, 0.5), rng.uniform(-3, 3)]
        ang = rng.uniform(-3, 3, 12)
        samples = np.column_stack([rng.normal(0, 0.1, (12, 2)), np.cos(ang), np.sin(ang)])
        fast = terrain_heights(stage.model, data, stage.spec, samples, pose, task.features)
        slow = terrain_heights(stage.model, data, rays, samples, pose, task.features)
        np.testing.assert_allclose(fast, slow, rtol=0, atol=1e-9)
        base_z = float(data.xpos[stage.spec.base_body][2])
        tops = fast + base_z  # world heights of what each ray met
        domes += int(np.sum((tops > 0.14 + 1e-6) & (tops < 0.24 - 1e-6)))  # on the big dome
    assert domes > 0  # some rays met a dome, not its flat top


def test_the_quadruped_walks_round_a_capsule(tmp_path: Path) -> None:
    task = task_for("quadruped")
    _, scene = load_scene(_write(tmp_path / "q.toml", LEGGED_TOML.format(robot="quadruped")))
    stage = task.stage(scene)
    cfg = task.rollout_config()
    s = run_episode(scene, stage.expert(cfg.settings()), cfg, stage=stage).summary()
    assert s["success"] is True and s["collisions"] == 0 and s["fell"] is False, s


def test_a_capsule_scene_is_drawn(tmp_path: Path) -> None:
    _, scene = load_scene(_write(tmp_path / "q.toml", LEGGED_TOML.format(robot="quadruped")))
    outline = obstacle_outline(scene.obstacles[0])
    np.testing.assert_allclose(np.hypot(*(outline - [1.0, 0.25]).T), 0.12, atol=1e-12)
    route = _stage(task_for("quadruped"), scene).route.path(np.zeros(2))
    png = plot_scene(scene, tmp_path / "q.png", route=route)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


# --- 5. refusals ------------------------------------------------------------------------------


@pytest.mark.parametrize(("robot", "goal"), [("arm", "0.15,0.2,0.2"), ("quadruped", "2,0.5")])
def test_a_tilted_capsule_in_mjcf_is_refused_naming_file_and_geom(
    robot: str, goal: str, tmp_path: Path
) -> None:
    course = tmp_path / "tilted.xml"
    course.write_text(
        '<mujoco><worldbody><geom type="plane" size="5 5 0.1"/>'
        '<geom name="leaning" type="capsule" pos="1 -0.5 0.3" size="0.1 0.2" euler="20 0 0"/>'
        "</worldbody></mujoco>"
    )
    with pytest.raises(ConfigError, match=_exactly(
        f"{course}: geom 'leaning' is tilted 20 deg off the vertical; only rotations about "
        "the vertical axis are representable"
    )):  # fmt: skip
        resolve_scene(robot, course, goal, None, None)


LEGGED_REFUSALS = [
    (
        "pos = [1.0, -0.5]\nsize = [0.05, 0.02]\n",
        "obstacles[0]: its top at 0.140 m is below the base (0.152 m), where the ray fan that "
        "sees obstacles runs: make it taller",
    ),
    (
        "pos = [0.25, 0.1]\nsize = [0.1, 0.2]\n",
        "obstacles[0]: within 0.33 m of the start, where the robot stands",
    ),
    (
        "pos = [2.0, 0.5]\nsize = [0.1, 0.2]\n",
        "goal 2,0.5 is inside obstacle 0 (capsule at 2,0.5): the robot needs 0.33 m round it",
    ),
    (
        "pos = [1.0, -0.5]\nsize = [0.1, 0.2, 0.3]\n",
        "obstacles[0].size: must hold 2 numbers, got 3",
    ),
    (
        "pos = [1.0, -0.5]\nsize = [0.1, 0.2]\nyaw = 0.4\n",
        "obstacles[0].yaw: turns boxes only; a capsule is round",
    ),
]


@pytest.mark.parametrize(
    ("obstacle", "message"),
    LEGGED_REFUSALS,
    ids=["below-the-fan", "on-the-start", "on-the-goal", "three-sizes", "yaw"],
)
def test_a_legged_capsule_that_cannot_be_is_refused_naming_file_and_key(
    obstacle: str, message: str, tmp_path: Path
) -> None:
    p = _write(
        tmp_path / "q.toml",
        'robot = "quadruped"\n[goal]\nx = 2.0\ny = 0.5\n[[obstacles]]\nkind = "capsule"\n'
        + obstacle,
    )
    with pytest.raises(ConfigError, match=_exactly(f"{p}: {message}")):
        load_scene(p)


@pytest.mark.parametrize(
    ("obstacle", "message"),
    [
        (
            "pos = [0.15, 0.2, 0.15]\nsize = [0.03, 0.04]\n",
            "goal: (0.15, 0.2, 0.2) is inside obstacles[0]",
        ),
        (
            "pos = [0.15, 0.2, 0.32]\nsize = [0.03, 0.08]\n",
            "goal: (0.15, 0.2, 0.2) is 1.0 cm from obstacles[0]",
        ),
    ],
    ids=["goal-inside", "goal-against"],
)
def test_an_arm_capsule_on_the_goal_is_refused(obstacle: str, message: str, tmp_path: Path) -> None:
    p = _write(
        tmp_path / "arm.toml",
        'robot = "arm"\n[goal]\nx = 0.15\ny = 0.2\nz = 0.2\n[[obstacles]]\nkind = "capsule"\n'
        + obstacle,
    )
    with pytest.raises(ConfigError, match=_exactly(f"{p}: {message}")):
        load_scene(p)


def test_an_arm_capsule_on_the_start_pose_is_refused(tmp_path: Path) -> None:
    ee = [float(v) for v in _arm_start_ee()]
    p = _write(
        tmp_path / "arm.toml",
        'robot = "arm"\n[goal]\nx = 0.15\ny = 0.2\nz = 0.2\n[[obstacles]]\nkind = "capsule"\n'
        f"pos = [{ee[0]!r}, {ee[1]!r}, {ee[2]!r}]\nsize = [0.02, 0.03]\n",
    )
    with pytest.raises(
        ConfigError,
        match="^" + re.escape(f"{p}: obstacles[0]: touches the arm at its start pose ("),
    ):
        load_scene(p)
