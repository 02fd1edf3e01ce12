"""Slowing a clip before each fall in physics until the robot stands through it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from robopfnn.cli.replay import joint_speeds
from sim.replay.maps import load_map, replay_model, shipped_map_path
from sim.replay.pipeline import retarget_clip
from sim.replay.playback import time_to_fall
from sim.replay.slowing import slowed_before, slowed_until_standing


def test_the_intervals_before_a_fall_are_stretched_and_no_others() -> None:
    t = np.arange(0.0, 3.0, 0.1)
    out = slowed_before(t, 2.0, 0.5, 1.5)
    dt, new = np.diff(t), np.diff(out)
    inside = (t[1:] >= 1.5 - 1e-9) & (t[:-1] <= 2.0 + 1e-9)
    np.testing.assert_allclose(new[inside], 1.5 * dt[inside])
    np.testing.assert_allclose(new[~inside], dt[~inside])
    assert out[0] == t[0] and inside.sum() == 7  # ending at 1.5..2.0 s, and 2.0-2.1 s


def test_a_bow_that_tips_the_biped_is_slowed_until_it_stands(shared_mocap: Path) -> None:
    """Bandai's not-confident bow, balanced in the retargeting, still tips the free-standing
    biped (its momentum); slowed before the fall, it stands through the clip."""
    from robopfnn.motion.labelling import label_file

    rmap = load_map(shipped_map_path("biped", "bandai"))
    clip = label_file(shared_mocap / "bandai1" / "data" / "dataset-1_bow_not-confident_001.bvh")
    rc = retarget_clip(clip, "biped", replay_model("biped", rmap), rmap, joint_speeds("biped"))
    fall = time_to_fall(rc)
    assert fall is not None
    slowed, what = slowed_until_standing(rc)
    assert what.stood and what.tries >= 1 and what.falls_s[0] == pytest.approx(fall)
    assert time_to_fall(slowed) is None
    assert slowed.t_s[-1] > rc.t_s[-1] and what.stretch == pytest.approx(
        slowed.t_s[-1] / rc.t_s[-1])  # fmt: skip
    # nothing after the last fall's window changed its pace
    np.testing.assert_allclose(np.diff(slowed.t_s)[-5:], np.diff(rc.t_s)[-5:])
