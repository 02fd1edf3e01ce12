"""Scene files (``sim.scene_file``), MJCF courses and user goals, end to end.

A drawn scene written as a scene file comes back equal and runs the very same episode; a
hand-written file gets the documented defaults (start facing the goal, home joints, obstacles
standing on the floor, the arm's IK witness); every malformed or unrunnable file is refused in
one line naming the file and the key; an MJCF course is read into the scene of the equivalent
TOML file; legged user goals are walked to or refused; and the CLI's scene flags go together
as documented.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pytest

from robopfnn.cli import main
from robopfnn.cli._scene import resolve_scene
from robopfnn.errors import ConfigError, FileFormatError
from sim import robot as robotlib
from sim.registry import task_for
from sim.rollout import run_episode
from sim.scene import Obstacle, compile_scene
from sim.scene_file import load_scene, read_scene_file, write_scene_file

SEEDS = {"arm": 1_000_003, "quadruped": 1_000_003, "biped": 1_000_004}

HEADER = 'format = "robopfnn-scene"\nversion = 1\n'

QUADRUPED_KEEP_OUT = "0.33"
"""The quadruped's footprint radius (0.234 m at home) plus the scenes' clearance (0.1 m)."""


def _summary(task: Any, scene: Any) -> tuple[dict[str, Any], float]:
    """The PFNN episode's summary on ``scene`` and its unrounded final error."""
    stage = task.stage(scene)
    res = run_episode(scene, stage.pfnn(), task.rollout_config(), stage=stage)
    return res.summary(), float(res.final_error_m)


def _write(path: Path, text: str) -> Path:
    path.write_text(HEADER + text, encoding="utf-8")
    return path


def _refusal(path: Path, key: str, what: str) -> str:
    """The ``match=`` pattern of a refusal naming ``path`` and ``key``."""
    return "^" + re.escape(f"{path}: {key}: {what}")


def _home(robot: str) -> tuple[float, ...]:
    """The robot's home joint angles in actuator order, read off its model's home keyframe."""
    model = robotlib.load_model(robot)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, robotlib.home_key_id(model))
    adr = model.jnt_qposadr[model.actuator_trnid[:, 0]]
    return tuple(float(v) for v in data.qpos[adr])


# --- 1. seed -> file -> scene ---------------------------------------------------------------


@pytest.mark.parametrize("robot", sorted(SEEDS))
def test_a_drawn_scene_comes_back_from_its_file_equal(robot: str, tmp_path: Path) -> None:
    task = task_for(robot)
    scene = task.scene(SEEDS[robot])
    p = write_scene_file(scene, tmp_path / f"{robot}.toml", name="drawn", notes="a test")
    task2, back = load_scene(p)
    assert back == scene
    assert type(back) is type(scene)
    assert task2.name == task.name and task2.robot == robot
    spec = read_scene_file(p)
    assert (spec.robot, spec.name, spec.notes, spec.seed) == (
        robot,
        "drawn",
        "a test",
        SEEDS[robot],
    )


@pytest.mark.parametrize("robot", ["arm", "quadruped"])
def test_the_file_runs_the_very_episode_of_the_seed(robot: str, tmp_path: Path) -> None:
    task = task_for(robot)
    scene = task.scene(SEEDS[robot])
    _, from_file = load_scene(write_scene_file(scene, tmp_path / "s.toml"))
    seeded, err_seeded = _summary(task, scene)
    filed, err_filed = _summary(task, from_file)
    assert seeded["success"], seeded  # a real episode, the shipped model's pinned success
    assert filed == seeded
    assert err_filed == err_seeded  # bit for bit, not only to the summary's rounding


def test_cli_scene_file_rollout_matches_the_seed_rollout(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(["scene", "--robot", "quadruped", "--seed", "1000003", "-o", "c.toml"]) == 0
    assert "-> c.toml" in capsys.readouterr().out
    assert main(["rollout", "--scene", "c.toml", "--json", "a.json"]) == 0
    assert main(["rollout", "--robot", "quadruped", "--seed", "1000003", "--json", "b.json"]) == 0
    a = json.loads(Path("a.json").read_text())
    b = json.loads(Path("b.json").read_text())
    keys = ("steps", "final_error_m", "success")
    assert {k: a[k] for k in keys} == {k: b[k] for k in keys}
    assert a["success"] is True and a["robot"] == b["robot"] == "quadruped"
    assert a["scene"] == "scene file c.toml (--scene c.toml)"
    assert b["scene"] == "the scene of seed 1000003 (--seed 1000003)"


# --- 2. hand-written files get the documented defaults --------------------------------------

QUADRUPED_TOML = """robot = "quadruped"
name = "yard"

[goal]
x = 2.0
y = 0.5

[[obstacles]]
kind = "box"
pos = [1.0, -0.3]
size = [0.2, 0.1, 0.15]
yaw = 0.3

[[obstacles]]
kind = "box"
pos = [0.8, 0.8]
size = [0.15, 0.15, 0.2]

[[obstacles]]
kind = "cylinder"
pos = [1.5, -0.6]
size = [0.12, 0.25]
"""


def test_a_hand_written_quadruped_file_gets_its_defaults(tmp_path: Path) -> None:
    task, scene = load_scene(_write(tmp_path / "yard.toml", QUADRUPED_TOML), robot="quadruped")
    assert task.robot == "quadruped"
    assert scene.start == (0.0, 0.0, math.atan2(0.5, 2.0))
    assert scene.goal == (2.0, 0.5, 0.0)
    assert scene.q_start == _home("quadruped")
    assert scene.q_goal == () and scene.terrain is None and scene.seed is None
    assert scene.obstacles == (
        Obstacle("box", (1.0, -0.3, 0.15), (0.2, 0.1, 0.15), 0.3),
        Obstacle("box", (0.8, 0.8, 0.2), (0.15, 0.15, 0.2), 0.0),
        Obstacle("cylinder", (1.5, -0.6, 0.25), (0.12, 0.25, 0.0), 0.0),
    )


def test_a_hand_written_arm_goal_gets_a_witness_posture(tmp_path: Path) -> None:
    p = _write(
        tmp_path / "arm.toml",
        """robot = "arm"

[goal]
x = 0.2
y = 0.1
z = 0.25

[[obstacles]]
kind = "sphere"
pos = [-0.25, 0.2, 0.15]
size = [0.04]
""",
    )
    _, scene = load_scene(p)
    assert scene.goal == (0.2, 0.1, 0.25)
    assert scene.q_start == _home("arm")
    assert scene.obstacles == (Obstacle("sphere", (-0.25, 0.2, 0.15), (0.04, 0.0, 0.0)),)
    assert len(scene.q_goal) == 7 and all(math.isfinite(q) for q in scene.q_goal)
    model = compile_scene(scene)
    data = mujoco.MjData(model)
    data.qpos[model.jnt_qposadr[model.actuator_trnid[:, 0]]] = scene.q_goal
    mujoco.mj_kinematics(model, data)
    ee = data.site(robotlib.EE_SITE).xpos
    assert np.linalg.norm(ee - np.array([0.2, 0.1, 0.25])) <= 0.005


# --- 3. refusals, each naming the file and the key ------------------------------------------

ARM_GOAL = "[goal]\nx = 0.2\ny = 0.1\nz = 0.25\n"
QUAD_GOAL = "[goal]\nx = 2.0\ny = 0.5\n"


@pytest.mark.parametrize(
    ("text", "key", "what"),
    [
        (
            'robot = "arm"\ncolour = "red"\n' + ARM_GOAL,
            "colour",
            "unknown key (known: floor, "
            "format, goal, name, notes, obstacles, robot, seed, start, version)",
        ),
        (
            'robot = "arm"\n' + ARM_GOAL + "w = 1.0\n",
            "goal.w",
            "unknown key (known: joints, x, y, z)",
        ),
        (
            'robot = "arm"\n' + ARM_GOAL + '[[obstacles]]\nkind = "box"\npos = [0.1, 0.2, 0.3]\n'
            'size = [0.1, 0.1, 0.1]\ncolour = "red"\n',
            "obstacles[0].colour",
            "unknown key (known: kind, pos, size, yaw)",
        ),
        (
            'robot = "quadruped"\n[goal]\nx = "two"\ny = 0.5\n',
            "goal.x",
            "must be a finite number, got 'two'",
        ),
        (
            'robot = "quadruped"\n' + QUAD_GOAL + '[[obstacles]]\nkind = "box"\npos = [1.0, 0.0]\n'
            "size = [0.2, 0.2]\n",
            "obstacles[0].size",
            "must hold 3 numbers, got 2",
        ),
        (
            'robot = "quadruped"\n' + QUAD_GOAL + '[[obstacles]]\nkind = "box"\npos = [1.0, 0.0]\n'
            "size = [0.2, -0.1, 0.3]\n",
            "obstacles[0].size",
            "must be positive, got [0.2, -0.1, 0.3]",
        ),
        (
            'robot = "quadruped"\n' + QUAD_GOAL + '[[obstacles]]\nkind = "cylinder"\n'
            "pos = [1.0, 0.0]\nsize = [0.1, 0.3]\nyaw = 0.5\n",
            "obstacles[0].yaw",
            "turns boxes only; a cylinder is round",
        ),
        (
            'robot = "quadruped"\n' + QUAD_GOAL + '[[obstacles]]\nkind = "cone"\npos = [1.0, 0.0]\n'
            "size = [0.1, 0.3]\n",
            "obstacles[0].kind",
            "must be box, cylinder, sphere or capsule, got 'cone'",
        ),
    ],
    ids=[
        "top-key",
        "goal-key",
        "obstacle-key",
        "type",
        "size-length",
        "negative-size",
        "yaw-on-cylinder",
        "kind",
    ],
)
def test_a_malformed_file_is_refused_naming_file_and_key(
    text: str, key: str, what: str, tmp_path: Path
) -> None:
    p = _write(tmp_path / "bad.toml", text)
    with pytest.raises(ConfigError, match=_refusal(p, key, what)) as info:
        load_scene(p)
    assert not isinstance(info.value, FileFormatError)
    assert "\n" not in str(info.value)


def test_wrong_format_version_or_toml_is_a_file_format_error(tmp_path: Path) -> None:
    p = tmp_path / "f.toml"
    p.write_text('format = "robopfnn-course"\nversion = 1\nrobot = "arm"\n' + ARM_GOAL)
    with pytest.raises(
        FileFormatError,
        match="^" + re.escape(f"{p}: format must be 'robopfnn-scene', got 'robopfnn-course'"),
    ):
        load_scene(p)
    p.write_text('format = "robopfnn-scene"\nversion = 2\nrobot = "arm"\n' + ARM_GOAL)
    with pytest.raises(
        FileFormatError, match="^" + re.escape(f"{p}: scene file version 2; this robopfnn reads 1")
    ):
        load_scene(p)
    p.write_text(HEADER + 'robot = "arm"\n[goal\nx = 0.3\n')
    with pytest.raises(FileFormatError, match="^" + re.escape(f"{p}: not a TOML scene file: ")):
        load_scene(p)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (
            '[[obstacles]]\nkind = "box"\npos = [0.2, 0.1]\nsize = [0.1, 0.1, 0.3]\n',
            f"obstacles[0]: within {QUADRUPED_KEEP_OUT} m of the start, where the robot stands",
        ),
        (
            '[[obstacles]]\nkind = "box"\npos = [2.0, 0.5]\nsize = [0.3, 0.3, 0.3]\n',
            "goal 2,0.5 is inside obstacle 0 (box at 2,0.5): the robot needs "
            f"{QUADRUPED_KEEP_OUT} m round it",
        ),
        (
            '[[obstacles]]\nkind = "box"\npos = [1.0, -0.5]\nsize = [0.1, 0.1, 0.025]\n',
            "obstacles[0]: its top at 0.050 m is below the base (0.152 m), where the ray fan that "
            "sees obstacles runs: make it taller",
        ),
        (
            '[[obstacles]]\nkind = "sphere"\npos = [1.0, -0.5, 0.3]\nsize = [0.2]\n',
            "obstacles[0].kind: the legged features see boxes, vertical cylinders and vertical "
            "capsules only, not a sphere",
        ),
    ],
    ids=["overlaps-start", "goal-inside", "too-low", "sphere"],
)
def test_a_legged_file_the_robot_cannot_run_is_refused(
    text: str, message: str, tmp_path: Path
) -> None:
    p = _write(tmp_path / "legged.toml", 'robot = "quadruped"\n' + QUAD_GOAL + text)
    with pytest.raises(ConfigError, match="^" + re.escape(f"{p}: {message}") + "$"):
        load_scene(p)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[goal]\nx = 2\ny = 0\nz = 0.2\n", "goal: (2.0, 0.0, 0.2) is out of the arm's reach"),
        (
            ARM_GOAL + '[[obstacles]]\nkind = "sphere"\npos = [0.2, 0.1, 0.25]\nsize = [0.05]\n',
            "goal: (0.2, 0.1, 0.25) is inside obstacles[0]",
        ),
    ],
    ids=["out-of-reach", "inside-obstacle"],
)
def test_an_arm_file_with_a_goal_it_cannot_have_is_refused(
    text: str, message: str, tmp_path: Path
) -> None:
    p = _write(tmp_path / "arm.toml", 'robot = "arm"\n' + text)
    with pytest.raises(ConfigError, match="^" + re.escape(f"{p}: {message}") + "$"):
        load_scene(p)


def test_a_file_of_another_robot_is_refused(tmp_path: Path) -> None:
    p = _write(tmp_path / "q.toml", QUADRUPED_TOML)
    with pytest.raises(
        ConfigError,
        match="^" + re.escape(f"{p}: a scene of the quadruped, not of the biped (--robot)") + "$",
    ):
        load_scene(p, robot="biped")


def test_a_file_of_an_unknown_robot_is_refused_naming_the_file(tmp_path: Path) -> None:
    p = _write(tmp_path / "dog.toml", 'robot = "dog"\n' + QUAD_GOAL)
    with pytest.raises(ConfigError, match="^" + re.escape(f"{p}: ") + ".*'dog'"):
        load_scene(p)


# --- 4. an MJCF course is the scene of the same TOML -----------------------------------------

COURSE_XML = """<mujoco model="course">
  <compiler angle="radian"/>
  <worldbody>
    <geom name="floor" type="plane" size="5 5 0.1"/>
    <geom name="crate" type="box" pos="1.0 -0.3 0.15" size="0.2 0.1 0.15" euler="0 0 0.3"/>
    <body name="post" pos="0.8 0.8 0">
      <geom name="bin" type="cylinder" pos="0 0 0.25" size="0.12 0.25"/>
    </body>
  </worldbody>
</mujoco>
"""

COURSE_TOML = """robot = "quadruped"

[goal]
x = 2.0
y = 0.5

[[obstacles]]
kind = "box"
pos = [1.0, -0.3, 0.15]
size = [0.2, 0.1, 0.15]
yaw = 0.3

[[obstacles]]
kind = "cylinder"
pos = [0.8, 0.8, 0.25]
size = [0.12, 0.25]
"""


def test_an_mjcf_course_reads_into_the_scene_of_the_same_toml(tmp_path: Path) -> None:
    xml = tmp_path / "course.xml"
    xml.write_text(COURSE_XML)
    task, from_xml, label = resolve_scene("quadruped", xml, "2,0.5", None, None)
    assert task.robot == "quadruped"
    assert label == f"MJCF course {xml} (--scene {xml} --goal=2,0.5)"
    _, from_toml, _ = resolve_scene(
        None, _write(tmp_path / "course.toml", COURSE_TOML), None, None, None
    )
    assert from_xml.goal == from_toml.goal == (2.0, 0.5, 0.0)
    assert from_xml.start == from_toml.start == (0.0, 0.0, math.atan2(0.5, 2.0))
    assert from_xml.q_start == from_toml.q_start
    assert from_xml.terrain is None and from_toml.terrain is None
    assert len(from_xml.obstacles) == len(from_toml.obstacles) == 2
    for a, b in zip(from_xml.obstacles, from_toml.obstacles, strict=True):
        assert a.kind == b.kind
        assert a.pos == pytest.approx(b.pos, abs=1e-12)
        assert a.size == pytest.approx(b.size, abs=1e-12)
        assert a.yaw == pytest.approx(b.yaw, abs=1e-12)


def test_an_mjcf_course_is_checked_like_a_scene_file(tmp_path: Path) -> None:
    xml = tmp_path / "balls.xml"
    xml.write_text(
        '<mujoco><worldbody><geom type="plane" size="5 5 0.1"/>'
        '<geom type="sphere" pos="1 -0.5 0.3" size="0.2"/></worldbody></mujoco>'
    )
    with pytest.raises(
        ConfigError,
        match="^"
        + re.escape(
            f"{xml}: obstacles[0].kind: the legged features see boxes, vertical cylinders and "
            "vertical capsules only, not a sphere"
        )
        + "$",
    ):
        resolve_scene("quadruped", xml, "2,0.5", None, None)


# --- 5. user goals on legged robots ---------------------------------------------------------


@pytest.mark.parametrize(
    ("robot", "goal", "obstacles", "seed"),
    [("quadruped", "1.5,0.5", None, None), ("biped", "2,-1", 4, 7)],
)
def test_a_legged_robot_walks_to_a_goal_of_yours(
    robot: str, goal: str, obstacles: int | None, seed: int | None
) -> None:
    task = task_for(robot)
    scene = task.scene_for_goal(goal, obstacles, seed)
    x, y = (float(v) for v in goal.split(","))
    assert scene.goal[:2] == (x, y)
    if obstacles is None:  # among the default scene's obstacles
        assert scene.obstacles == task.default_scene().obstacles
    else:
        assert len(scene.obstacles) == obstacles
        assert scene.start == (0.0, 0.0, pytest.approx(math.atan2(y, x), abs=1e-4))
    s, _ = _summary(task, scene)
    assert s["success"] is True and s["fell"] is False, s


def _quad_default_obstacle() -> Obstacle:
    return task_for("quadruped").default_scene().obstacles[0]


@pytest.mark.parametrize(
    ("goal", "message"),
    [
        (
            "0.05,0",
            "goal 0.05,0 is 0.05 m from the start: nearer than the robot's footprint "
            f"({QUADRUPED_KEEP_OUT} m)",
        ),
        ("30,0", "goal 30,0 is 30.0 m from the start: out of range (at most 10 m)"),
        (
            "1,2,3",
            "goal '1,2,3': a heading at the goal is not judged by the walk (its verdict "
            "is the base's position); give X,Y",
        ),
        ("abc", "malformed goal 'abc': expected two finite numbers X,Y in metres"),
    ],
    ids=["too-near", "too-far", "heading", "malformed"],
)
def test_a_legged_goal_of_yours_is_refused(goal: str, message: str) -> None:
    with pytest.raises(ConfigError, match="^" + re.escape(message) + "$"):
        task_for("quadruped").scene_for_goal(goal, None, None)


def test_a_legged_goal_inside_a_default_obstacle_is_refused() -> None:
    ob = _quad_default_obstacle()
    x, y = ob.pos[0], ob.pos[1]
    with pytest.raises(
        ConfigError,
        match="^"
        + re.escape(
            f"goal {x:g},{y:g} is inside obstacle 0 ({ob.kind} at {x:g},{y:g}): the robot needs "
            f"{QUADRUPED_KEEP_OUT} m round it"
        )
        + "$",
    ):
        task_for("quadruped").scene_for_goal(f"{x},{y}", None, None)


def test_legged_obstacles_need_a_goal() -> None:
    with pytest.raises(
        ConfigError,
        match="^"
        + re.escape("--obstacles places obstacles round a goal: it needs --goal X,Y")
        + "$",
    ):
        task_for("quadruped").scene_for_goal(None, 3, None)


# --- 6. the CLI's scene flags ---------------------------------------------------------------


def _fails(argv: list[str], capsys: pytest.CaptureFixture[str], message: str) -> None:
    capsys.readouterr()
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err == f"robopfnn {argv[0]}: error: {message}\n"


def test_cli_scene_flags_that_do_not_go_together(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)
    _fails(["scene", "--robot", "quadruped"], capsys, "give -o FILE.toml, --png FILE.png or both")
    assert not list(tmp_path.iterdir())
    _write(tmp_path / "c.toml", QUADRUPED_TOML)
    _fails(
        ["rollout", "--scene", "c.toml", "--goal=1,1"],
        capsys,
        "c.toml holds its goal: --goal goes with an MJCF course",
    )
    _fails(
        ["rollout", "--scene", "c.toml", "--seed", "3"],
        capsys,
        "--scene gives the obstacles: --obstacles and --seed go without it",
    )
    (tmp_path / "course.xml").write_text(COURSE_XML)
    _fails(
        ["rollout", "--scene", "course.xml"],
        capsys,
        "course.xml is an MJCF course, obstacles only: give its --goal too",
    )
    _fails(
        ["rollout", "--robot", "biped", "--scene", "c.toml"],
        capsys,
        "c.toml: a scene of the quadruped, not of the biped (--robot)",
    )


def test_cli_evaluate_on_a_folder_of_scene_files(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)
    for name, goal, seed in (("a", "1.5,0.3", 1), ("b", "1.2,-0.6", 2)):
        assert (
            main(
                [
                    "scene",
                    "--robot",
                    "quadruped",
                    f"--goal={goal}",
                    "--obstacles",
                    "1",
                    "--seed",
                    str(seed),
                    "-o",
                    f"mine/{name}.toml",
                ]
            )
            == 0
        )
    (tmp_path / "mine" / "notes.txt").write_text("not a scene")
    assert main(["evaluate", "--scene", "mine", "-o", "out"]) == 0
    assert "on 2 scenes of yours" in capsys.readouterr().out
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    files = [str(Path("mine") / "a.toml"), str(Path("mine") / "b.toml")]
    assert report["scene_files"] == files
    assert report["config"]["robot"] == "quadruped" and report["config"]["episodes"] == 2
    assert [e["scene"] for e in report["pfnn"]["episodes"]] == files
    assert [e["seed"] for e in report["pfnn"]["episodes"]] == [1, 2]
    assert report["pfnn"]["n"] == 2


def test_a_scene_set_is_one_robots_files_in_name_order(tmp_path: Path) -> None:
    from sim.scene_file import load_scene_set

    empty = re.escape(f"{tmp_path}: the folder holds no scene files")
    with pytest.raises(ConfigError, match=empty):
        load_scene_set(tmp_path)
    write_scene_file(task_for("arm").scene(3), tmp_path / "b.toml")
    write_scene_file(task_for("arm").scene(4), tmp_path / "a.toml")
    got = load_scene_set(tmp_path)
    assert [name for name, _ in got] == [str(tmp_path / "a.toml"), str(tmp_path / "b.toml")]
    assert [sc.seed for _, sc in got] == [4, 3]
    write_scene_file(task_for("quadruped").scene(3), tmp_path / "c.toml")
    with pytest.raises(ConfigError, match=r"scenes of several robots \(arm, quadruped\)"):
        load_scene_set(tmp_path)
