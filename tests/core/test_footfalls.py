"""A quadruped's gait from its footfalls, on synthetic contact schedules with known lags, and
on the shared dog mocap."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from robopfnn.errors import ConfigError
from robopfnn.motion.footfalls import (
    FOOTFALL_GAITS,
    FootfallConfig,
    classify_lags,
    footfall_gait,
    strides,
)

FPS = 60.0
PERIOD = 36  # frames a stride


def schedule(lags: tuple[float, float, float], duty: float, n: int = 400) -> np.ndarray:
    """Contacts ``(n, 4)`` of paws (LF, RF, LH, RH) landing at ``(0, *lags)`` of each stride
    and staying down ``duty`` of it."""
    t = np.arange(n)
    out = np.zeros((n, 4), bool)
    for k, lag in enumerate((0.0, *lags)):
        out[:, k] = ((t / PERIOD - lag) % 1.0) < duty
    return out


@pytest.mark.parametrize(
    ("gait", "lags", "duty"),
    [
        ("trot", (0.5, 0.5, 0.0), 0.45),
        ("pace", (0.5, 0.0, 0.5), 0.5),
        ("walk", (0.5, 0.75, 0.25), 0.65),  # lateral sequence
        ("walk", (0.5, 0.25, 0.75), 0.65),  # diagonal sequence
        ("trot", (0.47, 0.55, 0.04), 0.45),  # a little off the template
        ("canter", (0.2, 0.6, 0.75), 0.35),  # forepaws not half a stride apart
    ],
)
def test_each_footfall_pattern_gets_its_gait(
    gait: str, lags: tuple[float, float, float], duty: float
) -> None:
    contacts = schedule(lags, duty)
    found = strides(contacts, FPS)
    assert len(found) >= 9 and {s.gait for s in found} == {gait}
    assert all(s.stop - s.start == PERIOD for s in found)
    ids, names, _ = footfall_gait(contacts, np.full(len(contacts), 1.0), np.full(400, 0.45), FPS)
    inside = slice(found[0].start, found[-1].stop)
    assert set(np.asarray(names)[ids[inside]]) == {gait}


def test_the_template_distance_is_the_largest_lag_error() -> None:
    cfg = FootfallConfig()
    assert classify_lags((0.5, 0.5, 0.0), cfg) == ("trot", pytest.approx(0.0))
    assert classify_lags((0.5, 0.4, 0.95), cfg) == ("trot", pytest.approx(0.1))
    # half way between walk (0.75) and pace (0.0) on the left hind: 0.125 from both
    gait, dist = classify_lags((0.5, 0.875, 0.375), cfg)
    assert gait in ("walk", "pace") and dist == pytest.approx(0.125)


def test_a_still_body_is_idle_and_a_low_one_sits() -> None:
    n = 300
    contacts = np.ones((n, 4), bool)
    hips = np.where(np.arange(n) < 150, 0.47, 0.25)  # stands, then sits down
    ids, names, found = footfall_gait(contacts, np.zeros(n), hips, FPS)
    assert not found
    assert names[ids[50]] == "idle" and names[ids[250]] == "sit"
    assert names == FOOTFALL_GAITS


def test_moving_frames_without_a_stride_take_the_nearest_gait() -> None:
    contacts = schedule((0.5, 0.5, 0.0), 0.45)
    contacts[300:] = True  # the paws stop stepping but the body still moves
    ids, names, _ = footfall_gait(contacts, np.full(400, 1.0), np.full(400, 0.45), FPS)
    assert names[ids[310]] == "trot"  # within fill_s of the last stride
    assert names[ids[399]] == "walk"  # further: the default


def test_short_runs_merge_and_bad_input_is_refused() -> None:
    contacts = schedule((0.5, 0.5, 0.0), 0.45)
    ids, _, _ = footfall_gait(contacts, np.full(400, 1.0), np.full(400, 0.45), FPS)
    change = np.flatnonzero(np.diff(ids)) + 1
    runs = np.diff(np.r_[0, change, len(ids)])
    assert runs.min() >= round(FootfallConfig().min_run_s * FPS) or len(runs) == 1
    with pytest.raises(ConfigError, match=r"contacts \(F, 4\)"):
        strides(np.ones((10, 2), bool), FPS)
    with pytest.raises(ConfigError, match="one row a frame"):
        footfall_gait(contacts, np.ones(3), np.ones(400), FPS)
    with pytest.raises(ConfigError, match="asymmetry"):
        FootfallConfig(asymmetry=0.6)


def test_the_dog_mocap_gets_every_gait_and_they_order_by_speed(shared_mocap: Path) -> None:
    from robopfnn.motion.labelling import label_file
    from robopfnn.motion.mocap_figures import label_speeds

    names = ("D1_007_KAN01_001", "D1_010_KAN01_003", "D1_013_KAN01_001", "D1_053_KAN01_001")
    clips = [label_file(shared_mocap / "dog" / f"{n}.bvh") for n in names]
    assert all(c.label_names["footfall"] == FOOTFALL_GAITS for c in clips)
    seen = {FOOTFALL_GAITS[i] for c in clips for i in np.unique(c.labels["footfall"])}
    assert {"idle", "sit", "walk", "pace", "canter"} <= seen
    speeds = label_speeds(clips, ["footfall"])["footfall"]
    assert speeds["idle"] < speeds["walk"] < speeds["canter"]
    assert speeds["sit"] < 0.25
