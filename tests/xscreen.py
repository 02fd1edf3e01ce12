"""A virtual X screen for tests of MuJoCo's own viewer, as a person at the screen sees it.

Xvfb holds the window; xdotool finds it and types keys (XTEST, to the focused window); xwd reads
the window back (:func:`read_xwd`). :func:`virtual_display` skips the test without Xvfb, xdotool
or xwd (Debian: ``apt-get install xvfb xdotool x11-apps``); :func:`wait_for_window` skips it
where GLFW cannot open a window there. The viewer draws through software GL.
"""

from __future__ import annotations

import os
import re
import select
import shutil
import struct
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

TOOLS = ("Xvfb", "xdotool", "xwd")
SCREEN = "1920x1080x24"
WINDOW_WAIT_S = 60.0
"""Longest wait for the window (imports and the first frame, under load) [s]."""
PLAY = "import sys; from robopfnn.cli import main; sys.exit(main())"
NO_WINDOW = re.compile(
    r"GLX|GLFW|libGL error|could not initialize|failed to create|cannot open display", re.I
)
"""Words of a viewer that died for want of a GL-capable display, not for a bug of ours."""

XWD_FIELDS = (
    "header_size file_version pixmap_format pixmap_depth width height xoffset byte_order "
    "bitmap_unit bitmap_bit_order bitmap_pad bits_per_pixel bytes_per_line visual_class "
    "red_mask green_mask blue_mask bits_per_rgb colormap_entries ncolors window_width "
    "window_height window_x window_y window_bdrwidth"
).split()
"""The 25 big-endian CARD32 fields of an ``XWDFileHeader`` (X11 ``XWDFile.h``, version 7)."""
ZPIXMAP, TRUECOLOR, DIRECTCOLOR, MSB_FIRST = 2, 4, 5, 1


def read_xwd(data: bytes) -> np.ndarray:
    """An xwd dump (ZPixmap, True/DirectColor, 24 or 32 bits a pixel) as an RGB image
    ``(H, W, 3)`` uint8. After the header and the window name come ``ncolors`` 12-byte colour
    entries (unused by a true-colour visual), then the rows of ``bytes_per_line`` each."""
    f = dict(zip(XWD_FIELDS, struct.unpack(">25I", data[:100]), strict=True))
    ok = f["file_version"] == 7 and f["pixmap_format"] == ZPIXMAP
    if not ok or f["visual_class"] not in (TRUECOLOR, DIRECTCOLOR):
        raise ValueError(f"not a true-colour ZPixmap xwd dump: {f}")
    nbytes = f["bits_per_pixel"] // 8
    if nbytes not in (3, 4):
        raise ValueError(f"{f['bits_per_pixel']} bits a pixel: only 24 and 32 are read")
    h, w, stride = f["height"], f["width"], f["bytes_per_line"]
    start = f["header_size"] + 12 * f["ncolors"]
    rows = np.frombuffer(data, np.uint8, stride * h, start).reshape(h, stride)
    px = rows[:, : w * nbytes].reshape(h, w, nbytes).astype(np.uint32)
    if f["byte_order"] == MSB_FIRST:
        px = px[..., ::-1]
    value = sum(px[..., i] << np.uint32(8 * i) for i in range(nbytes))
    rgb = [_channel(value, f[m]) for m in ("red_mask", "green_mask", "blue_mask")]
    return np.stack(rgb, axis=-1).astype(np.uint8)


def _channel(value: np.ndarray, mask: int) -> np.ndarray:
    shift = (mask & -mask).bit_length() - 1
    top = mask >> shift
    return ((value & mask) >> shift) * 255 // top


def virtual_display() -> Iterator[str]:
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
        number = read_display_number(read_end, server)
        yield f":{number}"
    finally:
        os.close(read_end)
        server.terminate()
        try:
            server.wait(10)
        except subprocess.TimeoutExpired:
            server.kill()
            server.wait()


def read_display_number(fd: int, server: subprocess.Popen[bytes]) -> int:
    ready, _, _ = select.select([fd], [], [], 30.0)
    text = os.read(fd, 64).decode() if ready else ""
    if not text.strip().isdigit():
        server.kill()
        _, err = server.communicate()
        pytest.skip(f"Xvfb did not start: {err.decode(errors='replace').strip()[-300:]}")
    return int(text)


def xrun(display: str, *args: str, check: bool = True) -> str:
    env = {**os.environ, "DISPLAY": display}
    done = subprocess.run(args, env=env, capture_output=True, text=True, timeout=30)
    if check and done.returncode != 0:
        raise RuntimeError(f"{' '.join(args)}: exit {done.returncode}: {done.stderr.strip()}")
    return done.stdout


def screenshot(display: str, window: str) -> np.ndarray:
    env = {**os.environ, "DISPLAY": display}
    dump = subprocess.run(["xwd", "-id", window, "-silent"], env=env, capture_output=True,
                          timeout=30, check=True)  # fmt: skip
    return read_xwd(dump.stdout)


def wait_for_window(display: str, play: subprocess.Popen[str], log: Path) -> str:
    """The viewer window's id; skips when GLFW or GL said why there is none (the viewer's
    thread dies with such a word, and play either ends or waits for it forever)."""
    end = time.monotonic() + WINDOW_WAIT_S
    search = ("xdotool", "search", "--onlyvisible", "--name", "^MuJoCo")
    while time.monotonic() < end and play.poll() is None:
        found = xrun(display, *search, check=False).split()  # exit 1: none yet
        if found:
            return found[0]
        time.sleep(0.2)
    err = log.read_text(errors="replace")
    if NO_WINDOW.search(err):
        pytest.skip(f"the viewer could not open a window here: {err.strip()[-300:]}")
    ended = f"play ended (exit {play.returncode})" if play.poll() is not None else "no window"
    pytest.fail(f"{ended} within {WINDOW_WAIT_S:.0f} s: {err[-2000:]}")


def viewport_columns(img: np.ndarray) -> tuple[int, int] | None:
    """The 3D view's columns: where the bottom row shows the blue floor, between the panels
    (None before the first frame is drawn)."""
    r, g, b = (img[-1, :, i].astype(int) for i in range(3))
    floor = np.flatnonzero((b - r > 30) & (g - r > 10))
    if len(floor) < img.shape[1] // 10:
        return None
    return int(floor[0]), int(floor[-1]) + 1


def overlay_text_lines(img: np.ndarray) -> list[np.ndarray]:
    """The overlay's text lines, top-left of the 3D view: each as its rows' pixels ``(h, w, 3)``,
    found by the labels' grey (one line a label: command, measured, phase, style, keys)."""
    view = viewport_columns(img)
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


def white_pixels(line: np.ndarray) -> int:
    """How many pixels of a text line are the values' white."""
    return int((line.min(axis=2) >= 230).sum())


def overlay_shown(display: str, window: str, timeout_s: float) -> np.ndarray | None:
    """The first screenshot whose overlay has its five lines with values in them."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        img = screenshot(display, window)
        lines = overlay_text_lines(img)
        if len(lines) == 5 and all(white_pixels(x) > 0 for x in lines[:2]):
            return img
        time.sleep(0.2)
    return None


def command_line_changed(display: str, window: str, before: int, timeout_s: float) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        lines = overlay_text_lines(screenshot(display, window))
        if lines and white_pixels(lines[0]) > 3 * before:
            return True
        time.sleep(0.2)
    return False


def finish(play: subprocess.Popen[str], out: Path, timeout_s: float) -> str:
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




def press_keys_and_watch(
    display: str,
    play: subprocess.Popen[str],
    log: Path,
    out: Path,
    keys: list[str],
    run_s: float,
    settle_s: float = 0.0,
) -> tuple[np.ndarray, np.ndarray, str]:
    """Type ``keys`` into the viewer ``play`` opened once its overlay shows, and wait until the
    overlay's command line no longer reads "stop"; then, ``settle_s`` later, take the picture
    and wait for ``play`` to write ``out`` and exit. Returns the pictures before the keys and
    after, and ``play``'s stdout; ``play`` is killed if it outlives that."""
    try:
        window = wait_for_window(display, play, log)
        before = overlay_shown(display, window, 20.0)
        assert before is not None, "the overlay never showed its five lines"
        stop_white = white_pixels(overlay_text_lines(before)[0])
        # no window manager here to give the window the focus; then type as a keyboard does
        # (XTEST, to the focused window), not by events sent to the window
        xrun(display, "xdotool", "windowfocus", "--sync", window)
        xrun(display, "xdotool", "key", "--delay", "100", *keys)
        assert command_line_changed(display, window, stop_white, 10.0), (
            "the overlay's command line still reads 'stop' 10 s after the keys"
        )
        time.sleep(settle_s)
        after = screenshot(display, window)
        stdout = finish(play, out, 60 + 4 * run_s)
    finally:
        if play.poll() is None:
            play.kill()
            play.wait()
    return before, after, stdout
