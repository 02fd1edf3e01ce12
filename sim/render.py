"""Offscreen rendering of episodes to video (MuJoCo Renderer; set ``MUJOCO_GL=egl`` headless).

:class:`VideoRecorder` is a rollout frame hook: it renders every ``every``-th control step from
a camera placed by the task (looking at the arm's workspace, or following a walking robot),
with obstacles (geom group 1) and the goal site visible. Given a path, it hands each frame to
the writer as soon as it is rendered: an mp4 streams into ffmpeg (H.264), so memory stays flat
however long the episode and the encoder works beside the simulation; a gif is Pillow's,
which holds the frames until the file closes. Without a path it keeps the frames
(``frames``) until :meth:`VideoRecorder.save`. A progress bar (tqdm, on stderr, shown on a
terminal) counts the frames. :func:`stage_recorder` builds the recorder a task's episodes
get from the CLI.

What a frame costs is set by :class:`VideoQuality`. On MuJoCo's software renderer (Mesa
llvmpipe under EGL, what a machine without a GPU runs) the lights' shadow maps cost most, then
multisampling and the floor's reflection; the defaults turn the three off and encode with
libx264's ``veryfast`` preset (measured in docs/benchmarks.md, "Video rendering").
"""

from __future__ import annotations

import itertools
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np
from tqdm import tqdm

from robopfnn.errors import ConfigError, SimulationError

if TYPE_CHECKING:
    from sim.task import Stage

os.environ.setdefault("MUJOCO_GL", "egl")

FRAMES_PER_S = 25.0
"""Frame rate the CLI's videos aim at [1/s] (a frame every whole number of control steps)."""


@dataclass(frozen=True)
class VideoQuality:
    """What a frame costs: the renderer's effects and the H.264 encoder's settings.

    Args:
        shadows: Shadow maps of the scene's lights (MuJoCo's default map: 4096 px square).
        reflections: The floor's mirror image (its material's ``reflectance``).
        multisamples: Samples per pixel of the offscreen buffer (MSAA); 0: none; None: the
            model's own ``visual/quality/offsamples`` (MuJoCo's default: 4).
        crf: libx264's constant rate factor, 0 (lossless) to 51 (worst); 23 is x264's default.
        preset: libx264's preset, ``ultrafast`` to ``veryslow``: encoding time against size.
    """

    shadows: bool = False
    reflections: bool = False
    multisamples: int | None = 0
    crf: int = 23
    preset: str = "veryfast"


def open_renderer(
    model: mujoco.MjModel, width: int, height: int, quality: VideoQuality
) -> mujoco.Renderer:
    """An offscreen renderer of ``width`` x ``height`` [px] with ``quality``'s effects.

    Grows the model's offscreen buffer to the frame size if needed; its multisampling, and
    without shadows its shadow map (none: 64 MB less at MuJoCo's 4096 px), are set only while
    the renderer's context is made.

    Raises:
        SimulationError: no OpenGL context could be made.
    """
    vis = model.vis
    vis.global_.offwidth = max(vis.global_.offwidth, width)
    vis.global_.offheight = max(vis.global_.offheight, height)
    given = vis.quality.offsamples, vis.quality.shadowsize
    if quality.multisamples is not None:
        vis.quality.offsamples = quality.multisamples
    if not quality.shadows:
        vis.quality.shadowsize = 0
    try:
        renderer = mujoco.Renderer(model, height=height, width=width)
    except Exception as exc:
        raise SimulationError(
            f"cannot open an offscreen renderer ({exc}); set MUJOCO_GL=egl or osmesa"
        ) from exc
    finally:
        vis.quality.offsamples, vis.quality.shadowsize = given
    flags = renderer.scene.flags  # kept by every update_scene
    flags[mujoco.mjtRndFlag.mjRND_SHADOW] = quality.shadows
    flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = quality.reflections
    return renderer


def open_video(path: Path, fps: float, quality: VideoQuality) -> Any:
    """An imageio writer of frames ``(H, W, 3)`` uint8 at ``fps`` [1/s] into ``path``: a gif
    (Pillow, written when closed) if its suffix is ``.gif``, else H.264 streamed into ffmpeg."""
    import imageio.v2 as imageio

    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix.lower() == ".gif":
        return imageio.get_writer(path, mode="I", duration=1000.0 / fps, loop=0)  # [ms]
    params = ["-preset", quality.preset, "-crf", str(quality.crf)]
    return imageio.get_writer(path, fps=fps, codec="libx264", quality=None,
                              macro_block_size=8, output_params=params)  # fmt: skip


def progress_bar(total: int | None, shown: bool | None, desc: str = "video") -> tqdm:
    """A bar of frames out of ``total`` (None: a counter); ``shown`` None: on a terminal."""
    return tqdm(total=total, desc=desc, unit="frame", disable=None if shown is None else not shown)


class VideoRecorder:
    """Renders a rollout's frames and writes them as a video (mp4, or gif by the suffix).

    Args:
        width, height: Frame size [px].
        fps: Frame rate of the video [1/s]; with ``every=1`` a frame per control step.
        every: Render every ``every``-th hook call.
        distance, azimuth, elevation, lookat: Free camera placement [m, deg, deg, m].
        overlay: Points ``(K, 3)`` in the world frame [m] drawn each frame as a thin blue
            polyline (the task's route, :meth:`sim.task.Stage.frame_overlay`).
        track_body: Name of a body the camera follows (a walking robot's base), keeping its
            distance, azimuth and elevation; None: a fixed camera at ``lookat``.
        path: Where to stream the frames as they are rendered; None: keep them in ``frames``
            until :meth:`save`.
        total: Frames expected, for the progress bar (None: it counts without an end).
        progress: Show the progress bar: True, False, or None (on a terminal only).
        quality: Renderer effects and encoder settings (default: :class:`VideoQuality`).
    """

    def __init__(
        self,
        width: int = 640,
        height: int = 480,
        fps: float = FRAMES_PER_S,
        every: int = 1,
        distance: float = 0.9,
        azimuth: float = 135.0,
        elevation: float = -30.0,
        lookat: tuple[float, float, float] = (0.05, 0.0, 0.12),
        overlay: Callable[[mujoco.MjData], np.ndarray] | None = None,
        track_body: str | None = None,
        path: str | Path | None = None,
        total: int | None = None,
        progress: bool | None = None,
        quality: VideoQuality | None = None,
    ) -> None:
        self.size = (width, height)
        self.fps = fps
        self.every = max(1, every)
        self.cam = mujoco.MjvCamera()
        self.cam.distance = distance
        self.cam.azimuth = azimuth
        self.cam.elevation = elevation
        self.cam.lookat[:] = lookat
        self.opt = mujoco.MjvOption()
        for g in range(6):
            self.opt.geomgroup[g] = 1 if g in (0, 1, 2) else 0
            self.opt.sitegroup[g] = 1 if g == 0 else 0
        self.overlay = overlay
        self.track_body = track_body
        self.path = None if path is None else Path(path)
        self.quality = quality or VideoQuality()
        self.frames: list[np.ndarray] = []
        """The frames ``(H, W, 3)`` uint8 rendered so far, where no ``path`` was given."""
        self.rendered = 0
        self.bar = progress_bar(total, progress)
        self._frame = np.empty((height, width, 3), np.uint8)  # streamed frames render here
        self._renderer: mujoco.Renderer | None = None
        self._writer: Any = None
        self._calls = 0

    def __call__(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        self._calls += 1
        if (self._calls - 1) % self.every:
            return
        renderer = self._renderer or self._open(model)
        renderer.update_scene(data, camera=self.cam, scene_option=self.opt)
        if self.overlay is not None:
            self._draw_polyline(np.asarray(self.overlay(data), dtype=float))
        if self.path is None:
            self.frames.append(renderer.render())  # a new array each call
        else:
            if self._writer is None:
                self._writer = open_video(self.path, self.fps, self.quality)
            self._writer.append_data(renderer.render(out=self._frame))
        self.rendered += 1
        self.bar.update()

    def _open(self, model: mujoco.MjModel) -> mujoco.Renderer:
        if self.track_body is not None:
            self.cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
            self.cam.trackbodyid = model.body(self.track_body).id
        self._renderer = open_renderer(model, *self.size, self.quality)
        return self._renderer

    def _draw_polyline(self, pts: np.ndarray) -> None:
        """Add capsules joining ``pts`` ``(K, 3)`` to the scene about to be rendered."""
        assert self._renderer is not None
        scn = self._renderer.scene
        rgba = np.array([0.15, 0.55, 1.0, 0.9], np.float32)
        for a, b in itertools.pairwise(pts):
            if scn.ngeom >= scn.maxgeom:
                break
            g = scn.geoms[scn.ngeom]
            mujoco.mjv_initGeom(
                g, mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3), np.eye(3).ravel(), rgba
            )
            mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_CAPSULE, 0.003, a, b)
            scn.ngeom += 1

    def save(self, path: str | Path | None = None) -> Path:
        """Finish the video and return its path: the streamed file, or the kept frames
        written to ``path``.

        Raises:
            ConfigError: no frame was rendered, no path is known, or ``path`` is not the one
                the frames were streamed to.
        """
        if not self.rendered:
            raise ConfigError("no frames were rendered")
        self._finish_bar()
        if self.path is not None:
            if path is not None and Path(path).resolve() != self.path.resolve():
                raise ConfigError(f"the frames were streamed to {self.path}, not {path}")
            self._close_writer()
            return self.path
        if path is None:
            raise ConfigError("no path to write the video to")
        writer = open_video(Path(path), self.fps, self.quality)
        with writer:
            for f in self.frames:
                writer.append_data(f)
        return Path(path)

    def _finish_bar(self) -> None:
        """An episode that ends early ends the bar where it is."""
        if self.bar.total is not None and self.bar.n != self.bar.total:
            self.bar.total = self.bar.n
            self.bar.refresh()
        self.bar.close()

    def _close_writer(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None

    def close(self) -> None:
        """Release the renderer; a stream not yet saved is finished where it stands."""
        self._close_writer()
        self.bar.close()
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def stage_recorder(
    stage: Stage[Any, Any, Any],
    policy: object,
    control_period_s: float,
    seconds: float,
    path: str | Path | None = None,
    quality: VideoQuality | None = None,
    progress: bool | None = None,
) -> VideoRecorder:
    """The recorder of an episode of ``stage`` lasting at most ``seconds`` [s]: the task's
    camera and overlay, a frame every whole number of control steps (``control_period_s``
    [s]) nearest :data:`FRAMES_PER_S`, and a bar out of the frames the time limit makes
    (``path``, ``quality``, ``progress``: as :class:`VideoRecorder`'s)."""
    every = max(1, round(1.0 / (FRAMES_PER_S * control_period_s)))
    steps = round(seconds / control_period_s)
    return VideoRecorder(fps=1.0 / (every * control_period_s), every=every,
                         overlay=stage.frame_overlay(policy), path=path,
                         total=steps // every + 1, progress=progress, quality=quality,
                         **stage.camera())  # fmt: skip
