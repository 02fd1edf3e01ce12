"""Stance pins: a foot in contact held where it touched down, as a hard IK constraint.

A soft foot task loses to the other tasks whenever they pull hard (the body moving, another
foot catching up), and the foot slides. A pin is a mink task passed to
:func:`mink.solve_ik` as an equality constraint instead: every IK step must keep the frame
on its pin (``J dq = -e``, the linearisation drift corrected at once), so a stance foot moves
only by the second-order error of one step. :class:`PointPin` holds a point (3 rows, for
point feet and 3-joint legs); a :class:`mink.FrameTask` used the same way holds a whole pose
(6 rows, for flat feet on 6-joint legs), see :func:`pose_pin`.
"""

from __future__ import annotations

import mink
import mujoco
import numpy as np

_JAC = {"body": mujoco.mj_jacBody, "site": mujoco.mj_jacSite, "geom": mujoco.mj_jacGeom}
_OBJ = {
    "body": mujoco.mjtObj.mjOBJ_BODY,
    "site": mujoco.mjtObj.mjOBJ_SITE,
    "geom": mujoco.mjtObj.mjOBJ_GEOM,
}


class PointPin(mink.Task):
    """Hold the origin of a frame at a world point.

    Args:
        model: The robot.
        frame: Frame name.
        frame_type: ``"body"``, ``"site"`` or ``"geom"``.
    """

    def __init__(self, model: mujoco.MjModel, frame: str, frame_type: str) -> None:
        super().__init__(cost=np.ones(3), gain=1.0)
        self.frame_id = mujoco.mj_name2id(model, _OBJ[frame_type], frame)
        if self.frame_id < 0:
            raise KeyError(f"{frame_type} {frame!r}")
        self.frame_type = frame_type
        self._xpos = {"body": "xpos", "site": "site_xpos", "geom": "geom_xpos"}[frame_type]
        self._jac = _JAC[frame_type]
        self.point = np.zeros(3)
        self._jacp = np.zeros((3, model.nv))

    def position(self, configuration: mink.Configuration) -> np.ndarray:
        """World position ``(3,)`` [m] of the frame now."""
        return np.array(getattr(configuration.data, self._xpos)[self.frame_id])

    def pin_here(self, configuration: mink.Configuration) -> None:
        """Pin the frame where it is now."""
        self.point = self.position(configuration)

    def compute_error(self, configuration: mink.Configuration) -> np.ndarray:
        """Position error ``(3,)`` [m] of the frame from its pin, world axes."""
        return self.position(configuration) - self.point

    def compute_jacobian(self, configuration: mink.Configuration) -> np.ndarray:
        """Translational Jacobian ``(3, nv)`` of the frame's origin, world axes."""
        self._jac(configuration.model, configuration.data, self._jacp, None, self.frame_id)
        return self._jacp


def pose_pin(frame: str, frame_type: str) -> mink.FrameTask:
    """A 6-row pin: a :class:`mink.FrameTask` whose target is set by :func:`pin_pose_here`."""
    return mink.FrameTask(frame, frame_type, position_cost=1.0, orientation_cost=1.0)


def pin_pose_here(task: mink.FrameTask, configuration: mink.Configuration) -> None:
    """Pin a pose pin's frame where it is now."""
    task.set_target(configuration.get_transform_frame_to_world(task.frame_name, task.frame_type))
