"""Every error path of the retarget maps: each refusal names the file and what is wrong."""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import pytest

from sim.replay.maps import (
    MapError,
    check_robot,
    check_skeleton,
    load_map,
    parse_map,
    replay_model,
    shipped_map_path,
)
from sim.robot import load_model

GOOD: dict[str, Any] = {
    "robot": "arm",
    "skeleton": "test",
    "root": {"mocap": "Shoulder", "frame": "upper_arm"},
    "target": [
        {"mocap": "Hand", "frame": "ee", "frame_type": "site", "position_cost": [1, 10]},
        {"mocap": "Elbow", "frame": "forearm", "contact": "Elbow"},
    ],
}


def _with(**changes: Any) -> dict[str, Any]:
    doc = copy.deepcopy(GOOD)
    for k, v in changes.items():
        if v is None:
            doc.pop(k)
        else:
            doc[k] = v
    return doc


def test_good_map_parses_and_lists_its_joints() -> None:
    m = parse_map(GOOD, "good.toml")
    assert m.mocap_joints() == ("Shoulder", "Hand", "Elbow")
    assert m.targets[0].position_cost == (1.0, 10.0)
    assert m.anchor_of(m.targets[0]) == ("Shoulder", "upper_arm")


def test_missing_mocap_joints_are_all_named() -> None:
    m = parse_map(GOOD, "good.toml")
    with pytest.raises(MapError, match=r"needs mocap joint\(s\) Hand, Elbow that c.bvh lacks"):
        check_skeleton(m, ["Shoulder", "Head"], ["Elbow"], "c.bvh")


def test_missing_contact_is_named() -> None:
    m = parse_map(GOOD, "good.toml")
    with pytest.raises(MapError, match=r"locks on contact\(s\) Elbow that c.bvh does not label"):
        check_skeleton(m, ["Shoulder", "Hand", "Elbow"], ["Foot_L"], "c.bvh")


@pytest.mark.parametrize(
    ("doc", "message"),
    [
        (_with(robot=None), "the map has no 'robot'"),
        (_with(target=None), "the map has no 'target'"),
        (_with(root=None), "the map has no 'root'"),
        (_with(extra=1), r"unknown key\(s\) extra"),
        (_with(heading="sideways"), "heading 'sideways', expected one of per_frame, initial"),
        (_with(posture_cost=-1), "posture_cost must be a finite number >= 0"),
        (_with(target=[]), "'target' must be a non-empty list"),
        (_with(robot=""), "robot must be a non-empty string"),
        (_with(root="x"), "root must be a table"),
        (_with(root={"frame": "upper_arm"}), "root has no 'mocap'"),
        (
            _with(target=[{"mocap": "Hand", "frame": "ee", "frame_type": "joint"}]),
            "target 1 frame_type 'joint', expected one of body, site, geom",
        ),
        (
            _with(target=[{"mocap": "Hand", "frame": "ee", "position_cost": [1]}]),
            r"target 1 position_cost must be a number or \[stage1, stage2\]",
        ),
        (
            _with(target=[{"mocap": "Hand", "frame": "ee", "orientation_cost": [1, -2]}]),
            "target 1 orientation_cost must be a finite number >= 0",
        ),
        (
            _with(target=[{"mocap": "Hand", "frame": "ee", "scale": 0}]),
            "target 1 scale must be a finite number > 0",
        ),
        (
            _with(target=[{"mocap": "Hand", "frame": "ee", "colour": 1}]),
            r"target 1 has unknown key\(s\) colour",
        ),
        (
            _with(target=[{"mocap": "A", "frame": "ee"}, {"mocap": "B", "frame": "ee"}]),
            r"robot frame\(s\) ee driven by two targets",
        ),
        (_with(workspace={"center": [0, 0], "radius": 1}), "workspace center must be"),
        (_with(workspace={"center": [0, 0, 0]}), "workspace must be"),
        (_with(workspace={"center": [0, 0, 0], "radius": 0}), "workspace radius must be"),
        (
            _with(target=[{"mocap": "Hand", "frame": "ee", "lock": "grip"}]),
            "target 1 lock 'grip', expected one of position, pose",
        ),
        (_with(site={"name": "s", "body": "b"}), r"'site' must be a list of tables"),
        (_with(site=["s"]), "site 1 must be a table"),
        (_with(site=[{"body": "forearm"}]), "site 1 has no 'name'"),
        (_with(site=[{"name": "tip"}]), "site 1 has no 'body'"),
        (
            _with(site=[{"name": "tip", "body": "forearm", "size": 1}]),
            r"site 1 has unknown key\(s\) size",
        ),
        (
            _with(site=[{"name": "tip", "body": "forearm", "pos": [0, 0]}]),
            r"site 1 pos must be \[x, y, z\] in metres",
        ),
        (
            _with(site=[{"name": "tip", "body": "forearm"}, {"name": "tip", "body": "wrist"}]),
            r"site\(s\) tip added twice",
        ),
    ],
)
def test_malformed_maps_are_refused(doc: dict[str, Any], message: str) -> None:
    with pytest.raises(MapError, match=message) as info:
        parse_map(doc, "bad.toml")
    assert str(info.value).startswith("bad.toml: ")


def test_file_errors(tmp_path: Path) -> None:
    with pytest.raises(MapError, match=r"a map is a \.toml or \.json file"):
        load_map(tmp_path / "map.yaml")
    with pytest.raises(MapError, match="cannot read the map"):
        load_map(tmp_path / "absent.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("robot = \n", encoding="utf-8")
    with pytest.raises(MapError, match="not valid TOML"):
        load_map(bad)
    good = tmp_path / "good.json"
    good.write_text(json.dumps(GOOD), encoding="utf-8")
    assert load_map(good).robot == "arm"
    with pytest.raises(MapError, match="a map is a table of keys"):
        parse_map([1, 2], "list.json")  # type: ignore[arg-type]


def test_robot_checks() -> None:
    model = load_model("arm")
    check_robot(parse_map(GOOD, "good.toml"), model, "arm")
    with pytest.raises(MapError, match="is for robot 'arm', not 'biped'"):
        check_robot(parse_map(GOOD, "good.toml"), model, "biped")
    doc = _with(
        target=[
            {"mocap": "Hand", "frame": "tip", "frame_type": "site"},
            {"mocap": "Elbow", "frame": "forearm", "anchor_frame": "nowhere"},
        ]
    )
    with pytest.raises(MapError, match=r"frame\(s\) 'arm' lacks: site tip, body nowhere"):
        check_robot(parse_map(doc, "m.toml"), model, "arm")


def test_map_sites_that_do_not_fit_the_robot_are_named() -> None:
    doc = _with(site=[{"name": "tip", "body": "nowhere"}, {"name": "ee", "body": "forearm"}])
    with pytest.raises(MapError, match=r"cannot add site\(s\) to 'arm': tip \(no body "
                                       r"'nowhere'\), ee \(the robot has one\)"):  # fmt: skip
        replay_model("arm", parse_map(doc, "m.toml"))
    doc = _with(
        site=[{"name": "tip", "body": "forearm", "pos": [0, 0, -0.1]}],
        target=[{"mocap": "Hand", "frame": "tip", "frame_type": "site"}],
    )
    m = parse_map(doc, "m.toml")
    with pytest.raises(MapError, match=r"lacks: site tip"):  # the bare model has no such site
        check_robot(m, load_model("arm"), "arm")
    check_robot(m, replay_model("arm", m), "arm")


def test_shipped_maps_load_and_fit_their_robots() -> None:
    for robot, skeleton in (("arm", "bandai"), ("biped", "bandai"), ("quadruped", "dog")):
        m = load_map(shipped_map_path(robot, skeleton))
        check_robot(m, replay_model(robot, m), robot)
    biped = load_map(shipped_map_path("biped", "bandai"))
    assert {t.frame for t in biped.targets if t.lock == "pose"} == {"left_foot", "right_foot"}
    with pytest.raises(MapError, match=r"needs mocap joint\(s\) Hips, Chest"):
        check_skeleton(biped, ["Head", "Neck"], ["Foot_L", "Foot_R"], "c.bvh")
    with pytest.raises(MapError, match="no shipped map of skeleton 'cat' for robot 'arm'"):
        shipped_map_path("arm", "cat")
    with pytest.raises(MapError, match="unknown robot 'crane'"):
        shipped_map_path("crane", "bandai")
