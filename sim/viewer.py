"""MuJoCo's passive viewer for a live run: opened on the first frame, the overlay handed over
when it changes, real time held.

``set_texts`` waits until the render thread has taken the previous text, once a frame: handing
it over every step would hold the loop to the render rate (slow motion where a frame takes
longer than a step, as under software GL), so :meth:`LiveWindow.show` hands it over when what
it shows changed, else at most every ``overlay_period_s``. It is not called under
``handle.lock()``: the render thread takes that lock before it takes the text, so the wait
would never end. :class:`sim.play.ViewerSession` (a legged robot under keys) and
:class:`sim.arm.viewer.GoalViewer` (the arm's draggable goal) are built on it.
"""

from __future__ import annotations

import math
import queue
import time
from collections.abc import Callable, Hashable
from typing import Any

import mujoco

from sim.realtime import RealTimeClock

OVERLAY_PERIOD_S = 0.25
"""Longest time between two refreshes of the overlay [s] (wall)."""


class LiveWindow:
    """One viewer window.

    Args:
        realtime: Hold real time (False: as fast as it computes).
        launch: ``mujoco.viewer.launch_passive`` or a stand-in with its signature.
        overlay_period_s: Longest wait [s] before an unchanged overlay is shown anew (its
            measured values move).
        key_callback: Called by the viewer's thread with each key press (GLFW key code).
    """

    def __init__(
        self,
        realtime: bool = True,
        launch: Any = None,
        overlay_period_s: float = OVERLAY_PERIOD_S,
        key_callback: Callable[[int], None] | None = None,
    ) -> None:
        self.realtime = realtime
        self._launch = launch
        self.overlay_period_s = overlay_period_s
        self._key_callback = key_callback
        self.handle: Any = None
        self.clock = RealTimeClock()
        self._shown: Hashable = None
        self._shown_at = -math.inf

    def open(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Open the window, once (later calls do nothing)."""
        if self.handle is not None:
            return
        launch = self._launch
        if launch is None:
            import mujoco.viewer

            launch = mujoco.viewer.launch_passive
        keys = {} if self._key_callback is None else {"key_callback": self._key_callback}
        self.handle = launch(model, data, **keys)
        self.clock.start(float(data.time))

    def show(self, what: Hashable, texts: Callable[[], tuple[str, str]]) -> None:
        """Hand the overlay's two columns ``texts()`` to the viewer when ``what`` (the state it
        shows) changed or ``overlay_period_s`` has passed."""
        now = time.perf_counter()
        if what == self._shown and now - self._shown_at < self.overlay_period_s:
            return
        self.handle.set_texts((None, None, *texts()))
        self._shown, self._shown_at = what, now

    def sync(self) -> None:
        """Exchange state with the viewer (the user's perturbations reach ``data``)."""
        self.handle.sync()

    def pace(self, sim_time: float) -> None:
        """Hold real time at ``sim_time`` [s] (when ``realtime``)."""
        if self.realtime:
            self.clock.pace(sim_time)

    @property
    def late_steps(self) -> int:
        """Steps that ran more than :data:`sim.realtime.LATE_S` behind the wall clock."""
        return self.clock.late_steps

    def running(self) -> bool:
        return self.handle is None or bool(self.handle.is_running())

    def close(self) -> None:
        if self.handle is not None:
            self.handle.close()


class WindowSession:
    """What the live sessions built on a :class:`LiveWindow` share: the handle, the late
    steps, whether the window is open, closing it, and key presses queued by the viewer's
    thread for the loop's (a subclass sets ``window``, and ``keys`` where it takes keys)."""

    window: LiveWindow
    keys: queue.SimpleQueue[int] | None = None

    @property
    def handle(self) -> Any:
        """The viewer's handle (None until the first frame)."""
        return self.window.handle

    @property
    def late_steps(self) -> int:
        """Steps that ran more than :data:`sim.realtime.LATE_S` behind the wall clock."""
        return self.window.late_steps

    def hand_keys(self, keyboard: Any) -> None:
        """Hand the queued key presses to ``keyboard`` (its ``press``), on the loop's thread."""
        while self.keys is not None:
            try:
                keyboard.press(self.keys.get_nowait())
            except queue.Empty:
                return

    def running(self) -> bool:
        return self.window.running()

    def close(self) -> None:
        self.window.close()
