"""A side-by-side video of a replay: the mocap skeleton, the robot's kinematic target and,
in dynamic mode, the robot in physics, in a row across the picture.

From left to right on screen: the clip's skeleton (grey capsules), the kinematic replay (the
retargeted poses, with the map's targets as red dots) and, given a physics run
(:func:`sim.replay.playback.track`), the robot as the simulation moved it. Each stands
:data:`SPACING_M` [m] from the next along the camera's horizontal axis, so none hides
another, and the camera follows the row's centre.

The skeleton is the clip turned into the robot's world by its first frame's heading, scaled
to the robot's size (the diagonals of the boxes around its boned joints and around the
robot's geoms), its root travelling as the robot's base travels (the map's root scale), so that it
walks beside the robot. Joints joined by a translation rather than a bone (the
Bandai skeleton's ``joint_Root`` stays at the origin while the hips walk away) are not
joined. A caption names the three, the red dots and the time; in dynamic mode it adds the
physics robot's tilt away from its target's and says when it has fallen.

MuJoCo's offscreen renderer draws the frames (set ``MUJOCO_GL=egl`` headless) with
:mod:`sim.render`'s cheap effects, and each frame goes to the writer as it is drawn
(:func:`sim.render.open_video`: an mp4 streams into ffmpeg, a gif is written when it closes).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from robopfnn.motion.clip import Clip
from sim.render import VideoQuality, open_renderer, open_video, progress_bar
from sim.replay.pipeline import RetargetedClip
from sim.replay.playback import UPRIGHT_COS, Tracked, sampled_qpos
from sim.replay.targets import heading_matrices
from sim.robot import robot_info

os.environ.setdefault("MUJOCO_GL", "egl")

_BONE = np.array([0.6, 0.6, 0.65, 1.0], np.float32)
_DOT = np.array([0.9, 0.15, 0.1, 1.0], np.float32)

SPACING_M = {True: 0.45, False: 0.4}
"""Distance between neighbours in the row [m], for a floating and a fixed base."""

VIEW = {True: (1.7, 235.0, -12.0), False: (1.2, 200.0, -15.0)}
"""Camera distance [m], azimuth and elevation [deg], for a floating and a fixed base: a
legged robot in a three-quarter view from the front right, so a bow or a step shows in
profile."""

BONE_STRETCH = 0.05
"""A bone whose length varies by more than this fraction over the clip is a translation, not
a bone, and is not drawn."""

AWAY_M = 0.3
"""The caption tells how far the physics robot's base is from its target's beyond this [m]."""

LOOK_Z_M = 0.15
"""Height the camera looks at [m]."""

ROBOT_GROUP = 2
"""Geom group of the robots' visual geoms (the Menagerie house style)."""


def skeleton_points(clip: Clip, rc: RetargetedClip, shift: np.ndarray) -> np.ndarray:
    """Clip joints in the robot world ``(F, J, 3)`` [m], scaled (see the module docstring)
    and moved by ``shift`` ``(3,)`` [m]."""
    m0 = heading_matrices(clip, per_frame=False)[0]
    root = clip.root_position.copy()
    root[:, 1] = 0.0  # the ground point under the root (clip frame: Y up)
    joined = sorted({j for pair in bones(clip) for j in pair}) or list(range(len(clip.parents)))
    size = float(np.linalg.norm(np.ptp(clip.positions[0, joined], axis=0)))
    body = robot_size(rc) / max(size, 1e-6)
    travel = float(getattr(rc.targets, "root_scale", np.median(rc.targets.scales)))
    local = body * (clip.positions - root[:, None])
    path = travel * (root - root[:1])[:, None]
    return np.einsum("ij,fkj->fki", m0, local + path) + shift


def robot_size(rc: RetargetedClip) -> float:
    """Diagonal [m] of the box around the robot's geom centres in its first retargeted
    pose (what the skeleton's diagonal around its joints is scaled to)."""
    model = rc.model
    data = mujoco.MjData(model)
    data.qpos[:] = rc.qpos[0]
    mujoco.mj_kinematics(model, data)
    root = model.body_rootid[model.body(robot_info(rc.robot).base_body).id]
    mine = (model.body_rootid[model.geom_bodyid] == root) & (model.geom_bodyid > 0)
    return float(np.linalg.norm(np.ptp(data.geom_xpos[mine], axis=0)))


def bones(clip: Clip) -> list[tuple[int, int]]:
    """``(parent, child)`` joint pairs joined by a bone: those the clip names
    (``meta["bones"]``, as a character's run does: its predicted bones stretch), else those of
    steady length (see :data:`BONE_STRETCH`)."""
    if "bones" in clip.meta:
        return [(int(p), int(c)) for p, c in clip.meta["bones"]]
    out = []
    for j, p in enumerate(clip.parents):
        if p < 0:
            continue
        length = np.linalg.norm(clip.positions[:, j] - clip.positions[:, p], axis=-1)
        if np.ptp(length) <= BONE_STRETCH * max(float(np.median(length)), 1e-3):
            out.append((int(p), j))
    return out


def write_video(
    rc: RetargetedClip, clip: Clip, path: str | Path, fps: float = 30.0,
    size: tuple[int, int] = (640, 360), quality: VideoQuality | None = None,
    progress: bool | None = None, physics: Tracked | None = None,
) -> Path:  # fmt: skip
    """Render the replay (see the module docstring) into ``path`` (mp4/gif); returns it.

    Each frame goes to the writer as soon as it is rendered (:func:`sim.render.open_video`);
    ``quality``: renderer effects and encoder settings (default: :class:`VideoQuality`);
    ``progress``: show a bar of the frames (None: on a terminal); ``physics``: the run to
    show beside the kinematic target (None: kinematic replay and skeleton only).

    Raises:
        SimulationError: no offscreen renderer could be opened.
    """
    scene = _ReplayScene(rc, clip, size, quality or VideoQuality(), physics)
    t, qpos = sampled_qpos(rc, fps)
    path = Path(path)
    bar = progress_bar(len(qpos), progress, desc="replay video")
    try:
        with open_video(path, fps, scene.quality) as writer:
            for i, qp in enumerate(qpos):
                writer.append_data(scene.frame(float(t[i]), qp))
                bar.update()
    finally:
        bar.close()
        scene.close()
    return path


class _ReplayScene:
    """The row of :func:`write_video`, drawn one tick at a time."""

    def __init__(self, rc: RetargetedClip, clip: Clip, size: tuple[int, int],
                 quality: VideoQuality, physics: Tracked | None) -> None:  # fmt: skip
        self.rc, self.clip, self.physics, self.quality = rc, clip, physics, quality
        self.floating = robot_info(rc.robot).floating
        self.base = rc.model.body(robot_info(rc.robot).base_body).id
        self.renderer = open_renderer(rc.model, size[0], size[1], quality)
        self.cam = mujoco.MjvCamera()
        self.cam.distance, self.cam.azimuth, self.cam.elevation = VIEW[self.floating]
        az = np.radians(self.cam.azimuth)
        right = np.array([np.sin(az), -np.cos(az), 0.0])  # the camera's horizontal axis
        slots = 3 if physics is not None else 2
        self.shift = [(k - slots + 1) * SPACING_M[self.floating] * right for k in range(slots)]
        self.opt = mujoco.MjvOption()
        self.opt.sitegroup[:] = 0  # the scene's goal marker means nothing in a replay
        self.robot_opt = mujoco.MjvOption()
        self.robot_opt.geomgroup[:] = 0
        self.robot_opt.geomgroup[ROBOT_GROUP] = 1
        self.robot_opt.sitegroup[:] = 0
        self.kin = mujoco.MjData(rc.model)
        self.sim = mujoco.MjData(physics.model) if physics is not None else None
        self.pert = mujoco.MjvPerturb()
        start = np.array([*rc.qpos[0, :2], 0.0]) if self.floating else np.zeros(3)
        self.points = skeleton_points(clip, rc, self.shift[0] + start)
        self.bones = bones(clip)
        self.caption = _Caption(size, physics is not None,
                                str(clip.meta.get("label", "mocap skeleton")))  # fmt: skip
        self._out = np.empty((size[1], size[0], 3), np.uint8)

    def frame(self, t: float, qp: np.ndarray) -> np.ndarray:
        """The picture ``(H, W, 3)`` at time ``t`` [s] of kinematic configuration ``qp``."""
        rc, scn = self.rc, self.renderer.scene
        k = round(float(np.interp(t, rc.t_s, np.arange(len(rc.t_s)))))
        self.kin.qpos[:] = qp
        mujoco.mj_kinematics(rc.model, self.kin)
        tilt = None
        if self.sim is not None and self.physics is not None:
            tilt = self._physics_pose(t)
            self.renderer.update_scene(self.sim, camera=self.cam, scene_option=self.opt)
            self._add_robot(self.kin, self.shift[1])
        else:
            self.renderer.update_scene(self.kin, camera=self.cam, scene_option=self.opt)
        self._look_at()
        pts = self.points[min(k, len(self.points) - 1)]
        for p, j in self.bones:
            _capsule(scn, pts[p], pts[j], 0.006, _BONE)
        for target in rc.targets.positions[k]:
            p = target + self.shift[-2 if self.sim is not None else -1]
            _capsule(scn, p, p + 1e-4, 0.008, _DOT)
        return self.caption.draw(self.renderer.render(out=self._out), t, tilt)

    def _physics_pose(self, t: float) -> tuple[float, bool, float] | None:
        """Put the physics state nearest ``t`` into ``self.sim``; returns its base's tilt
        from its target's [deg], whether that is a fall, and the horizontal distance [m] of
        the base from its target's (None for a fixed base)."""
        assert self.physics is not None and self.sim is not None
        run = self.physics
        i = int(np.clip(np.searchsorted(run.t_s, t), 0, max(len(run.measured) - 1, 0)))
        if len(run.measured):
            self.sim.qpos[:] = run.measured[i]
        mujoco.mj_kinematics(run.model, self.sim)
        if not self.floating:
            return None
        cos = float(self.sim.xmat[self.base].reshape(3, 3)[:, 2]
                    @ self.kin.xmat[self.base].reshape(3, 3)[:, 2])  # fmt: skip
        off = float(np.linalg.norm(self.sim.xpos[self.base, :2] - self.kin.xpos[self.base, :2]))
        return float(np.degrees(np.arccos(np.clip(cos, -1, 1)))), cos < UPRIGHT_COS, off

    def _add_robot(self, data: mujoco.MjData, shift: np.ndarray) -> None:
        """Add the robot's visual geoms in ``data`` to the scene, moved by ``shift`` [m]."""
        scn = self.renderer.scene
        n0 = scn.ngeom
        mujoco.mjv_addGeoms(self.rc.model, data, self.robot_opt, self.pert,
                            mujoco.mjtCatBit.mjCAT_ALL, scn)  # fmt: skip
        for g in range(n0, scn.ngeom):
            scn.geoms[g].pos[:] += shift

    def _look_at(self) -> None:
        """Aim the camera at the row's centre, which moves with the kinematic base (a robot
        in physics left behind by a fall leaves the picture, and the caption says so)."""
        mid = self.kin.xpos[self.base] + np.mean(self.shift, axis=0)
        self.cam.lookat[:] = (mid[0], mid[1], LOOK_Z_M)

    def close(self) -> None:
        self.renderer.close()


class _Caption:
    """Text drawn over a frame: what is where, the red dots, the time and the tilt, white on
    the frame's top strip darkened to half. The fixed lines are drawn once, as a coverage
    mask; only the lines that change are handed to Pillow, each frame."""

    def __init__(self, size: tuple[int, int], physics: bool, source: str) -> None:
        from PIL import Image, ImageDraw, ImageFont

        try:
            self.font: Any = ImageFont.load_default(size=max(11, size[1] // 26))
        except TypeError:  # Pillow < 10.1: one bitmap size
            self.font = ImageFont.load_default()
        row = f"{source}  |  kinematic target" + ("  |  robot in physics" if physics else "")
        fixed = ["left to right: " + row, "red dots: the IK's targets"]
        self.step = int(getattr(self.font, "size", 11) * 1.25)
        self.top = min(size[1], 4 + self.step * len(fixed))
        mask = Image.new("L", (size[0], self.top))
        ink = ImageDraw.Draw(mask)
        for k, line in enumerate(fixed):
            ink.text((6, 4 + k * self.step), line, fill=255, font=self.font)
        self.alpha = np.asarray(mask, np.float32)[..., None] / 255.0  # (top, W, 1)

    def draw(self, frame: np.ndarray, t: float, tilt: tuple[float, bool, float] | None
             ) -> np.ndarray:  # fmt: skip
        """``frame`` with the caption at time ``t`` [s]; ``tilt``: the physics robot's tilt
        from its target's [deg], whether it fell, and how far its base is from its target's
        [m] (None: no physics robot, or a fixed base)."""
        from PIL import Image, ImageDraw

        lines = [f"t = {t:5.2f} s"]
        if tilt is not None:
            lines[0] += f"   physics tilt from target {tilt[0]:5.1f} deg" + (
                "   FALLEN" if tilt[1] else ""
            )
            if tilt[2] > AWAY_M:
                lines.append(f"robot in physics {tilt[2]:.2f} m from its target")
        end = min(len(frame), self.top + 4 + self.step * len(lines))
        frame[:end] >>= 1
        head = frame[: self.top]
        head[:] = head * (1.0 - self.alpha) + 255.0 * self.alpha
        strip = frame[self.top : end]
        img = Image.fromarray(strip)
        ink = ImageDraw.Draw(img)
        for k, line in enumerate(lines):
            ink.text((6, k * self.step), line, fill=(255, 255, 255), font=self.font)
        strip[:] = np.asarray(img)
        return frame


def _capsule(scn: mujoco.MjvScene, a: np.ndarray, b: np.ndarray, r: float, rgba: np.ndarray
             ) -> None:  # fmt: skip
    if scn.ngeom >= scn.maxgeom:
        return
    g = scn.geoms[scn.ngeom]
    mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3),
                        np.eye(3).ravel(), rgba)  # fmt: skip
    mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_CAPSULE, r, a, b)
    scn.ngeom += 1
