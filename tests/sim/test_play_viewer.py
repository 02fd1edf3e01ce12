"""``robopfnn play`` in MuJoCo's own viewer window, as a person at the screen sees it.

A virtual X screen (Xvfb) holds the window; xdotool types the keys and xwd reads the window
back (parsed here, :func:`read_xwd`). The run steers the scripted expert by the keyboard: three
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
import re
import select
import shutil
import struct
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import imageio.v3 as iio
import numpy as np
import pytest

from robopfnn.command.sources import STEPS_PER_RANGE
from sim.registry import task_for

TOOLS = ("Xvfb", "xdotool", "xwd")
SCREEN = "1920x1080x24"
SECONDS = 8.0
"""Length of the run [s] (simulated; the viewer holds real time)."""
PRESSES = 3
WINDOW_WAIT_S = 60.0
"""Longest wait for the window (imports and the first frame, under load) [s]."""
PLAY = "import sys; from robopfnn.cli import main; sys.exit(main())"
NO_WINDOW = re.compile(
    r"GLX|GLFW|libGL error|could not initialize|failed to create|cannot open display", re.I
)
"""Words of a viewer that died for want of a GL-capable display, not for a bug of ours."""

_XWD_FIELDS = (
    "header_size file_version pixmap_format pixmap_depth width height xoffset byte_order "
    "bitmap_unit bitmap_bit_order bitmap_pad bits_per_pixel bytes_per_line visual_class "
    "red_mask green_mask blue_mask bits_per_rgb colormap_entries ncolors window_width "
    "window_height window_x window_y window_bdrwidth"
).split()
"""The 25 big-endian CARD32 fields of an ``XWDFileHeader`` (X11 ``XWDFile.h``, version 7)."""
_ZPIXMAP, _TRUECOLOR, _DIRECTCOLOR, _MSB_FIRST = 2, 4, 5, 1


def read_xwd(data: bytes) -> np.ndarray:
    """An xwd dump (ZPixmap, True/DirectColor, 24 or 32 bits a pixel) as an RGB image
    ``(H, W, 3)`` uint8. After the header and the window name come ``ncolors`` 12-byte colour
    entries (unused by a true-colour visual), then the rows of ``bytes_per_line`` each."""
    f = dict(zip(_XWD_FIELDS, struct.unpack(">25I", data[:100]), strict=True))
    ok = f["file_version"] == 7 and f["pixmap_format"] == _ZPIXMAP
    if not ok or f["visual_class"] not in (_TRUECOLOR, _DIRECTCOLOR):
        raise ValueError(f"not a true-colour ZPixmap xwd dump: {f}")
    nbytes = f["bits_per_pixel"] // 8
    if nbytes not in (3, 4):
        raise ValueError(f"{f['bits_per_pixel']} bits a pixel: only 24 and 32 are read")
    h, w, stride = f["height"], f["width"], f["bytes_per_line"]
    start = f["header_size"] + 12 * f["ncolors"]
    rows = np.frombuffer(data, np.uint8, stride * h, start).reshape(h, stride)
    px = rows[:, : w * nbytes].reshape(h, w, nbytes).astype(np.uint32)
    if f["byte_order"] == _MSB_FIRST:
        px = px[..., ::-1]
    value = sum(px[..., i] << np.uint32(8 * i) for i in range(nbytes))
    rgb = [_channel(value, f[m]) for m in ("red_mask", "green_mask", "blue_mask")]
    return np.stack(rgb, axis=-1).astype(np.uint8)


def _channel(value: np.ndarray, mask: int) -> np.ndarray:
    shift = (mask & -mask).bit_length() - 1
    top = mask >> shift
    return ((value & mask) >> shift) * 255 // top


def _xwd_bytes(rgb: np.ndarray, nbytes: int, msb_first: bool) -> bytes:
    """A dump as X writes one (a second writer of the format, for the reader's test)."""
    h, w, _ = rgb.shape
    stride = -(-w * nbytes // 4) * 4
    name = b"probe\0"
    fields = dict.fromkeys(_XWD_FIELDS, 0) | {
        "header_size": 100 + len(name), "file_version": 7, "pixmap_format": _ZPIXMAP,
        "pixmap_depth": 24, "width": w, "height": h, "byte_order": int(msb_first),
        "bits_per_pixel": 8 * nbytes, "bytes_per_line": stride, "visual_class": _TRUECOLOR,
        "red_mask": 0xFF0000, "green_mask": 0xFF00, "blue_mask": 0xFF, "ncolors": 2,
    }  # fmt: skip
    value = (rgb[..., 0].astype(np.uint32) << 16) | (rgb[..., 1].astype(np.uint32) << 8)
    value |= rgb[..., 2]
    order = ">u4" if msb_first else "<u4"
    px = value.astype(order).view(np.uint8).reshape(h, w, 4)
    px = (px[..., 4 - nbytes :] if msb_first else px[..., :nbytes]).reshape(h, w * nbytes)
    rows = np.zeros((h, stride), np.uint8)
    rows[:, : w * nbytes] = px
    header = struct.pack(">25I", *(fields[k] for k in _XWD_FIELDS))
    return header + name + bytes(12 * 2) + rows.tobytes()


@pytest.mark.parametrize(("nbytes", "msb_first"), [(4, False), (4, True), (3, False), (3, True)])
def test_read_xwd_reads_back_what_x_writes(nbytes: int, msb_first: bool) -> None:
    rgb = np.random.default_rng(0).integers(0, 256, (5, 7, 3), dtype=np.uint8)
    assert np.array_equal(read_xwd(_xwd_bytes(rgb, nbytes, msb_first)), rgb)


@pytest.fixture(scope="module")
def display() -> Iterator[str]:
    """A virtual X screen's name (``":N"``); Xvfb picks a free number itself (``-displayfd``)."""
    missing = [t for t in TOOLS if shutil.which(t) is None]
    if missing:
        pytest.skip(f"{', '.join(missing)} not installed (apt-get install xvfb xdotool x11-apps)")
    read_end, write_end = os.pipe()
    server = subprocess.Popen(
        ["Xvfb", "-displayfd", str(write_end), "-screen", "0", SCREEN, "-nolisten", "tcp"],
        pass_fds=(write_end,), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
    )  # fmt: skip
    os.close(write_end)
    try:
        number = _read_display_number(read_end, server)
        yield f":{number}"
    finally:
        os.close(read_end)
        server.terminate()
        try:
            server.wait(10)
        except subprocess.TimeoutExpired:
            server.kill()
            server.wait()


def _read_display_number(fd: int, server: subprocess.Popen[bytes]) -> int:
    ready, _, _ = select.select([fd], [], [], 30.0)
    text = os.read(fd, 64).decode() if ready else ""
    if not text.strip().isdigit():
        server.kill()
        _, err = server.communicate()
        pytest.skip(f"Xvfb did not start: {err.decode(errors='replace').strip()[-300:]}")
    return int(text)


def _x(display: str, *args: str, check: bool = True) -> str:
    env = {**os.environ, "DISPLAY": display}
    done = subprocess.run(args, env=env, capture_output=True, text=True, timeout=30)
    if check and done.returncode != 0:
        raise RuntimeError(f"{' '.join(args)}: exit {done.returncode}: {done.stderr.strip()}")
    return done.stdout


def _screenshot(display: str, window: str) -> np.ndarray:
    env = {**os.environ, "DISPLAY": display}
    dump = subprocess.run(["xwd", "-id", window, "-silent"], env=env, capture_output=True,
                          timeout=30, check=True)  # fmt: skip
    return read_xwd(dump.stdout)


def _wait_for_window(display: str, play: subprocess.Popen[str], log: Path) -> str:
    """The viewer window's id; skips when GLFW or GL said why there is none (the viewer's
    thread dies with such a word, and play either ends or waits for it forever)."""
    end = time.monotonic() + WINDOW_WAIT_S
    search = ("xdotool", "search", "--onlyvisible", "--name", "^MuJoCo")
    while time.monotonic() < end and play.poll() is None:
        found = _x(display, *search, check=False).split()  # exit 1: none yet
        if found:
            return found[0]
        time.sleep(0.2)
    err = log.read_text(errors="replace")
    if NO_WINDOW.search(err):
        pytest.skip(f"the viewer could not open a window here: {err.strip()[-300:]}")
    ended = f"play ended (exit {play.returncode})" if play.poll() is not None else "no window"
    pytest.fail(f"{ended} within {WINDOW_WAIT_S:.0f} s: {err[-2000:]}")


def _viewport_columns(img: np.ndarray) -> tuple[int, int] | None:
    """The 3D view's columns: where the bottom row shows the blue floor, between the panels
    (None before the first frame is drawn)."""
    r, g, b = (img[-1, :, i].astype(int) for i in range(3))
    floor = np.flatnonzero((b - r > 30) & (g - r > 10))
    if len(floor) < img.shape[1] // 10:
        return None
    return int(floor[0]), int(floor[-1]) + 1


def _overlay_lines(img: np.ndarray) -> list[np.ndarray]:
    """The overlay's text lines, top-left of the 3D view: each as its rows' pixels ``(h, w, 3)``,
    found by the labels' grey (one line a label: command, measured, phase, style, keys)."""
    view = _viewport_columns(img)
    if view is None:
        return []
    x0, x1 = view
    box = img[: img.shape[0] // 3, x0:x1].astype(int)
    grey = (np.ptp(box, axis=2) < 6) & (box[..., 0] > 150) & (box[..., 0] < 215)
    rows = np.flatnonzero(grey.sum(axis=1) >= 2)
    if not len(rows):
        return []
    breaks = np.flatnonzero(np.diff(rows) > 5)  # a descender (the y of "style") is no line
    starts = [rows[0], *rows[breaks + 1]]
    stops = [*rows[breaks], rows[-1]]
    return [box[max(0, a - 3) : b + 4] for a, b in zip(starts, stops, strict=True)]


def _white(line: np.ndarray) -> int:
    """How many pixels of a text line are the values' white."""
    return int((line.min(axis=2) >= 230).sum())


def _overlay_shown(display: str, window: str, timeout_s: float) -> np.ndarray | None:
    """The first screenshot whose overlay has its five lines with values in them."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        img = _screenshot(display, window)
        lines = _overlay_lines(img)
        if len(lines) == 5 and all(_white(x) > 0 for x in lines[:2]):
            return img
        time.sleep(0.2)
    return None


def _robot_centre(img: np.ndarray) -> np.ndarray:
    """The orange body's centroid on the screen [px] (x, y)."""
    r, g, b = (img[..., i].astype(int) for i in range(3))
    ys, xs = np.nonzero((r > 180) & (g > 80) & (g < 190) & (b < 90))
    assert len(xs) > 200, "no orange robot body in the picture"
    return np.array([xs.mean(), ys.mean()])


def _command_line_changed(display: str, window: str, before: int, timeout_s: float) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        lines = _overlay_lines(_screenshot(display, window))
        if lines and _white(lines[0]) > 3 * before:
            return True
        time.sleep(0.2)
    return False


def _start_play(display: str, out: Path, log: Path) -> subprocess.Popen[str]:
    env = {**os.environ, "DISPLAY": display, "MUJOCO_GL": "glfw", "LIBGL_ALWAYS_SOFTWARE": "1"}
    env.pop("WAYLAND_DISPLAY", None)
    args = ["play", "--robot", "quadruped", "--expert", "--commands", "keyboard",
            "--seconds", f"{SECONDS:g}", "--json", str(out)]  # fmt: skip
    with log.open("w") as err:
        return subprocess.Popen([sys.executable, "-c", PLAY, *args], env=env, cwd=out.parent,
                                stdout=subprocess.PIPE, stderr=err, text=True)  # fmt: skip


def _finish(play: subprocess.Popen[str], out: Path, timeout_s: float) -> str:
    """``play``'s stdout once it has written its JSON and exited; a process still tearing
    its window down 15 s after the JSON (seen under load: GLFW's teardown hangs, as it may
    crash) is killed."""
    deadline = time.monotonic() + timeout_s
    while play.poll() is None and not out.exists() and time.monotonic() < deadline:
        time.sleep(0.2)
    try:
        stdout, _ = play.communicate(timeout=15.0)
    except subprocess.TimeoutExpired:
        play.kill()
        stdout, _ = play.communicate()
    return stdout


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
    try:
        window = _wait_for_window(display, play, log)
        before = _overlay_shown(display, window, 20.0)
        assert before is not None, "the overlay never showed its five lines"
        stop_white = _white(_overlay_lines(before)[0])
        # no window manager here to give the window the focus; then type as a keyboard does
        # (XTEST, to the focused window), not by events sent to the window
        _x(display, "xdotool", "windowfocus", "--sync", window)
        _x(display, "xdotool", "key", "--delay", "100", *["Up"] * PRESSES)
        assert _command_line_changed(display, window, stop_white, 10.0), (
            "the overlay's command line still reads 'stop' 10 s after the keys"
        )
        time.sleep(2.0)  # the robot walks off
        after = _screenshot(display, window)
        stdout = _finish(play, out, 60 + 4 * SECONDS)
    finally:
        if play.poll() is None:
            play.kill()
            play.wait()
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
    lines = _overlay_lines(after)
    assert len(lines) == 5, "the overlay lost lines"
    assert _white(lines[0]) > 3 * stop_white
    moved = np.linalg.norm(_robot_centre(after) - _robot_centre(before))
    assert moved > 50.0, f"the robot moved {moved:.1f} px on the screen"  # ~200 px at 0.19 m/s
