"""Reading obstacle courses from user MJCF files (sim.scene_mjcf)."""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest

from robopfnn.errors import ConfigError, FileFormatError
from sim.scene import Obstacle
from sim.scene_mjcf import obstacles_from_mjcf

COURSE = """
<mujoco model="course">
  <worldbody>
    <geom name="floor" type="plane" size="10 10 0.1"/>
    <geom name="wall" type="box" pos="1 2 0.5" size="0.4 0.1 0.5" euler="0 0 30"/>
    <geom name="post" type="cylinder" pos="-1 0.5 0.75" size="0.2 0.75"/>
    <geom name="ball" type="sphere" pos="0 -2 0.3" size="0.3" euler="40 10 5"/>
    <geom name="pill" type="capsule" pos="2 -1 0.6" size="0.1 0.5"/>
    <body name="shelf" pos="3 0 0.25">
      <geom name="step" type="box" pos="0.5 0 0.25" size="0.5 0.5 0.25"/>
      <body name="turned" pos="0 1 0" euler="0 0 90">
        <geom type="box" pos="1 0 0" size="0.3 0.2 0.1"/>
      </body>
    </body>
    <body name="robot" pos="0 0 1">
      <freejoint/>
      <geom name="torso" type="ellipsoid" size="0.2 0.1 0.3"/>
      <body name="link" pos="0 0 0.5">
        <geom name="link_geom" type="box" size="0.1 0.1 0.1" euler="30 0 0"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def _write(tmp_path: Path, body: str, name: str = "course.xml") -> Path:
    path = tmp_path / name
    path.write_text(body)
    return path


def _world(geoms: str) -> str:
    return (
        '<mujoco><worldbody><geom name="floor" type="plane" size="5 5 0.1"/>'
        f"{geoms}</worldbody></mujoco>"
    )


def test_reads_static_geoms_in_world_frame(tmp_path: Path) -> None:
    obs = obstacles_from_mjcf(_write(tmp_path, COURSE))
    assert len(obs) == 6
    wall, post, ball, pill, step, turned = obs
    assert wall.kind == "box"
    assert wall.pos == (1.0, 2.0, 0.5)
    assert wall.size == (0.4, 0.1, 0.5)
    assert abs(wall.yaw - math.radians(30)) < 1e-9
    assert post == Obstacle("cylinder", (-1.0, 0.5, 0.75), (0.2, 0.75, 0.0), 0.0)
    assert ball == Obstacle("sphere", (0.0, -2.0, 0.3), (0.3, 0.0, 0.0), 0.0)
    assert pill == Obstacle("capsule", (2.0, -1.0, 0.6), (0.1, 0.5, 0.0), 0.0)
    # nested static body: body pos (3, 0, 0.25) + geom pos (0.5, 0, 0.25)
    assert step == Obstacle("box", (3.5, 0.0, 0.5), (0.5, 0.5, 0.25), 0.0)
    # doubly nested, yawed 90 deg: (3, 0, 0.25) + (0, 1, 0) + Rz(90) (1, 0, 0) = (3, 2, 0.25)
    assert turned.kind == "box"
    assert turned.pos == pytest.approx((3.0, 2.0, 0.25), abs=1e-12)
    assert turned.size == (0.3, 0.2, 0.1)
    assert abs(turned.yaw - math.pi / 2) < 1e-9
    for ob in obs:
        assert all(type(x) is float for x in (*ob.pos, *ob.size, ob.yaw))
        assert all(math.copysign(1.0, x) > 0 for x in (*ob.pos, *ob.size, ob.yaw) if x == 0.0)


def test_upside_down_cylinder_is_upright(tmp_path: Path) -> None:
    path = _write(tmp_path, _world('<geom type="cylinder" size="0.2 0.5" euler="180 0 0"/>'))
    (ob,) = obstacles_from_mjcf(path)
    assert ob.kind == "cylinder"
    assert ob.size == (0.2, 0.5, 0.0)
    assert ob.yaw == 0.0


def test_fromto_cylinder(tmp_path: Path) -> None:
    path = _write(tmp_path, _world('<geom type="cylinder" fromto="1 1 0 1 1 2" size="0.25"/>'))
    (ob,) = obstacles_from_mjcf(path)
    assert ob.kind == "cylinder"
    assert ob.pos == pytest.approx((1.0, 1.0, 1.0), abs=1e-12)
    assert ob.size == pytest.approx((0.25, 1.0, 0.0), abs=1e-12)


def test_refuses_tilted_box(tmp_path: Path) -> None:
    path = _write(tmp_path, _world('<geom name="ramp" type="box" size="1 1 0.1" euler="0 10 0"/>'))
    msg = (
        f"{re.escape(str(path))}: geom 'ramp' is tilted 10 deg off the vertical; "
        "only rotations about the vertical axis are representable$"
    )
    with pytest.raises(ConfigError, match=msg):
        obstacles_from_mjcf(path)


def test_refuses_tilted_unnamed_cylinder(tmp_path: Path) -> None:
    path = _write(
        tmp_path, _world('<geom type="cylinder" size="0.1 0.5" pos="0 0 1" euler="90 0 0"/>')
    )
    # geom #0 is the floor
    msg = (
        f"{re.escape(str(path))}: geom #1 is tilted 90 deg off the vertical; "
        "only rotations about the vertical axis are representable$"
    )
    with pytest.raises(ConfigError, match=msg):
        obstacles_from_mjcf(path)


def test_refuses_ellipsoid(tmp_path: Path) -> None:
    path = _write(tmp_path, _world('<geom name="egg" type="ellipsoid" size="0.1 0.2 0.3"/>'))
    msg = (
        f"{re.escape(str(path))}: geom 'egg' is an ellipsoid; "
        "obstacles are box, cylinder, sphere or capsule geoms$"
    )
    with pytest.raises(ConfigError, match=msg):
        obstacles_from_mjcf(path)


def test_kinds_without_capsule_refuse_capsule(tmp_path: Path) -> None:
    path = _write(tmp_path, COURSE)
    msg = (
        f"{re.escape(str(path))}: geom 'pill' is a capsule; "
        "obstacles are box, cylinder or sphere geoms$"
    )
    with pytest.raises(ConfigError, match=msg):
        obstacles_from_mjcf(path, kinds=("box", "cylinder", "sphere"))


def test_unknown_kind_refused(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"obstacle kinds .*'cone'"):
        obstacles_from_mjcf(_write(tmp_path, COURSE), kinds=("box", "cone"))


def test_missing_file(tmp_path: Path) -> None:
    path = tmp_path / "nope.xml"
    msg = f"^{re.escape(str(path))}: MuJoCo cannot load it: .*{re.escape(str(path))}"
    with pytest.raises(FileFormatError, match=msg) as info:
        obstacles_from_mjcf(path)
    assert "\n" not in str(info.value)


def test_malformed_xml(tmp_path: Path) -> None:
    path = _write(tmp_path, '<mujoco><worldbody><geom type="box"</worldbody></mujoco>')
    msg = f"^{re.escape(str(path))}: MuJoCo cannot load it: XML parse error"
    with pytest.raises(FileFormatError, match=msg) as info:
        obstacles_from_mjcf(path)
    assert "\n" not in str(info.value)


def test_only_floor(tmp_path: Path) -> None:
    path = _write(tmp_path, _world(""))
    msg = f"^{re.escape(str(path))}: holds no box, cylinder, sphere or capsule geoms$"
    with pytest.raises(ConfigError, match=msg):
        obstacles_from_mjcf(path)


def test_only_moving_geoms_count_as_none(tmp_path: Path) -> None:
    path = _write(
        tmp_path,
        _world(
            '<body pos="0 0 1"><freejoint/><geom type="box" size="0.1 0.1 0.1"/></body>'
            '<body mocap="true"><geom type="sphere" size="0.1"/></body>'
        ),
    )
    with pytest.raises(ConfigError, match=r"holds no box, cylinder, sphere or capsule geoms$"):
        obstacles_from_mjcf(path)
