"""The arm's goal in MuJoCo's viewer: a marker the user drags, the goal source of a live run.

MuJoCo's viewer moves a mocap body with the mouse (double-click it to select it, then
Ctrl+right-drag to move it), and the arm's goal site sits on such a body; but the viewer
selects bodies by their geoms, and the goal body has none. :func:`draggable_goal_model`
compiles a scene with a small sphere on it that collides with nothing (no robot, obstacle or
floor geom in :class:`sim.env.GeomClasses`), so the run's physics are the scene's.

:class:`GoalViewer` opens ``mujoco.viewer.launch_passive`` on the first frame (pass
:meth:`GoalViewer.frame` as the loop's ``on_frame``, :meth:`GoalViewer.running` as
``keep_going``, the viewer itself as the goal source). After each sync, where the viewer
applies the user's drag, it answers the marker's position; :func:`sim.arm.follow.follow_goals`
moves the goal there once it has moved by 1 cm (at most every 0.2 s: a move costs 40-90 ms,
most of it the guide's rebuild). A goal the stage refuses puts the marker back on the goal
in force once the user lets go of it, with the reason on the overlay. With a ``script`` (a
goal timeline) the script moves the goal and the viewer only shows it.
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np

from robopfnn.command.goals import GoalSource
from robopfnn.errors import ConfigError
from sim import robot as robotlib
from sim.arm.task import ArmStage
from sim.scene import Scene, SpecFactory, build_spec, default_spec_factory
from sim.viewer import LiveWindow, WindowSession

HANDLE_RADIUS_M = 0.02
"""Radius of the goal's draggable sphere [m] (a little larger than the goal site's 15 mm)."""


def draggable_goal_model(scene: Scene, factory: SpecFactory | None = None) -> mujoco.MjModel:
    """``scene`` compiled with a non-colliding sphere on its goal's mocap body.

    Raises:
        ConfigError: the robot's scene has no goal mocap body.
    """
    spec = build_spec(scene, (factory or default_spec_factory(scene.robot))())
    body = spec.body(robotlib.GOAL_BODY)
    if body is None:
        raise ConfigError(f"the scene has no mocap body {robotlib.GOAL_BODY!r} to drag")
    g = body.add_geom()
    g.name = "goal_handle"
    g.type = mujoco.mjtGeom.mjGEOM_SPHERE
    g.size = [HANDLE_RADIUS_M, 0.0, 0.0]
    g.contype = 0
    g.conaffinity = 0
    g.rgba = [0.1, 0.9, 0.2, 0.35]
    return spec.compile()


class GoalViewer(GoalSource, WindowSession):
    """The viewer side of a live run under a moving goal.

    Args:
        stage: The arm's stage (its goal in force and the goal's mocap body).
        script: Goals to follow instead of the marker (the viewer then only shows them).
        realtime: Hold real time (False: as fast as it computes).
        launch: ``mujoco.viewer.launch_passive`` or a stand-in with its signature.
    """

    def __init__(
        self,
        stage: ArmStage,
        script: GoalSource | None = None,
        realtime: bool = True,
        launch: Any = None,
    ) -> None:
        self.stage = stage
        self.script = script
        self.window = LiveWindow(realtime, launch)
        self._mocap = int(stage.model.body_mocapid[stage.model.site_bodyid[stage.spec.goal_site]])
        if self._mocap < 0:
            raise ConfigError("the goal site is on no mocap body: the viewer cannot move it")
        self.marker: np.ndarray | None = None
        self.note = ""
        self._refused: np.ndarray | None = None
        self._goal_seen: np.ndarray | None = None

    def poll(self, t_s: float) -> np.ndarray | None:
        if self.script is not None:
            return self.script.poll(t_s)
        return None if self.marker is None else self.marker.copy()

    def finished(self, t_s: float) -> bool:
        return self.script is not None and self.script.finished(t_s)

    def refused(self, goal: np.ndarray, why: str) -> None:
        self._refused = np.array(goal, dtype=float)
        self.note = why

    def frame(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Sync the window (the user's drag reaches ``data``), read the marker, hold time."""
        self.window.open(model, data)
        self.window.sync()
        if self._goal_seen is None or not np.array_equal(self._goal_seen, self.stage.goal):
            self._goal_seen, self.note = self.stage.goal.copy(), ""  # a goal moved: news
        marker = np.array(data.mocap_pos[self._mocap], dtype=float)
        refused = self._refused is not None and np.linalg.norm(marker - self._refused) <= 0.01
        if refused or (self.script is not None and not np.array_equal(marker, self.stage.goal)):
            data.mocap_pos[self._mocap] = self.stage.goal  # back on the goal in force
            mujoco.mj_kinematics(model, data)  # the observation reads the site now
            marker = self.stage.goal.copy()
        self.marker = marker
        self.window.show((self.note, tuple(self.stage.goal)), lambda: self.overlay_lines(data))
        self.window.pace(float(data.time))

    def overlay_lines(self, data: mujoco.MjData) -> tuple[str, str]:
        """The overlay's two columns (labels, values): the goal, the end effector's distance
        to it, and how to move it (or why the last goal was refused)."""
        goal = self.stage.goal
        err = float(np.linalg.norm(data.site_xpos[self.stage.spec.ee_site] - goal))
        how = "script" if self.script is not None else "double-click the ball, Ctrl+right-drag"
        values = (f"{goal[0]:+.3f} {goal[1]:+.3f} {goal[2]:+.3f} m\n{err * 100:.1f} cm\n"
                  f"{self.note or how}")  # fmt: skip
        return "goal\ndistance\nmove", values
