"""Per-point foot contacts: a synthetic foot that rolls heel to toe, hysteresis, a standing
body, and stance / double support / the heel-strike phase on the real Bandai walks."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from robopfnn.motion.clip import Clip
from robopfnn.motion.contacts import (
    FootContacts,
    FootGroup,
    Thresholds,
    detect_contacts,
    foot_groups,
    hysteresis,
    onsets,
    point_contacts,
)
from robopfnn.motion.foot_points import still_speed
from robopfnn.motion.labelling import label_file
from robopfnn.motion.phase_label import cycle_boundaries

FPS = 60.0
PERIOD_S = 1.0
STRIDE_M = 1.2
TOE_LOCAL = np.array([0.0, -0.05, 0.10])  # ball of the foot in the ankle's frame [m]
HEEL_LOCAL = np.array([0.0, -0.05, -0.04])  # 0.4 of the 0.10 m ankle-to-ball behind the ankle
# one cycle [s]: heel strike 0, foot flat 0.1, heel off 0.4, toe off 0.6, swing to 1.0
STRIKE_PITCH, OFF_PITCH = np.radians(20.0), np.radians(-30.0)


def _pitch(theta: float) -> np.ndarray:
    """Foot rotation, toe up by ``theta`` [rad] about the lateral x axis (z forward, y up)."""
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, s], [0.0, -s, c]])


def _foot_pose(t: float) -> tuple[np.ndarray, np.ndarray]:
    """Ankle position (3,) and rotation (3, 3) at time ``t`` [s] of the rolling foot."""
    n, u = divmod(t / PERIOD_S, 1.0)
    heel_floor = np.array([0.0, 0.0, n * STRIDE_M])
    toe_floor = heel_floor + np.array([0.0, 0.0, (TOE_LOCAL - HEEL_LOCAL)[2]])
    if u < 0.1:  # rolling onto the floor about the heel
        rot = _pitch(STRIKE_PITCH * (1 - u / 0.1))
        return heel_floor - rot @ HEEL_LOCAL, rot
    if u < 0.4:  # flat
        return heel_floor - HEEL_LOCAL, np.eye(3)
    if u < 0.6:  # heel rising about the ball
        rot = _pitch(OFF_PITCH * (u - 0.4) / 0.2)
        return toe_floor - rot @ TOE_LOCAL, rot
    s = (u - 0.6) / 0.4  # swing: from the toe-off pose to the next heel strike
    a0 = toe_floor - _pitch(OFF_PITCH) @ TOE_LOCAL
    a1 = heel_floor + np.array([0.0, 0.0, STRIDE_M]) - _pitch(STRIKE_PITCH) @ HEEL_LOCAL
    rot = _pitch(OFF_PITCH + (STRIKE_PITCH - OFF_PITCH) * s)
    return a0 + (a1 - a0) * s + [0.0, 0.12 * np.sin(np.pi * s), 0.0], rot


def _rolling_body(n: int) -> tuple[np.ndarray, np.ndarray, tuple[str, ...], np.ndarray]:
    """Joints Hips, Spine, Foot, Toes ``(F, 4, 3)``, their rotations, names and parents: the
    hips 0.85 m above the ankle's flat height, moving at the mean walking speed."""
    pos = np.zeros((n, 4, 3))
    rot = np.tile(np.eye(3), (n, 4, 1, 1))
    for f in range(n):
        ankle, r = _foot_pose(f / FPS)
        pos[f, 2], rot[f, 2:] = ankle, r
        pos[f, 3] = ankle + r @ TOE_LOCAL
        pos[f, 0] = [0.1, 0.9, STRIDE_M * f / FPS / PERIOD_S]
        pos[f, 1] = pos[f, 0] + [0.0, 0.3, 0.0]
    return pos, rot, ("Hips", "Spine", "Foot", "Toes"), np.array([-1, 0, 0, 2])


def _intervals(u: np.ndarray, start: float, end: float) -> np.ndarray:
    return (u >= start) & (u < end)


def test_rolling_foot_contacts_per_point() -> None:
    """Heel down from heel strike, ball from foot flat to toe off, the foot from heel strike
    to toe off: each edge within a frame of the truth (the heel lifts off once it has risen
    past the release height, later than it starts to rise), and the heel's offset is the one
    the foot was built with."""
    n = int(4 * PERIOD_S * FPS)
    pos, rot, names, parents = _rolling_body(n)
    found = detect_contacts(pos, rot, names, parents, [FootGroup("Foot", (2, 3))], FPS)
    fp = found.points[0]
    np.testing.assert_allclose(fp.heel_offset, HEEL_LOCAL, atol=1e-3)
    assert fp.point_names == ("Foot_heel", "Toes")
    u = np.mod(np.arange(n) / FPS, PERIOD_S) / PERIOD_S
    frame = 1.0 / (PERIOD_S * FPS)
    heel, toe, foot = found.heel(0), found.point_contacts[0][:, 1], found.feet[:, 0]
    assert heel[_intervals(u, frame, 0.4)].all() and not heel[_intervals(u, 0.6, 1.0)].any()
    lift = np.mod(np.flatnonzero(np.diff(heel.astype(int)) == -1) + 1, FPS) / FPS
    assert np.all((lift > 0.4) & (lift < 0.6)), lift
    for got, (start, end) in ((toe, (0.1, 0.6)), (foot, (0.0, 0.6))):
        inner = _intervals(u, start + frame, end - frame)
        outer = _intervals(u, start - frame, end + frame) | (start - frame < 0) & (u >= 1 - frame)
        assert got[inner].all() and not got[~outer].any()
    # the foot's touchdowns are its heel strikes
    np.testing.assert_array_equal(onsets(foot), np.arange(1, 4) * int(FPS))
    np.testing.assert_array_equal(onsets(heel), onsets(foot))
    assert foot.mean() == pytest.approx(0.6, abs=0.03)


def test_hysteresis_holds_contact_between_the_thresholds() -> None:
    th = Thresholds(height_on_m=0.02, speed_on_m_s=0.3, height_off_m=0.03, speed_off_m_s=0.45)
    h = np.array([0.05, 0.025, 0.015, 0.025, 0.028, 0.025, 0.035, 0.025, 0.015, 0.0])[:, None]
    v = np.full_like(h, 0.1)
    v[8] = 0.5  # low but too fast: no touchdown there
    got = point_contacts(h, v, th)[:, 0]
    # touches down at 2 (below 2 cm), holds through 2.5-2.8 cm, leaves at 3.5 cm, and above
    # 2 cm never touches down again until low and slow
    np.testing.assert_array_equal(got, [0, 0, 1, 1, 1, 1, 0, 0, 0, 1])
    # and without hysteresis (release 1) the same signal chatters
    th1 = Thresholds(0.02, 0.3, 0.02, 0.3)
    np.testing.assert_array_equal(point_contacts(h, v, th1)[:, 0], [0, 0, 1, 0, 0, 0, 0, 0, 0, 1])
    enter = np.array([[0, 1, 0, 0, 0, 1]], bool).T
    keep = np.array([[1, 1, 1, 0, 1, 1]], bool).T
    np.testing.assert_array_equal(hysteresis(enter, keep)[:, 0], [0, 1, 1, 0, 0, 1])


def test_standing_body_is_all_stance() -> None:
    """A still body with millimetre marker noise is in stance on every frame."""
    n = 300
    rng = np.random.default_rng(0)
    pos, rot, names, parents = _rolling_body(1)
    ankle = _foot_pose(0.2)[0]  # flat
    pos = np.repeat(pos, n, axis=0)
    rot = np.repeat(rot, n, axis=0)
    pos[:, 2], pos[:, 3] = ankle, ankle + TOE_LOCAL
    pos[:, :2] = [[0.1, 0.9, 0.0], [0.1, 1.2, 0.0]]
    pos += rng.normal(0.0, 0.001, pos.shape)
    found = detect_contacts(pos, rot, names, parents, [FootGroup("Foot", (2, 3))], FPS)
    assert found.feet.all()
    assert found.point_contacts[0].all()


# ------------------------------------------------------------------ real walks

STANCE_BAND = (0.57, 0.68)  # measured: bandai1 walk* 0.643, bandai2 walk* 0.604
DOUBLE_BAND = (0.15, 0.32)  # measured: bandai1 walk* 0.285, bandai2 walk* 0.208


def _walk_clips(folder: Path, pattern: str) -> dict[str, Clip]:
    files = sorted(folder.glob(pattern))
    assert files, folder
    return {f.name: label_file(f) for f in files}


@pytest.fixture(scope="module")
def walks(shared_mocap: Path) -> dict[str, dict[str, Clip]]:
    return {
        "bandai1": _walk_clips(shared_mocap / "bandai1" / "data", "dataset-1_walk*.bvh"),
        "bandai2": _walk_clips(shared_mocap / "bandai2" / "data", "dataset-2_walk*.bvh"),
    }


def _found(clip: Clip) -> FootContacts:
    groups = foot_groups(clip.joint_names, clip.parents, clip.skeleton)
    return detect_contacts(clip.positions, clip.rotations, clip.joint_names, clip.parents,
                           groups, clip.fps)  # fmt: skip


def test_walk_stance_and_double_support(walks: dict[str, dict[str, Clip]]) -> None:
    """Over all walks of each set a foot is down 57-68 % of the time and both 15-32 % (human
    walking: about 60 % and 20 %, more in the slow styles), against 53-58 % and 7-17 % when
    the ankle and toe joints alone were labelled."""
    for name, clips in walks.items():
        c = np.concatenate([clip.contacts for clip in clips.values()])
        assert STANCE_BAND[0] <= c.mean() <= STANCE_BAND[1], (name, c.mean())
        double = c.all(axis=1).mean()
        assert DOUBLE_BAND[0] <= double <= DOUBLE_BAND[1], (name, double)


def test_phase_zero_at_left_heel_strike(walks: dict[str, dict[str, Clip]]) -> None:
    """In the forward walks the phase wraps at the left foot's touchdowns, and those are heel
    strikes: the left heel point is down at (nearly) every one, the toe not yet."""
    heel_down, toe_down, ankle_fast, n = 0, 0, 0, 0
    for clips in walks.values():
        for name, clip in clips.items():
            if not re.search(r"_walk_", name):
                continue
            found = _found(clip)
            np.testing.assert_array_equal(found.feet, clip.contacts)
            left = onsets(clip.contacts[:, 0])
            wraps = cycle_boundaries(clip.phase)
            np.testing.assert_array_equal(wraps[(wraps >= left[0]) & (wraps <= left[-1])], left)
            heel_down += int(found.heel(0)[left].sum())
            toe_down += int(found.point_contacts[0][left, 1:].any(axis=1).sum())
            ankle = clip.positions[:, [found.points[0].ankle]]
            fast = still_speed(ankle, clip.fps)[left, 0] > found.thresholds.speed_on_m_s
            ankle_fast += int(fast.sum())
            n += left.size
    assert n > 200
    # measured over 475 touchdowns: heel 99.8 %, toe 16 %, ankle too fast 84 %
    assert heel_down / n >= 0.95, (heel_down, n)
    assert toe_down / n <= 0.3, (toe_down, n)
    # and why a heel point: at heel strike the ankle itself is still too fast to touch down
    assert ankle_fast / n >= 0.7, (ankle_fast, n)
