"""A side-by-side video of a replay: the mocap skeleton (scaled, beside) and the robot.

The skeleton is the clip's joints turned into the robot's world by the first frame's
heading and scaled by the median target scale, drawn as grey capsules at ``beside`` [m] to
the robot's left; the map's targets are drawn as red dots on the robot. MuJoCo's offscreen
renderer draws both (set ``MUJOCO_GL=egl`` headless) with :mod:`sim.render`'s cheap effects, and
each frame goes to the writer as it is drawn (:func:`sim.render.open_video`: an mp4 streams
into ffmpeg, a gif is written when it closes).
"""

from __future__ import annotations

import os
from pathlib import Path

import mujoco
import numpy as np

from robopfnn.motion.clip import Clip
from sim.render import VideoQuality, open_renderer, open_video, progress_bar
from sim.replay.pipeline import RetargetedClip
from sim.replay.playback import sampled_qpos
from sim.replay.targets import heading_matrices
from sim.robot import robot_info

os.environ.setdefault("MUJOCO_GL", "egl")

_BONE = np.array([0.6, 0.6, 0.65, 1.0], np.float32)
_DOT = np.array([0.9, 0.15, 0.1, 1.0], np.float32)


def skeleton_points(clip: Clip, rc: RetargetedClip, beside: float) -> np.ndarray:
    """Clip joints in the robot world ``(F, J, 3)`` [m], scaled and set beside the robot."""
    m0 = heading_matrices(clip, per_frame=False)[0]
    scale = float(np.median(rc.targets.scales))
    pts = scale * np.einsum("ij,fkj->fki", m0, clip.positions - clip.positions[:1, :1] * [1, 0, 1])
    pts[..., 1] += beside
    return pts


def write_video(
    rc: RetargetedClip, clip: Clip, path: str | Path, fps: float = 30.0,
    size: tuple[int, int] = (640, 360), quality: VideoQuality | None = None,
    progress: bool | None = None,
) -> Path:  # fmt: skip
    """Render the kinematic replay beside its skeleton into ``path`` (mp4/gif); returns it.

    Each frame goes to the writer as soon as it is rendered (:func:`sim.render.open_video`);
    ``quality``: renderer effects and encoder settings (default: :class:`VideoQuality`);
    ``progress``: show a bar of the frames (None: on a terminal).

    Raises:
        SimulationError: no offscreen renderer could be opened.
    """
    model = rc.model
    floating = robot_info(rc.robot).floating
    t, qpos = sampled_qpos(rc, fps)
    frame_of = np.interp(t, rc.t_s, np.arange(len(rc.t_s)))  # clip frame shown at each tick
    reach = 0.6 if floating else 0.35
    bones = skeleton_points(clip, rc, reach)
    quality = quality or VideoQuality()
    renderer = open_renderer(model, size[0], size[1], quality)
    cam = mujoco.MjvCamera()
    # legged: three-quarter view from the front right, so a bow or a step shows in profile
    view = (1.6, 235.0, -12.0) if floating else (1.1, 200.0, -15.0)
    cam.distance, cam.azimuth, cam.elevation = view
    opt = mujoco.MjvOption()
    data = mujoco.MjData(model)
    frame = np.empty((size[1], size[0], 3), np.uint8)
    path = Path(path)
    bar = progress_bar(len(qpos), progress, desc="replay video")
    try:
        with open_video(path, fps, quality) as writer:
            for i, qp in enumerate(qpos):
                data.qpos[:] = qp
                mujoco.mj_forward(model, data)
                k = round(frame_of[i])
                base = qp[:3] if floating else np.zeros(3)
                cam.lookat[:] = (base[0], base[1] + reach / 2, 0.15)
                renderer.update_scene(data, camera=cam, scene_option=opt)
                pts = bones[k] + (np.array([base[0], base[1], 0.0]) if floating else 0.0)
                for j, p in enumerate(clip.parents):
                    if p >= 0:
                        _capsule(renderer.scene, pts[p], pts[j], 0.006, _BONE)
                for target in rc.targets.positions[k]:
                    _capsule(renderer.scene, target, target + 1e-4, 0.008, _DOT)
                writer.append_data(renderer.render(out=frame))
                bar.update()
    finally:
        bar.close()
        renderer.close()
    return path


def _capsule(scn: mujoco.MjvScene, a: np.ndarray, b: np.ndarray, r: float, rgba: np.ndarray
             ) -> None:  # fmt: skip
    if scn.ngeom >= scn.maxgeom:
        return
    g = scn.geoms[scn.ngeom]
    mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3),
                        np.eye(3).ravel(), rgba)  # fmt: skip
    mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_CAPSULE, r, a, b)
    scn.ngeom += 1
