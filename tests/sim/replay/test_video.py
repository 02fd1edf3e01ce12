"""The replay video: which skeleton joints it joins, where the skeleton walks, and that in
dynamic mode it shows the robot as the simulation moved it (frames read back with imageio).
Skipped without offscreen GL."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace
from typing import Any

import imageio.v3 as iio
import numpy as np
import pytest

from robopfnn.errors import SimulationError
from robopfnn.motion.clip import Clip
from sim.replay.playback import Tracked
from sim.replay.video import bones, skeleton_points, write_video
from sim.robot import load_model

pytest.importorskip("imageio_ffmpeg")


def _walker(n: int, metres: float = 2.0) -> Clip:
    """A root fixed at the origin (as the Bandai ``joint_Root``), hips walking ``metres``
    along the clip's +z (its forward), a head 0.6 m above the hips and a foot on the floor
    under them (clip frame: Y up)."""
    hips = np.column_stack([np.zeros(n), np.full(n, 0.9), np.linspace(0.0, metres, n)])
    head, foot = hips + np.array([0.0, 0.6, 0.0]), hips * np.array([1.0, 0.0, 1.0])
    pos = np.stack([np.zeros((n, 3)), hips, head, foot], axis=1)
    root = hips * np.array([1.0, 0.0, 1.0])
    return Clip(
        fps=30.0, joint_names=("joint_Root", "Hips", "Head", "Foot"),
        parents=np.array([-1, 0, 1, 1]), positions=pos, rotations=np.tile(np.eye(3), (n, 4, 1, 1)),
        root_position=root,
        root_forward=np.tile([0.0, 0.0, 1.0], (n, 1)), contacts=np.zeros((n, 0), bool),
        contact_names=(), phase=np.zeros(n), skeleton="biped",
    )  # fmt: skip


def _biped_rc(n: int, root_scale: float = 0.3) -> Any:
    model = load_model("biped")
    targets = SimpleNamespace(scales=np.full(2, root_scale), root_scale=root_scale,
                              positions=np.tile(model.key_qpos[0][:3], (n, 1, 1)))  # fmt: skip
    return SimpleNamespace(robot="biped", model=model, qpos=np.tile(model.key_qpos[0], (n, 1)),
                           t_s=np.arange(n) / 30.0, targets=targets)  # fmt: skip


def test_translation_joints_are_not_drawn_as_bones() -> None:
    assert bones(_walker(10)) == [(1, 2), (1, 3)]  # joint_Root -> Hips stretches with the walk


def test_skeleton_walks_beside_the_robot_at_its_root_scale() -> None:
    clip = _walker(10, metres=2.0)
    pts = skeleton_points(clip, _biped_rc(10, root_scale=0.3), np.array([0.0, 0.5, 0.0]))
    hips = pts[:, 1]
    np.testing.assert_allclose(hips[-1, :2] - hips[0, :2], [0.6, 0.0], atol=1e-9)  # +x forward
    np.testing.assert_allclose(hips[0, :2], [0.0, 0.5], atol=1e-9)
    assert 0.05 < hips[0, 2] < 0.4  # robot-sized, not human-sized
    far = skeleton_points(_walker(10, metres=-4.0), _biped_rc(10), np.zeros(3))
    np.testing.assert_allclose(far[0, 1, 2], hips[0, 2])  # the size ignores the root's travel


def _frames(rc: Any, clip: Clip, path: Path, physics: Tracked) -> np.ndarray:
    try:
        write_video(rc, clip, path, fps=10.0, size=(160, 120), physics=physics)
    except SimulationError as exc:
        pytest.skip(f"no offscreen renderer: {exc}")
    return np.asarray(iio.imread(path, index=None), dtype=float)


def test_dynamic_video_shows_the_robot_in_physics(tmp_path: Path) -> None:
    n = 12
    rc = _biped_rc(n)
    clip = _walker(n, metres=0.0)
    t = np.arange(n) / 30.0
    same = Tracked(rc.model, t, rc.qpos, rc.qpos.copy(), "free")
    fallen = rc.qpos.copy()
    fallen[n // 2 :, 2] = 0.05  # lying on the floor, on its back, from half way
    fallen[n // 2 :, 3:7] = [np.cos(np.pi / 4), 0.0, np.sin(np.pi / 4), 0.0]
    fell = Tracked(rc.model, t, rc.qpos, fallen, "free")
    a = _frames(rc, clip, tmp_path / "same.mp4", same)
    b = _frames(rc, clip, tmp_path / "fell.mp4", fell)
    below = slice(a.shape[1] // 3, None)  # under the caption
    assert np.abs(a[0, below] - b[0, below]).mean() < 1.0  # the same until it falls
    assert np.abs(a[-1, below] - b[-1, below]).mean() > 1.5  # then the physics robot differs
