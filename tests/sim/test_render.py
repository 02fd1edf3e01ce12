"""Videos: what the recorder and the replay video write, read back with imageio (the frame
count, size and rate of the file, each frame against a recorder that renders every call), the
progress bar as a terminal shows it, and the renderer's effects. Skipped without offscreen GL."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import imageio.v2 as imageio
import imageio.v3 as iio
import mujoco
import numpy as np
import pytest

from robopfnn.errors import ConfigError, SimulationError
from robopfnn.motion.clip import Clip
from sim.render import VideoQuality, VideoRecorder, open_renderer, stage_recorder

pytest.importorskip("imageio_ffmpeg")

W, H = 64, 48
BOX_ON_A_FLOOR = """
<mujoco>
  <worldbody>
    <light pos="0 0 2" dir="0 0 -1" directional="true"/>
    <geom type="plane" size="1 1 0.1" rgba="0.8 0.8 0.8 1"/>
    <body pos="0 0 0.2">
      <joint name="slide" type="slide" axis="1 0 0"/>
      <geom type="box" size="0.05 0.05 0.05" rgba="1 0.3 0.1 1"/>
    </body>
  </worldbody>
</mujoco>
"""


@pytest.fixture
def scene() -> tuple[mujoco.MjModel, mujoco.MjData]:
    """A box on a floor that slides along x; skips where no offscreen renderer opens."""
    model = mujoco.MjModel.from_xml_string(BOX_ON_A_FLOOR)
    try:
        open_renderer(model, W, H, VideoQuality()).close()
    except SimulationError as exc:
        pytest.skip(f"offscreen rendering unavailable: {exc}")
    return model, mujoco.MjData(model)


def _record(rec: VideoRecorder, model: mujoco.MjModel, data: mujoco.MjData, calls: int) -> None:
    """Call ``rec`` as a rollout does, the box a little further along each call."""
    for i in range(calls):
        data.qpos[0] = -0.3 + 0.06 * i
        mujoco.mj_forward(model, data)
        rec(model, data)


def _recorder(**kw: Any) -> VideoRecorder:
    return VideoRecorder(width=W, height=H, distance=1.2, lookat=(0.0, 0.0, 0.1), **kw)


def test_streamed_mp4_holds_every_kth_frame(scene: Any, tmp_path: Path) -> None:
    model, data = scene
    path = tmp_path / "v.mp4"
    rec = _recorder(fps=12.5, every=3, path=path)
    _record(rec, model, data, 10)  # calls 1, 4, 7, 10 render
    assert rec.save(path) == path
    rec.close()
    assert rec.rendered == 4 and rec.frames == []  # streamed, none kept
    frames = iio.imread(path, index=None)
    assert frames.shape == (4, H, W, 3)
    assert iio.immeta(path)["fps"] == pytest.approx(12.5)


def test_the_frames_are_those_of_every_kth_call(scene: Any, tmp_path: Path) -> None:
    model, data = scene
    every, each = _recorder(every=3), _recorder(every=1)
    _record(every, model, data, 10)
    _record(each, model, data, 10)
    assert len(every.frames) == 4 and len(each.frames) == 10
    for a, b in zip(every.frames, each.frames[::3], strict=True):
        np.testing.assert_array_equal(a, b)
    assert not np.array_equal(each.frames[0], each.frames[1])  # the box moves
    path = every.save(tmp_path / "kept.mp4")
    assert iio.imread(path, index=None).shape == (4, H, W, 3)
    every.close()
    each.close()


def test_a_gif_streams_too(scene: Any, tmp_path: Path) -> None:
    model, data = scene
    path = tmp_path / "v.gif"
    rec = _recorder(fps=25.0, every=2, path=path)
    _record(rec, model, data, 5)
    rec.save()
    rec.close()
    assert iio.imread(path, index=None).shape == (3, H, W, 3)
    assert iio.immeta(path)["duration"] == 40  # [ms] a frame


def test_the_progress_bar_counts_frames_out_of_the_total(
    scene: Any, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    model, data = scene
    rec = _recorder(every=2, path=tmp_path / "v.mp4", total=3, progress=True)
    assert rec.bar.total == 3
    _record(rec, model, data, 5)
    rec.save()
    rec.close()
    assert "3/3" in capsys.readouterr().err


def test_an_episode_that_ends_early_ends_the_bar_where_it_is(
    scene: Any, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    model, data = scene
    rec = _recorder(path=tmp_path / "v.mp4", total=50, progress=True)
    _record(rec, model, data, 4)
    rec.save()
    rec.close()
    err = capsys.readouterr().err
    assert "4/4" in err and "/50" not in err.splitlines()[-1].split("\r")[-1]


def test_stage_recorder_totals_the_frames_of_the_time_limit() -> None:
    class Stage:
        def frame_overlay(self, policy: object) -> None:
            return None

        def camera(self) -> dict[str, Any]:
            return {"distance": 2.2, "track_body": "base"}

    rec = stage_recorder(Stage(), None, 0.02, 20.0)  # type: ignore[arg-type]
    assert rec.every == 2 and rec.fps == pytest.approx(25.0)
    assert rec.bar.total == 501  # the frame after reset, then one every 2 of 1000 steps
    assert rec.track_body == "base" and rec.path is None
    rec.close()


def test_save_refuses_no_frames_and_another_path(scene: Any, tmp_path: Path) -> None:
    model, data = scene
    rec = _recorder(path=tmp_path / "v.mp4")
    with pytest.raises(ConfigError, match="no frames were rendered"):
        rec.save()
    _record(rec, model, data, 1)
    with pytest.raises(ConfigError, match="streamed to"):
        rec.save(tmp_path / "other.mp4")
    rec.close()
    with pytest.raises(ConfigError, match="no path"):
        kept = _recorder()
        _record(kept, model, data, 1)
        kept.save()


def test_effects_follow_the_quality_and_leave_the_model_as_given(scene: Any) -> None:
    model, data = scene
    mujoco.mj_forward(model, data)
    given = model.vis.quality.offsamples, model.vis.quality.shadowsize
    images = {}
    for shadows in (False, True):
        r = open_renderer(model, W, H, VideoQuality(shadows=shadows, multisamples=0))
        assert r.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] == shadows
        assert r.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] == 0
        cam = mujoco.MjvCamera()
        cam.distance, cam.elevation, cam.lookat[:] = 1.0, -60.0, (0.0, 0.0, 0.1)
        r.update_scene(data, camera=cam)
        images[shadows] = r.render().astype(int)
        r.close()
    assert (model.vis.quality.offsamples, model.vis.quality.shadowsize) == given
    darker = images[False].sum(axis=2) - images[True].sum(axis=2)
    assert (darker > 30).sum() > 20  # the box's shadow on the floor


def _line_clip(n: int) -> Clip:
    """Two joints 0.2 m apart, swinging slowly (clip frame: Y up)."""
    a = np.linspace(0.0, 0.5, n)
    pos = np.zeros((n, 2, 3))
    pos[:, 1] = np.column_stack([0.2 * np.sin(a), 0.2 * np.cos(a), np.zeros(n)])
    return Clip(
        fps=30.0, joint_names=("root", "tip"), parents=np.array([-1, 0]), positions=pos,
        rotations=np.tile(np.eye(3), (n, 2, 1, 1)), root_position=np.zeros((n, 3)),
        root_forward=np.tile([0.0, 0.0, 1.0], (n, 1)), contacts=np.zeros((n, 0), bool),
        contact_names=(), phase=np.zeros(n), skeleton="arm",
    )  # fmt: skip


@pytest.mark.parametrize("suffix", [".mp4", ".gif"])
def test_write_video_streams_one_frame_a_tick(scene: Any, tmp_path: Path, suffix: str) -> None:
    from types import SimpleNamespace

    from sim.replay.playback import sampled_qpos
    from sim.replay.video import write_video
    from sim.robot import load_model

    model = load_model("arm")
    n = 6
    clip = _line_clip(n)
    targets = SimpleNamespace(scales=np.ones(1), positions=np.full((n, 1, 3), 0.2))
    rc = SimpleNamespace(robot="arm", model=model, qpos=np.tile(model.key_qpos[0], (n, 1)),
                         t_s=np.arange(n) / 30.0, targets=targets)  # fmt: skip
    ticks = len(sampled_qpos(rc, 20.0)[0])  # type: ignore[arg-type]
    path = write_video(rc, clip, tmp_path / f"r{suffix}", fps=20.0, size=(W, H))  # type: ignore[arg-type]
    frames = iio.imread(path, index=None)
    assert frames.shape == (ticks, H, W, 3)
    assert np.ptp(frames) > 50  # something drawn
    with imageio.get_reader(path) as reader:
        meta = reader.get_meta_data()
    assert meta.get("fps", 1000.0 / meta.get("duration", 0.0)) == pytest.approx(20.0)
