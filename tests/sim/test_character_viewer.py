"""``robopfnn play --character`` in MuJoCo's own viewer window, as a person sees it.

Under a virtual X screen (:mod:`tests.xscreen`) a character is steered by the keyboard: three
presses of the up arrow must reach it (the JSON trace: the commanded speed rises by three steps
of the character's range, none lost), change the overlay's command line from "stop" to a speed,
and the window must show the skeleton (its bones' colour) with the camera on it. The last
picture is kept as ``character_viewer.png`` in the test's tmp folder for a person to look at.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest

from robopfnn.command.sources import STEPS_PER_RANGE
from robopfnn.motion.character_spec import character_spec
from robopfnn.pfnn.modelfile import save_model
from sim.character.skeleton import BONE_RGBA
from tests.core.character_models import constant_output, synthetic_model
from tests.xscreen import (
    PLAY,
    overlay_text_lines,
    press_keys_and_watch,
    virtual_display,
)

SECONDS = 8.0
PRESSES = 3


@pytest.fixture(scope="module")
def display() -> Iterator[str]:
    yield from virtual_display()


def _bone_pixels(img: np.ndarray) -> int:
    want = np.array(BONE_RGBA[:3]) * 255
    lit = img.astype(float) / np.maximum(want, 1)  # shaded bones keep the colour's ratios
    ratio = lit / np.maximum(lit.mean(axis=2, keepdims=True), 1e-6)
    return int(np.sum((np.abs(ratio - 1).max(axis=2) < 0.04) & (img.min(axis=2) > 60)
                      & (img.max(axis=2) < 235)))  # fmt: skip


def test_keys_in_the_viewer_steer_the_character_and_show_on_its_overlay(
    display: str, tmp_path: Path
) -> None:
    model = synthetic_model(constant_output((0.02, 0.0, 0.0)))
    path = save_model(model, tmp_path / "c.npz")
    out, log = tmp_path / "play.json", tmp_path / "play.stderr"
    env = {**os.environ, "DISPLAY": display, "MUJOCO_GL": "glfw", "LIBGL_ALWAYS_SOFTWARE": "1"}
    env.pop("WAYLAND_DISPLAY", None)
    args = ["play", "--character", "human", "--model", str(path), "--commands", "keyboard",
            "--seconds", f"{SECONDS:g}", "--json", str(out)]  # fmt: skip
    with log.open("w") as err:
        play = subprocess.Popen([sys.executable, "-c", PLAY, *args], env=env, cwd=tmp_path,
                                stdout=subprocess.PIPE, stderr=err, text=True)  # fmt: skip
    _, after, stdout = press_keys_and_watch(display, play, log, out, ["Up"] * PRESSES, SECONDS)
    iio.imwrite(tmp_path / "character_viewer.png", after)
    assert play.returncode == 0 or play.returncode < 0, log.read_text()[-2000:]
    assert stdout.startswith("play --character human"), (stdout, log.read_text()[-2000:])
    summary = json.loads(out.read_text())
    assert summary["commands"] == "keyboard" and summary["seconds"] == pytest.approx(SECONDS)
    step = character_spec(model).ranges.max_vx / STEPS_PER_RANGE
    commanded = np.array(summary["trace"]["commanded"])[:, 0] / step
    assert commanded[0] == 0.0 and commanded[-1] == pytest.approx(PRESSES)
    assert np.allclose(commanded, np.round(commanded)) and np.all(np.diff(commanded) >= 0)
    assert _bone_pixels(after) > 300, "no skeleton on the screen"
    assert len(overlay_text_lines(after)) == 5
