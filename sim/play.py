"""``robopfnn play``: a robot steered live in MuJoCo's viewer, or the same loop headless.

The loop is :func:`sim.steer.run_commands`; this module adds what a person at the screen needs:
:class:`ViewerSession` opens ``mujoco.viewer.launch_passive`` on the first frame, hands key
presses to the keyboard source (the viewer calls ``key_callback`` on its own thread, so presses
are queued and taken on the loop's), holds real time (sleeping off each step's spare time and
counting the steps that ran late), and writes the overlay: the command, the measured speed and
turn rate, the phase, the style and the last key's word. :func:`overlay_lines` builds that
text for the viewer and the tests alike; :func:`plot_run` draws a run's commanded and measured
velocity for a person to look at.
"""

from __future__ import annotations

import math
import queue
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from robopfnn.command.command import Command
from robopfnn.command.sources import KeyboardSource
from sim.steer import SteerRun, measured_velocity
from sim.viewer import OVERLAY_PERIOD_S, LiveWindow, WindowSession

SPEED_TAU_S = 0.5
"""Time constant of the overlay's measured speed [s]: about a gait cycle, so that the sway
within a step does not read as speed."""


def overlay_lines(
    cmd: Command, speed: tuple[float, float, float], phase: float, style: str | None, note: str
) -> tuple[str, str]:
    """The overlay's two columns (labels, values) for a command, the measured base velocity
    ``(forward, left, yaw rate)``, the phase [rad], the style and a note."""
    c = "stop" if cmd.stop else f"{cmd.vx:+.2f} m/s  {cmd.vy:+.2f} m/s  {cmd.yaw_rate:+.2f} rad/s"
    m = f"{speed[0]:+.2f} m/s  {speed[1]:+.2f} m/s  {speed[2]:+.2f} rad/s"
    p = "-" if not math.isfinite(phase) else f"{phase:.2f} rad"
    labels = "command\nmeasured\nphase\nstyle\nkeys"
    values = f"{c}\n{m}\n{p}\n{style or 'default'}\n{note or 'arrows/WASD speed, space stop'}"
    return labels, values


def base_velocity(data: mujoco.MjData, base_body: int) -> tuple[float, float, float]:
    """The base's velocity on the floor in its heading frame ``(forward, left, yaw rate)``."""
    v = np.zeros(6)
    mujoco.mj_objectVelocity(data.model, data, mujoco.mjtObj.mjOBJ_BODY, base_body, v, 0)
    rot = np.asarray(data.xmat[base_body]).reshape(3, 3)
    yaw = math.atan2(rot[1, 0], rot[0, 0])
    c, s = math.cos(yaw), math.sin(yaw)
    return (c * v[3] + s * v[4], -s * v[3] + c * v[4], float(v[2]))


class ViewerSession(WindowSession):
    """The viewer side of a live run (pass :meth:`frame` as the loop's ``on_frame``,
    :meth:`command` as ``on_command``, :meth:`running` as ``keep_going``).

    Args:
        keyboard: The keyboard source the viewer's keys go to.
        base_body: The base body's id (for the measured speed).
        policy: The driving policy (its ``phase``, when it has one).
        realtime: Hold real time (False: as fast as it computes).
        launch: ``mujoco.viewer.launch_passive`` or a stand-in with its signature.
        overlay_period_s: Longest wait [s] before the measured speed and phase are shown anew;
            a new command, style or key word is shown at the next frame.
    """

    def __init__(
        self,
        keyboard: KeyboardSource,
        base_body: int,
        policy: Any,
        realtime: bool = True,
        launch: Any = None,
        overlay_period_s: float = OVERLAY_PERIOD_S,
    ) -> None:
        self.keyboard = keyboard
        self.base_body = base_body
        self.policy = policy
        self.keys: queue.SimpleQueue[int] = queue.SimpleQueue()
        self.window = LiveWindow(realtime, launch, overlay_period_s, self.keys.put)
        self.cmd = Command(stop=True)
        self.speed = np.zeros(3)
        """The base's velocity (forward, left, yaw rate), low-passed over ``SPEED_TAU_S``."""
        self._speed_t: float | None = None

    def command(self, cmd: Command) -> None:
        self.cmd = cmd

    def take_keys(self) -> None:
        """Hand the queued key presses to the keyboard source."""
        self.hand_keys(self.keyboard)

    def frame(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        self.window.open(model, data)
        self.take_keys()
        self._measure(data)
        self.window.show((self.cmd, self.keyboard.message), self._overlay)
        self.window.sync()
        self.window.pace(float(data.time))

    def _measure(self, data: mujoco.MjData) -> None:
        v = np.asarray(base_velocity(data, self.base_body))
        t = float(data.time)
        if self._speed_t is None or t < self._speed_t:  # the first frame, or a reset
            self.speed[:] = v
        else:
            self.speed += (1.0 - math.exp(-(t - self._speed_t) / SPEED_TAU_S)) * (v - self.speed)
        self._speed_t = t

    def _overlay(self) -> tuple[str, str]:
        phase = float(getattr(self.policy, "phase", math.nan))
        speed = (float(self.speed[0]), float(self.speed[1]), float(self.speed[2]))
        return overlay_lines(self.cmd, speed, phase, self.cmd.style, self.keyboard.message)


def run_trace(
    run: SteerRun, window_s: float, every_s: float = 0.1
) -> dict[str, list[float | None]]:
    """The run's commanded and measured velocity every ``every_s`` [s], for the JSON."""
    vel, _ = measured_velocity(run, window_s)
    k = max(1, round(every_s / run.dt))
    sel = slice(0, len(run.t), k)

    def r(a: np.ndarray) -> list[float | None]:
        return [round(float(v), 4) if np.isfinite(v) else None for v in a]

    return {
        "t": r(run.t[sel]),
        "vx_commanded": r(run.commanded[sel, 0]),
        "yaw_rate_commanded": r(run.commanded[sel, 2]),
        "vx_measured": r(vel[sel, 0]),
        "yaw_rate_measured": r(vel[sel, 2]),
    }


def plot_run(run: SteerRun, window_s: float, path: Path, title: str) -> Path:
    """Commanded and measured forward speed and turn rate over time (falls marked)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    vel, _ = measured_velocity(run, window_s)
    fig, axes = plt.subplots(2, 1, figsize=(9, 5), sharex=True)
    for ax, i, unit in ((axes[0], 0, "forward [m/s]"), (axes[1], 2, "turn rate [rad/s]")):
        ax.step(run.t, run.commanded[:, i], where="post", color="tab:gray", label="commanded")
        ax.plot(run.t, vel[:, i], color="tab:blue", label=f"measured (over {window_s:.2f} s)")
        ax.set_ylabel(unit)
        ax.grid(alpha=0.3)
        if run.time_to_fall_s is not None:
            ax.axvline(run.time_to_fall_s, color="tab:red", ls="--", label="fell")
    axes[0].legend(fontsize=8, loc="upper right")
    axes[1].set_xlabel("time [s]")
    fig.suptitle(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
