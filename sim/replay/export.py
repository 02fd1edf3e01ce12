"""A retargeted clip as a :class:`robopfnn.motion.clip.Clip`, so it feeds PFNN training.

The clip's joints are the robot's bodies, their world poses turned back into the clip
convention (Y up, forward along +z: robot ``x, y, z`` -> clip ``z, x, y``), sampled at the
source frame rate over the *stretched* duration, so the clip is the motion the robot plays.
Contacts (per locked target, named by the body the target's frame moves with), phase and
labels come from the source frame shown at each time. ``meta`` carries the robot, its joint
names, the joint angles ``q`` [rad] per frame, the map and the time stretch.
"""

from __future__ import annotations

import mujoco
import numpy as np

from robopfnn.motion.clip import Clip
from sim.replay.pipeline import RetargetedClip
from sim.replay.playback import sampled_qpos
from sim.replay.retarget import frame_body

TO_CLIP = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
"""Robot world (x forward, y left, z up) -> clip axes (x left, y up, z forward)."""


def to_clip(rc: RetargetedClip, source: Clip, map_source: str) -> Clip:
    """The robot's motion of ``rc`` as a clip (see the module docstring)."""
    model = rc.model
    t, qpos = sampled_qpos(rc, source.fps)
    near = np.rint(np.interp(t, rc.t_s, np.arange(len(rc.t_s)))).astype(np.int64)
    bodies = [b for b in range(1, model.nbody) if model.body_mocapid[b] < 0]
    names = tuple(model.body(b).name for b in bodies)
    index = {b: k for k, b in enumerate(bodies)}
    parents = np.array([index.get(int(model.body_parentid[b]), -1) for b in bodies])
    data = mujoco.MjData(model)
    pos = np.empty((len(t), len(bodies), 3))
    rot = np.empty((len(t), len(bodies), 3, 3))
    for i, qp in enumerate(qpos):
        data.qpos[:] = qp
        mujoco.mj_kinematics(model, data)
        pos[i] = data.xpos[bodies] @ TO_CLIP.T
        rot[i] = TO_CLIP @ data.xmat[bodies].reshape(-1, 3, 3)
    root = pos[:, 0].copy()
    root[:, 1] = 0.0
    fwd = rot[:, 0, :, 0].copy()  # the base's x axis
    fwd[:, 1] = 0.0
    fwd /= np.maximum(np.linalg.norm(fwd, axis=1, keepdims=True), 1e-12)
    feet = [k for k, tg in enumerate(rc.targets.targets) if tg.contact is not None]
    # each foot's contact is named by the body its frame moves with, a joint of the clip
    foot_bodies = [model.body(frame_body(model, rc.targets.targets[k].frame,
                                         rc.targets.targets[k].frame_type)).name
                   for k in feet]  # fmt: skip
    q = qpos[:, model.jnt_qposadr[model.actuator_trnid[:, 0]]]
    return Clip(
        fps=source.fps, joint_names=names, parents=parents, positions=pos, rotations=rot,
        root_position=root, root_forward=fwd,
        contacts=rc.targets.locked[near][:, feet],
        contact_names=tuple(foot_bodies),
        phase=source.phase[near], labels={k: v[near] for k, v in source.labels.items()},
        label_names=dict(source.label_names), skeleton=source.skeleton if feet else "arm",
        source=f"{source.source}->{rc.robot}",
        meta={"robot": rc.robot, "joint_names": list(rc.joint_names), "root_joint": names[0],
              "q": np.round(q, 6).tolist(), "map": map_source,
              "time_stretch": rc.time_stretch, "speed": rc.speed,
              "source_meta": source.meta},
    )  # fmt: skip
