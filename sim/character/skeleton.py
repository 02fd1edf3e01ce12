"""A character's skeleton as MJCF, posed kinematically each frame (no physics).

:func:`skeleton_mjcf` writes one mocap body per body joint (a sphere) and per bone (a capsule
from the joint to its parent), the contact joints with a larger sphere, on the robots' checked
floor; nothing collides. :class:`SkeletonScene` compiles it and, each frame, puts the spheres at the
character's joints, each capsule between its two joints at their actual distance (a bone the
network stretched looks stretched), colours a foot red while its contact is predicted, and
keeps the predicted future trajectory for the video's overlay.

Coordinates are the character's world: metres, z up, the floor at z = 0.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import mujoco
import numpy as np

from robopfnn.motion.character import Character
from robopfnn.motion.character_spec import CharacterSpec
from sim.render import FRAMES_PER_S, VideoRecorder

os.environ.setdefault("MUJOCO_GL", "egl")

BONE_RGBA = (0.75, 0.72, 0.65, 1.0)
JOINT_RGBA = (0.35, 0.35, 0.4, 1.0)
FOOT_UP_RGBA = np.array([0.3, 0.5, 0.9, 1.0], np.float32)
FOOT_DOWN_RGBA = np.array([0.95, 0.2, 0.15, 1.0], np.float32)
LOOK_SHARE = 0.5
"""The camera looks at this share of the character's height above the floor."""
DISTANCE_PER_SIZE = 2.3
"""The camera's distance over the character's size (the larger of its height and length)."""
CAMERA = {"azimuth": 150.0, "elevation": -20.0}
"""The camera's angles [deg] about the point it looks at: videos and viewer."""


ROOT_BODY = "root"
"""The mocap body on the floor under the character's root (what a camera follows)."""


def camera_frame(spec: CharacterSpec) -> tuple[float, float]:
    """The camera's distance [m] and the height it looks at [m] for the character's size: the
    larger of the height and the length of its standing pose (the middle of its joints' range
    in the root frame where the model has none)."""
    body = spec.body_joints
    pose = spec.rest_pose_m if spec.rest_pose_m is not None else 0.5 * (
        spec.joint_lo_m + spec.joint_hi_m
    )
    pts = pose[body] if len(body) else pose
    height = float(pts[:, 2].max())
    size = max(height, float(np.ptp(pts[:, 0])), 0.1)
    return DISTANCE_PER_SIZE * size, LOOK_SHARE * height


def bone_radius(spec: CharacterSpec) -> float:
    """Capsule radius [m]: an eighth of the median bone, within 8..30 mm."""
    lengths = spec.bone_lengths_m[spec.bones]
    return float(np.clip(0.125 * np.median(lengths), 0.008, 0.03)) if lengths.size else 0.02


def skeleton_mjcf(spec: CharacterSpec, name: str = "character") -> str:
    """The MJCF text of ``spec``'s skeleton (see the module docstring)."""
    r = bone_radius(spec)
    bodies = [f'    <body name="{ROOT_BODY}" mocap="true"/>']
    for j in spec.bones:
        half = 0.5 * spec.bone_lengths_m[j]
        bodies.append(f'    <body name="bone_{j}" mocap="true"><geom name="bone_{j}" '
                      f'class="bone" size="{r:.4f} {half:.4f}"/></body>')  # fmt: skip
    feet = set(spec.contact_joints.tolist())
    for j in spec.body_joints:
        cls, size = ("foot", 2.0 * r) if j in feet else ("joint", 1.3 * r)
        bodies.append(f'    <body name="joint_{j}" mocap="true"><geom name="joint_{j}" '
                      f'class="{cls}" size="{size:.4f}"/></body>')  # fmt: skip
    body_text = "\n".join(bodies)
    return f"""<mujoco model="{name}">
  <visual>
    <global offwidth="1280" offheight="720"/>
    <headlight ambient="0.4 0.4 0.4" diffuse="0.6 0.6 0.6"/>
  </visual>
  <asset>
    <texture type="skybox" builtin="gradient" rgb1="0.3 0.5 0.7" rgb2="0 0 0" width="512"
             height="3072"/>
    <texture type="2d" name="grid" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4"
             rgb2="0.1 0.2 0.3" markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="grid" texture="grid" texuniform="true" texrepeat="5 5" reflectance="0.2"/>
  </asset>
  <default>
    <geom contype="0" conaffinity="0" group="2"/>
    <default class="bone"><geom type="capsule" rgba="{" ".join(map(str, BONE_RGBA))}"/></default>
    <default class="joint"><geom type="sphere" rgba="{" ".join(map(str, JOINT_RGBA))}"/></default>
    <default class="foot"><geom type="sphere" rgba="{" ".join(map(str, FOOT_UP_RGBA))}"/></default>
  </default>
  <worldbody>
    <light pos="0 0 6" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="0 0 0.05" material="grid" group="0"/>
{body_text}
  </worldbody>
</mujoco>
"""


def _z_to(u: np.ndarray) -> np.ndarray:
    """Unit quaternion ``(w, x, y, z)`` turning +z onto the unit vector ``u``."""
    w = 1.0 + u[2]
    if w < 1e-9:  # pointing straight down: half a turn about x
        return np.array([0.0, 1.0, 0.0, 0.0])
    q = np.array([w, -u[1], u[0], 0.0])
    return q / np.linalg.norm(q)


class SkeletonScene:
    """The compiled skeleton of a character, posed by :meth:`show`.

    Args:
        spec: The character's spec.
    """

    def __init__(self, spec: CharacterSpec) -> None:
        self.spec = spec
        self.model = mujoco.MjModel.from_xml_string(skeleton_mjcf(spec))
        self.data = mujoco.MjData(self.model)
        m = self.model
        mocap = lambda name: int(m.body_mocapid[m.body(name).id])  # noqa: E731
        self._root = mocap(ROOT_BODY)
        self._bones = [(int(j), mocap(f"bone_{j}"), m.geom(f"bone_{j}").id) for j in spec.bones]
        self._joints = [(int(j), mocap(f"joint_{j}")) for j in spec.body_joints]
        self._feet = [m.geom(f"joint_{j}").id for j in spec.contact_joints]
        self.overlay_points = np.zeros((0, 3))
        """The predicted future trajectory on the floor ``(n + 1, 3)`` [m], from the root."""

    def show(self, character: Character) -> None:
        """Pose the skeleton as ``character`` stands now."""
        self.pose(character.world_joints(), character.contacts)
        root = np.array([*character.root_xy, 0.0])
        self.data.mocap_pos[self._root] = root
        fut = np.column_stack([character.world_future(), np.zeros(self.spec.n_future)])
        self.overlay_points = np.vstack([root, fut]) + np.array([0.0, 0.0, 0.005])

    def pose(self, joints: np.ndarray, contacts: np.ndarray) -> None:
        """Put the skeleton at world joint positions ``joints`` ``(J, 3)`` [m], the feet red
        where ``contacts`` ``(K,)`` > 0.5, and update the scene's kinematics."""
        d, m = self.data, self.model
        for j, mid in self._joints:
            d.mocap_pos[mid] = joints[j]
        for j, mid, gid in self._bones:
            a, b = joints[self.spec.parents[j]], joints[j]
            v = b - a
            n = float(np.linalg.norm(v))
            d.mocap_pos[mid] = 0.5 * (a + b)
            d.mocap_quat[mid] = _z_to(v / n) if n > 1e-9 else (1.0, 0.0, 0.0, 0.0)
            m.geom_size[gid, 1] = max(0.5 * n, 1e-4)
        for gid, c in zip(self._feet, contacts, strict=True):
            m.geom_rgba[gid] = FOOT_DOWN_RGBA if c > 0.5 else FOOT_UP_RGBA
        mujoco.mj_kinematics(m, d)


def skeleton_recorder(
    scene: SkeletonScene,
    seconds: float,
    path: str | Path | None = None,
    progress: bool | None = None,
) -> VideoRecorder:
    """A recorder of ``scene`` for a run of at most ``seconds`` [s]: its camera follows the
    root where :func:`frame_hook` aims it, the predicted future trajectory is drawn on the
    floor, a frame every whole number of character frames nearest
    :data:`sim.render.FRAMES_PER_S`."""
    fps = scene.spec.fps
    every = max(1, round(fps / FRAMES_PER_S))
    return VideoRecorder(
        fps=fps / every,
        every=every,
        distance=camera_frame(scene.spec)[0],
        azimuth=CAMERA["azimuth"],
        elevation=CAMERA["elevation"],
        lookat=(0.0, 0.0, camera_frame(scene.spec)[1]),
        overlay=lambda _data: scene.overlay_points,
        path=path,
        total=round(seconds * fps) // every + 1,
        progress=progress,
    )


def frame_hook(scene: SkeletonScene, recorder: VideoRecorder) -> Callable[[Character], None]:
    """A :func:`robopfnn.motion.character_run.run_character` frame hook: pose the skeleton,
    aim the recorder's camera at the root (:func:`camera_frame`'s height above it), record."""
    look = camera_frame(scene.spec)[1]

    def hook(character: Character) -> None:
        scene.show(character)
        recorder.cam.lookat[:] = (*character.root_xy, look)
        recorder(scene.model, scene.data)

    return hook
