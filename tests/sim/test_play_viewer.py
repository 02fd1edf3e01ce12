"""``robopfnn play`` in MuJoCo's own viewer window, as a person at the screen sees it.

A virtual X screen (Xvfb) holds the window; xdotool types the keys and xwd reads the window
back (:mod:`tests.xscreen`). The run steers the scripted expert by the keyboard: three
presses of the up arrow must reach the robot (the JSON trace: the commanded speed rises by three
steps and the measured speed follows), show on the overlay (its command line, "stop" before,
a speed after) and move the robot on the screen. The last picture is kept as
``viewer_after_keys.png`` in the test's tmp folder for a person to look at.

Skips without Xvfb, xdotool or xwd (Debian: ``apt-get install xvfb xdotool x11-apps``), or
where GLFW cannot open a window on the virtual screen; the viewer draws through software GL.
"""

from __future__ import annotations

import json
import os
import struct
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import imageio.v3 as iio
import numpy as np
import pytest

from robopfnn.command.sources import STEPS_PER_RANGE
from sim.registry import task_for
from tests.xscreen import (
    PLAY,
    TRUECOLOR,
    XWD_FIELDS,
    ZPIXMAP,
    overlay_text_lines,
    press_keys_and_watch,
    read_xwd,
    virtual_display,
    white_pixels,
)

SECONDS = 8.0
"""Length of the run [s] (simulated; the viewer holds real time)."""
PRESSES = 3
def _xwd_bytes(rgb: np.ndarray, nbytes: int, msb_first: bool) -> bytes:
    """A dump as X writes one (a second writer of the format, for the reader's test)."""
    h, w, _ = rgb.shape
    stride = -(-w * nbytes // 4) * 4
    name = b"probe\0"
    fields = dict.fromkeys(XWD_FIELDS, 0) | {
        "header_size": 100 + len(name), "file_version": 7, "pixmap_format": ZPIXMAP,
        "pixmap_depth": 24, "width": w, "height": h, "byte_order": int(msb_first),
        "bits_per_pixel": 8 * nbytes, "bytes_per_line": stride, "visual_class": TRUECOLOR,
        "red_mask": 0xFF0000, "green_mask": 0xFF00, "blue_mask": 0xFF, "ncolors": 2,
    }  # fmt: skip
    value = (rgb[..., 0].astype(np.uint32) << 16) | (rgb[..., 1].astype(np.uint32) << 8)
    value |= rgb[..., 2]
    order = ">u4" if msb_first else "<u4"
    px = value.astype(order).view(np.uint8).reshape(h, w, 4)
    px = (px[..., 4 - nbytes :] if msb_first else px[..., :nbytes]).reshape(h, w * nbytes)
    rows = np.zeros((h, stride), np.uint8)
    rows[:, : w * nbytes] = px
    header = struct.pack(">25I", *(fields[k] for k in XWD_FIELDS))
    return header + name + bytes(12 * 2) + rows.tobytes()


@pytest.mark.parametrize(("nbytes", "msb_first"), [(4, False), (4, True), (3, False), (3, True)])
def test_read_xwd_reads_back_what_x_writes(nbytes: int, msb_first: bool) -> None:
    rgb = np.random.default_rng(0).integers(0, 256, (5, 7, 3), dtype=np.uint8)
    assert np.array_equal(read_xwd(_xwd_bytes(rgb, nbytes, msb_first)), rgb)


@pytest.fixture(scope="module")
def display() -> Iterator[str]:
    """A virtual X screen's name (``":N"``)."""
    yield from virtual_display()


def _robot_centre(img: np.ndarray) -> np.ndarray:
    """The orange body's centroid on the screen [px] (x, y)."""
    r, g, b = (img[..., i].astype(int) for i in range(3))
    ys, xs = np.nonzero((r > 180) & (g > 80) & (g < 190) & (b < 90))
    assert len(xs) > 200, "no orange robot body in the picture"
    return np.array([xs.mean(), ys.mean()])


def _start_play(display: str, out: Path, log: Path) -> subprocess.Popen[str]:
    env = {**os.environ, "DISPLAY": display, "MUJOCO_GL": "glfw", "LIBGL_ALWAYS_SOFTWARE": "1"}
    env.pop("WAYLAND_DISPLAY", None)
    args = ["play", "--robot", "quadruped", "--expert", "--commands", "keyboard",
            "--seconds", f"{SECONDS:g}", "--json", str(out)]  # fmt: skip
    with log.open("w") as err:
        return subprocess.Popen([sys.executable, "-c", PLAY, *args], env=env, cwd=out.parent,
                                stdout=subprocess.PIPE, stderr=err, text=True)  # fmt: skip


def _steady(trace: dict[str, list[Any]], key: str, t0: float, t1: float) -> float:
    pairs = zip(trace["t"], trace[key], strict=True)
    vals = [v for t, v in pairs if t0 <= t < t1 and v is not None]
    assert vals, f"no {key} between {t0} and {t1} s"
    return float(np.mean(vals))


def test_keys_in_the_viewer_walk_the_robot_and_show_on_its_overlay(
    display: str, tmp_path: Path
) -> None:
    out, log = tmp_path / "play.json", tmp_path / "play.stderr"
    play = _start_play(display, out, log)
    before, after, stdout = press_keys_and_watch(display, play, log, out, ["Up"] * PRESSES,
                                                 SECONDS, settle_s=2.0)  # the robot walks off
    stop_white = white_pixels(overlay_text_lines(before)[0])
    iio.imwrite(tmp_path / "viewer_after_keys.png", after)
    # the viewer may crash or hang as it closes (seen: SIGSEGV in GLFW's teardown, after the
    # JSON and the summary line are written; killed above); a Python error exits 1 or 2 and
    # fails here
    assert play.returncode == 0 or play.returncode < 0, log.read_text()[-2000:]
    assert stdout.startswith("play: "), (stdout, log.read_text()[-2000:])
    summary = json.loads(out.read_text())
    assert summary["commands"] == "keyboard" and summary["controller"] == "expert"
    assert not summary["fell"]

    # the robot: three steps of a quarter of the forward range, and it walks them
    task = task_for("quadruped")
    ranges = task.stage(task.command_scene(0)).command_ranges()
    want = min(PRESSES * ranges.max_vx / STEPS_PER_RANGE, ranges.max_vx)
    trace = summary["trace"]
    commanded = np.array(trace["vx_commanded"])
    assert commanded[0] == 0.0 and commanded[-1] == pytest.approx(want)
    steps = commanded / (ranges.max_vx / STEPS_PER_RANGE)  # each press one step, none lost
    assert np.allclose(steps, np.round(steps)) and np.all(np.diff(steps) >= 0)
    assert summary["seconds"] == pytest.approx(SECONDS)  # ran to its end, not closed early
    t_end = trace["t"][-1]
    assert _steady(trace, "vx_measured", t_end - 2.0, t_end) > 0.7 * want
    t_press = trace["t"][int(np.flatnonzero(commanded > 0)[0])]
    if t_press > 1.0:  # standing before the keys
        assert abs(_steady(trace, "vx_measured", 0.0, t_press - 0.5)) < 0.05

    # the screen: the overlay's command line grew from "stop" to a speed, and the robot moved
    lines = overlay_text_lines(after)
    assert len(lines) == 5, "the overlay lost lines"
    assert white_pixels(lines[0]) > 3 * stop_white
    moved = np.linalg.norm(_robot_centre(after) - _robot_centre(before))
    assert moved > 50.0, f"the robot moved {moved:.1f} px on the screen"  # ~200 px at 0.19 m/s
