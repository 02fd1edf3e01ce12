"""A character steered live in MuJoCo's own viewer: its skeleton, the keys, the overlay.

:class:`CharacterViewer` is a :func:`robopfnn.motion.character_run.run_character` frame hook
(and its ``keep_going``): on the first frame it opens ``mujoco.viewer.launch_passive`` on the
skeleton's scene (:class:`sim.character.skeleton.SkeletonScene`); each frame it poses the
skeleton, hands the queued key presses to the keyboard source (the viewer calls
``key_callback`` on its own thread; the next frame's poll sees them, so a press changes the
command on the very next frame), keeps the camera's look-at point on the character (its
distance and angles stay the user's), writes the overlay (command, measured speed, phase,
style, the last key's word, :func:`sim.play.overlay_lines`) and holds real time at the
character's frame rate.
"""

from __future__ import annotations

import math
import queue
from typing import Any

import numpy as np

from robopfnn.command.command import Command
from robopfnn.command.sources import KeyboardSource
from robopfnn.motion.character import Character
from sim.character.skeleton import CAMERA, SkeletonScene, camera_frame
from sim.play import SPEED_TAU_S, overlay_lines
from sim.viewer import OVERLAY_PERIOD_S, LiveWindow, WindowSession

CHARACTER_KEYS = "arrows/WASD speed, Q/E side, 1-9 ,/. style, 0 default, space stop, R reset"
"""The overlay's line of keys until the first press."""


class CharacterViewer(WindowSession):
    """The viewer side of a live character run (pass :meth:`frame` as ``on_frame`` and
    :meth:`running` as ``keep_going``).

    Args:
        scene: The character's skeleton scene.
        keyboard: The keyboard source the viewer's keys go to (the run's source, or one
            beside a timeline: then keys show on the overlay only).
        realtime: Hold real time (False: as fast as it computes).
        launch: ``mujoco.viewer.launch_passive`` or a stand-in with its signature.
        overlay_period_s: Longest wait [s] before the measured speed and phase are shown anew.
    """

    def __init__(
        self,
        scene: SkeletonScene,
        keyboard: KeyboardSource,
        realtime: bool = True,
        launch: Any = None,
        overlay_period_s: float = OVERLAY_PERIOD_S,
    ) -> None:
        self.scene = scene
        self.keyboard = keyboard
        self.keys: queue.SimpleQueue[int] = queue.SimpleQueue()
        self.window = LiveWindow(realtime, launch, overlay_period_s, self.keys.put)
        self.speed = np.zeros(3)
        """The root's velocity (forward, left [m/s], turn [rad/s]), low-passed over
        :data:`sim.play.SPEED_TAU_S`."""
        self.frames = 0

    def frame(self, character: Character) -> None:
        """Show ``character`` after a frame and take the keys pressed meanwhile."""
        self.scene.show(character)
        dt = 1.0 / character.spec.fps
        self.scene.data.time = self.frames * dt
        self.frames += 1
        first = self.window.handle is None
        self.window.open(self.scene.model, self.scene.data)
        handle = self.window.handle
        self.hand_keys(self.keyboard)
        self._measure(character, dt)
        with handle.lock():
            distance, look = camera_frame(character.spec)
            if first:
                handle.cam.distance = distance
                for k, v in CAMERA.items():
                    setattr(handle.cam, k, v)
            handle.cam.lookat[:] = (*character.root_xy, look)
        cmd = character.trajectory.command
        self.window.show((cmd, self.keyboard.message), lambda: self._overlay(character, cmd))
        self.window.sync()
        self.window.pace(float(self.scene.data.time))

    def _measure(self, character: Character, dt: float) -> None:
        v = np.asarray(character.last_motion, dtype=float) / dt
        if self.frames == 1:
            self.speed[:] = v
        else:
            self.speed += (1.0 - math.exp(-dt / SPEED_TAU_S)) * (v - self.speed)

    def _overlay(self, character: Character, cmd: Command) -> tuple[str, str]:
        speed = (float(self.speed[0]), float(self.speed[1]), float(self.speed[2]))
        note = self.keyboard.message or CHARACTER_KEYS
        return overlay_lines(cmd, speed, character.phase, cmd.style, note)

