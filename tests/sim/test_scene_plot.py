"""Top-view scene pictures (sim.scene_plot): real PNGs of the right size that show the scene."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from robopfnn.errors import ConfigError
from sim.legged.scenes import LeggedScene, Terrain
from sim.scene import Obstacle, Scene
from sim.scene_plot import DPI, FIGSIZE_IN, obstacle_outline, obstacle_top, plot_scene

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
SIDE_PX = round(FIGSIZE_IN * DPI)


def arm_scene(extra: tuple[Obstacle, ...] = ()) -> Scene:
    return Scene(
        "arm",
        (
            Obstacle("box", (0.2, 0.1, 0.05), (0.03, 0.02, 0.05), 0.5),
            Obstacle("sphere", (0.1, -0.2, 0.15), (0.04, 0.0, 0.0)),
            Obstacle("cylinder", (-0.15, 0.2, 0.1), (0.03, 0.1, 0.0)),
            *extra,
        ),
        (0.25, -0.1, 0.2),
        q_start=(0.0,) * 7,
        seed=3,
    )


LEGGED_OBSTACLES = (
    Obstacle("box", (1.0, 0.5, 0.2), (0.2, 0.1, 0.2), 0.4),
    Obstacle("cylinder", (1.5, 1.2, 0.15), (0.12, 0.15, 0.0)),
    Obstacle("capsule", (0.6, -0.3, 0.1), (0.08, 0.12, 0.0)),
)


def legged_scene(terrain: Terrain | None = None) -> LeggedScene:
    return LeggedScene(
        "quadruped",
        LEGGED_OBSTACLES,
        (2.0, 1.0, 0.0),
        q_start=(0.0,) * 12,
        seed=17,
        start=(0.0, 0.0, 0.3),
        terrain=terrain,
    )


TERRAIN = Terrain(
    centre=(1.0, 0.5),
    half_size=2.5,
    amplitude=0.06,
    waves=((3.0, 1.0, 0.2), (-1.0, 4.0, 1.0), (2.0, -2.5, 2.0)),
)


def read_png(path: Path) -> np.ndarray:
    import matplotlib.image as mpimg

    assert path.read_bytes()[:8] == PNG_MAGIC
    img = np.asarray(mpimg.imread(path))
    assert img.shape[:2] == (SIDE_PX, SIDE_PX)
    assert img.shape[2] in (3, 4)
    return img


def test_arm_scene_png(tmp_path: Path) -> None:
    out = plot_scene(arm_scene(), tmp_path / "a" / "b" / "arm.png", reach_m=0.6)
    assert out == tmp_path / "a" / "b" / "arm.png"
    img = read_png(out)
    assert img[..., :3].std() > 0.05  # not a blank canvas
    assert sorted(p.name for p in out.parent.iterdir()) == ["arm.png"]  # no temp file left


def test_legged_scene_png_with_route_and_terrain(tmp_path: Path) -> None:
    route = np.array([[0.0, 0.0, 0.3], [0.6, 0.6, 0.3], [1.4, 0.8, 0.3], [2.0, 1.0, 0.3]])
    out = plot_scene(legged_scene(TERRAIN), tmp_path / "legged.png", route=route, title="course")
    read_png(out)
    flat = plot_scene(legged_scene(), tmp_path / "flat.png", route=route[:, :2])
    assert not np.array_equal(read_png(out), read_png(flat))  # the terrain shows


def test_extra_obstacle_changes_picture(tmp_path: Path) -> None:
    far = Obstacle("box", (-0.6, -0.5, 0.05), (0.05, 0.05, 0.05))
    a = read_png(plot_scene(arm_scene(), tmp_path / "a.png", reach_m=0.8))
    b = read_png(plot_scene(arm_scene((far,)), tmp_path / "b.png", reach_m=0.8))
    # the reach circle fixes the view, so the new box is the only difference
    assert a.shape == b.shape
    assert np.abs(a - b).max() > 0.2
    legged_far = LeggedScene(
        "quadruped",
        (*LEGGED_OBSTACLES, Obstacle("cylinder", (-1.0, 2.0, 0.2), (0.15, 0.2, 0.0))),
        (2.0, 1.0, 0.0),
        q_start=(0.0,) * 12,
        start=(0.0, 0.0, 0.3),
    )
    c = read_png(plot_scene(legged_scene(), tmp_path / "c.png"))
    d = read_png(plot_scene(legged_far, tmp_path / "d.png"))
    assert not np.array_equal(c, d)


def test_rendering_is_repeatable(tmp_path: Path) -> None:
    a = read_png(plot_scene(legged_scene(TERRAIN), tmp_path / "a.png"))
    b = read_png(plot_scene(legged_scene(TERRAIN), tmp_path / "b.png"))
    assert np.array_equal(a, b)


def test_overwrites_existing_file(tmp_path: Path) -> None:
    path = tmp_path / "scene.png"
    path.write_bytes(b"old")
    plot_scene(arm_scene(), path)
    read_png(path)


@pytest.mark.parametrize("name", ["scene.jpg", "scene", "scene.png.txt"])
def test_bad_suffix_is_refused(tmp_path: Path, name: str) -> None:
    with pytest.raises(ConfigError, match="png"):
        plot_scene(arm_scene(), tmp_path / name)
    assert not list(tmp_path.iterdir())


def test_bad_route_and_reach_are_refused(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="route"):
        plot_scene(arm_scene(), tmp_path / "r.png", route=np.zeros((4, 4)))
    with pytest.raises(ConfigError, match="route"):
        plot_scene(arm_scene(), tmp_path / "r.png", route=np.zeros(3))
    with pytest.raises(ConfigError, match="reach"):
        plot_scene(arm_scene(), tmp_path / "r.png", reach_m=-1.0)
    bad = Scene("arm", (Obstacle("cone", (0.0, 0.0, 0.0), (0.1, 0.1, 0.1)),), (0.2, 0.0, 0.2), ())
    with pytest.raises(ConfigError, match="cone"):
        plot_scene(bad, tmp_path / "r.png")
    assert not list(tmp_path.iterdir())


def test_obstacle_geometry() -> None:
    box = Obstacle("box", (1.0, 2.0, 0.1), (0.3, 0.1, 0.1), np.pi / 2)
    xy = obstacle_outline(box)
    assert xy.shape == (4, 2)
    np.testing.assert_allclose(xy.min(axis=0), [0.9, 1.7], atol=1e-12)  # turned 90 degrees
    np.testing.assert_allclose(xy.max(axis=0), [1.1, 2.3], atol=1e-12)
    circ = obstacle_outline(Obstacle("cylinder", (0.5, 0.0, 0.2), (0.2, 0.2, 0.0)))
    np.testing.assert_allclose(np.hypot(circ[:, 0] - 0.5, circ[:, 1]), 0.2)
    assert obstacle_top(box) == pytest.approx(0.2)
    assert obstacle_top(Obstacle("cylinder", (0, 0, 0.2), (0.1, 0.2, 0))) == pytest.approx(0.4)
    assert obstacle_top(Obstacle("sphere", (0, 0, 0.2), (0.1, 0, 0))) == pytest.approx(0.3)
    assert obstacle_top(Obstacle("capsule", (0, 0, 0.2), (0.1, 0.15, 0))) == pytest.approx(0.45)
