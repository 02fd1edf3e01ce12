"""Clips, mirroring, trajectory, contacts, phase and styles on synthetic, analytic motion."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from robopfnn.errors import ConfigError, FileFormatError
from robopfnn.motion.bvh import euler_to_matrix
from robopfnn.motion.clip import (
    Clip,
    load_clip,
    mirror,
    mirror_pairs,
    mirror_permutation,
    resample,
    save_clip,
)
from robopfnn.motion.contacts import FootGroup, detect_contacts, fit_ground, onsets
from robopfnn.motion.phase_label import (
    biped_phase,
    cycle_boundaries,
    fit_sine_windows,
    reach_phase,
    sine_phase,
)
from robopfnn.motion.styles import bandai_labels, one_hot, speed_gait
from robopfnn.motion.trajectory import local_trajectory, root_motion, sample_offsets, to_local

TWO_PI = 2 * np.pi


def _clip(rng: np.random.Generator, n: int = 40) -> Clip:
    names = ("Hips", "UpperLeg_L", "Foot_L", "UpperLeg_R", "Foot_R", "Head")
    parents = np.array([-1, 0, 1, 0, 3, 0])
    pos = rng.normal(size=(n, len(names), 3))
    rot = euler_to_matrix(rng.uniform(-3, 3, size=(n, len(names), 3)), "ZXY")
    fwd = np.zeros((n, 3))
    ang = rng.uniform(-3, 3, n)
    fwd[:, 0], fwd[:, 2] = np.sin(ang), np.cos(ang)
    root = pos[:, 0].copy()
    root[:, 1] = 0
    contacts = rng.random((n, 2)) > 0.5
    return Clip(
        fps=30.0,
        joint_names=names,
        parents=parents,
        positions=pos,
        rotations=rot,
        root_position=root,
        root_forward=fwd,
        contacts=contacts,
        contact_names=("Foot_L", "Foot_R"),
        phase=rng.uniform(0, TWO_PI, n),
        labels={"gait": rng.integers(0, 3, n)},
        label_names={"gait": ("idle", "walk", "run")},
        skeleton="biped",
        source="synthetic.bvh",
        meta={"note": 1},
    )


def test_clip_file_round_trip(tmp_path: Path) -> None:
    clip = _clip(np.random.default_rng(0))
    path = save_clip(clip, tmp_path / "c.npz")
    back = load_clip(path)
    assert back.joint_names == clip.joint_names
    assert back.label_names == clip.label_names
    assert back.meta == clip.meta and back.source == clip.source
    np.testing.assert_allclose(back.positions, clip.positions, rtol=1e-6, atol=1e-6)
    np.testing.assert_array_equal(back.contacts, clip.contacts)
    np.testing.assert_array_equal(back.labels["gait"], clip.labels["gait"])
    np.testing.assert_array_equal(back.phase, clip.phase)
    with np.load(path, allow_pickle=False) as z:  # no object arrays anywhere
        assert all(z[k].dtype != object for k in z.files)


def test_clip_loader_refuses_bad_files(tmp_path: Path) -> None:
    bad = tmp_path / "bad.npz"
    np.savez(bad, x=np.zeros(3))
    with pytest.raises(FileFormatError, match="not a robopfnn clip"):
        load_clip(bad)
    (tmp_path / "junk.npz").write_text("nope")
    with pytest.raises(FileFormatError, match="unreadable"):
        load_clip(tmp_path / "junk.npz")


def test_mirroring_twice_is_identity() -> None:
    clip = _clip(np.random.default_rng(1))
    twice = mirror(mirror(clip))
    np.testing.assert_allclose(twice.positions, clip.positions, atol=1e-12)
    np.testing.assert_allclose(twice.rotations, clip.rotations, atol=1e-12)
    np.testing.assert_allclose(twice.root_forward, clip.root_forward, atol=1e-12)
    np.testing.assert_array_equal(twice.contacts, clip.contacts)
    np.testing.assert_allclose(np.exp(1j * twice.phase), np.exp(1j * clip.phase), atol=1e-12)
    assert twice.source == clip.source


def test_mirror_swaps_sides_and_keeps_rotations_proper() -> None:
    clip = _clip(np.random.default_rng(2))
    m = mirror(clip)
    i_l, i_r = clip.joint_names.index("Foot_L"), clip.joint_names.index("Foot_R")
    np.testing.assert_allclose(m.positions[:, i_l, 0], -clip.positions[:, i_r, 0])
    np.testing.assert_allclose(m.positions[:, i_l, 1:], clip.positions[:, i_r, 1:])
    np.testing.assert_array_equal(m.contacts, clip.contacts[:, ::-1])
    np.testing.assert_allclose(np.linalg.det(m.rotations), 1.0, atol=1e-12)
    # distances between joints are preserved by a reflection
    d0 = np.linalg.norm(clip.positions[:, 0] - clip.positions[:, i_r], axis=-1)
    d1 = np.linalg.norm(m.positions[:, 0] - m.positions[:, i_l], axis=-1)
    np.testing.assert_allclose(d0, d1)


@pytest.mark.parametrize(
    ("names", "expected"),
    [
        (["LeftArm", "RightArm", "Spine"], [("LeftArm", "RightArm")]),
        (["Hand_L", "Hand_R"], [("Hand_L", "Hand_R")]),
        (["hand_l", "hand_r"], [("hand_l", "hand_r")]),
        (["LHand", "RHand", "Lower"], [("LHand", "RHand")]),
        (["L_foot", "R_foot"], [("L_foot", "R_foot")]),
        (["l_foot", "r_foot"], [("l_foot", "r_foot")]),
        (["foot.L", "foot.R"], [("foot.L", "foot.R")]),
        (["thigh_left", "thigh_right"], [("thigh_left", "thigh_right")]),
        (["LowerLeg_L", "LowerLeg_R", "Tail"], [("LowerLeg_L", "LowerLeg_R")]),
        (["Lamp", "Ramp"], []),
    ],
)
def test_mirror_pairs_naming_schemes(names: list[str], expected: list[tuple[str, str]]) -> None:
    assert mirror_pairs(names) == expected


def test_mirror_pairs_override() -> None:
    names = ["a", "b", "c"]
    np.testing.assert_array_equal(mirror_permutation(names, [("a", "c")]), [2, 1, 0])
    with pytest.raises(ConfigError, match="unknown joint"):
        mirror_permutation(names, [("a", "z")])


def test_resample_reproduces_linear_motion() -> None:
    rng = np.random.default_rng(4)
    clip = _clip(rng, n=31)
    t = np.arange(31) / 30.0
    vel = rng.normal(size=(1, 6, 3))
    lin = clip.positions[:1] + vel * t[:, None, None]
    phase = np.mod(2.0 * t * TWO_PI, TWO_PI)
    clip = Clip(**{**clip.__dict__, "positions": lin, "phase": phase})
    r = resample(clip, 60.0)
    assert r.n_frames == 61 and r.fps == 60.0
    t2 = np.arange(61) / 60.0
    np.testing.assert_allclose(r.positions, clip.positions[:1] + vel * t2[:, None, None], atol=1e-9)
    np.testing.assert_allclose(np.exp(1j * r.phase), np.exp(1j * 2.0 * t2 * TWO_PI), atol=1e-9)
    np.testing.assert_allclose(np.linalg.det(r.rotations), 1.0, atol=1e-9)
    back = resample(r, 30.0)
    np.testing.assert_allclose(back.positions, clip.positions, atol=1e-9)


# ----------------------------------------------------------------------------- trajectory


def test_sample_offsets_match_original_pfnn() -> None:
    np.testing.assert_array_equal(sample_offsets(60.0), np.arange(-60, 60, 10))
    np.testing.assert_array_equal(sample_offsets(30.0), np.arange(-30, 30, 5))


def test_local_trajectory_of_a_circle_is_analytic() -> None:
    # walking counter-clockwise on a circle of radius 2 facing along the tangent: in the root
    # frame, a sample dtheta ahead sits at (r sin dtheta, r (1 - cos dtheta)) (forward, left).
    n, r = 200, 2.0
    theta = np.linspace(0, 4 * np.pi, n)
    pos = r * np.stack([np.cos(theta), np.sin(theta)], axis=1)
    dirs = np.stack([-np.sin(theta), np.cos(theta)], axis=1)
    offsets = np.array([-20, -10, 0, 10, 20])
    frames = np.arange(40, 160)
    tp, td = local_trajectory(pos, dirs, frames, offsets)
    dth = offsets * (theta[1] - theta[0])
    np.testing.assert_allclose(
        tp[:, :, 0], np.broadcast_to(r * np.sin(dth), tp.shape[:2]), atol=1e-12
    )
    np.testing.assert_allclose(
        tp[:, :, 1], np.broadcast_to(r * (1 - np.cos(dth)), tp.shape[:2]), atol=1e-12
    )
    np.testing.assert_allclose(td[:, :, 0], np.broadcast_to(np.cos(dth), td.shape[:2]), atol=1e-12)
    np.testing.assert_allclose(td[:, :, 1], np.broadcast_to(np.sin(dth), td.shape[:2]), atol=1e-12)
    rm = root_motion(pos, dirs, frames)
    np.testing.assert_allclose(rm[:, 2], theta[1] - theta[0], atol=1e-12)
    assert np.all(rm[:, 1] > 0)  # turning left drifts left
    np.testing.assert_allclose(to_local(np.array([[0.0, 1.0]]), np.array([[1.0, 0.0]])), [[0, 1]])


# ----------------------------------------------------------------------------- contacts


def _stepping_foot(n: int, fps: float, period_s: float, offset: float) -> np.ndarray:
    """Foot that swings forward in half of each cycle, 10 cm high, and is planted otherwise."""
    t = np.arange(n) / fps
    u = np.mod(t / period_s + offset, 1.0)
    swing = u < 0.5
    s = np.where(swing, u / 0.5, 0.0)
    height = np.where(swing, 0.1 * np.sin(np.pi * s), 0.0)
    step = 0.6
    x = step * (
        np.floor(t / period_s + offset) + np.where(swing, 0.5 - 0.5 * np.cos(np.pi * s), 1.0)
    )
    return np.stack([np.zeros(n), height + 0.02, x], axis=1)


def test_contacts_and_ground_fit_on_a_stepping_foot() -> None:
    fps, n = 60.0, 600
    foot = _stepping_foot(n, fps, 1.0, 0.0)
    hips = foot * [1, 0, 0] + [0.1, 0.9, 0.0] + np.linspace(0, 6, n)[:, None] * [0, 0, 1]
    # toe, ankle 8 cm above it, and hips with two children (the leg's top)
    up = np.array([0.0, 1.0, 0.0])
    pos = np.stack([foot, foot + 0.08 * up, hips, hips + 0.3 * up], axis=1)
    parents = np.array([1, 2, -1, 2])
    rot = np.tile(np.eye(3), (n, 4, 1, 1))
    floor = fit_ground(pos, [0, 1], fps)
    assert floor == pytest.approx(0.02, abs=1e-6)
    pos[..., 1] -= floor
    names = ("Toe", "Foot", "Hips", "Spine")
    found = detect_contacts(pos, rot, names, parents, [FootGroup("Foot", (1, 0))], fps)
    c = found.feet[:, 0]
    truth = np.mod(np.arange(n) / fps, 1.0) >= 0.5
    assert np.mean(c == truth) > 0.9
    np.testing.assert_allclose(np.diff(onsets(c)), 60, atol=2)


# ----------------------------------------------------------------------------- phase


def test_biped_phase_from_alternating_contacts() -> None:
    n = 300
    left = np.zeros(n, bool)
    right = np.zeros(n, bool)
    for f in range(20, n, 60):
        left[f : f + 35] = True
    for f in range(50, n, 60):
        right[f : f + 35] = True
    phase = biped_phase(left, right, 60.0)
    np.testing.assert_allclose(phase[onsets(left)], 0.0, atol=1e-9)
    np.testing.assert_allclose(phase[onsets(right)], np.pi, atol=1e-9)
    np.testing.assert_allclose(phase[35], np.pi / 2, atol=1e-9)  # halfway 20 -> 50
    np.testing.assert_array_equal(cycle_boundaries(phase), onsets(left)[onsets(left) > 0])
    unwrapped = np.unwrap(phase)
    assert np.all(np.diff(unwrapped) > 0)


def test_biped_phase_standing_runs_at_idle_rate() -> None:
    still = np.ones(120, bool)
    phase = biped_phase(still, still, 60.0)
    np.testing.assert_allclose(np.diff(np.unwrap(phase)), TWO_PI / 60.0, atol=1e-12)


def test_biped_phase_long_pause_gets_whole_cycles() -> None:
    n = 400
    left = np.zeros(n, bool)
    right = np.zeros(n, bool)
    left[10:30] = True
    right[40:60] = True
    left[340:360] = True  # 5 s pause
    phase = np.unwrap(biped_phase(left, right, 60.0))
    gain = phase[340] - phase[40]
    assert gain == pytest.approx(np.pi + TWO_PI * round(300 / 60 - 0.5), abs=1e-9)


def test_sine_fit_recovers_period_and_turning_points() -> None:
    fps, period = 60.0, 0.8
    x = np.arange(600)
    y = 0.05 * np.sin(TWO_PI * x / (period * fps) - 0.7) + 0.0003 * x + 0.2
    fit = fit_sine_windows(y, fps)
    core = slice(60, -60)
    np.testing.assert_allclose(TWO_PI / fit.rate[core] / fps, period, rtol=0.03)
    np.testing.assert_allclose(fit.amplitude[core], 0.05, rtol=0.05)
    assert fit.clear[core].all()
    sp = sine_phase(y, fps)
    peaks = np.flatnonzero(
        np.mod(TWO_PI * x / (period * fps) - 0.7 - np.pi / 2, TWO_PI) < TWO_PI / 48
    )
    b = cycle_boundaries(sp.phase)
    inner = peaks[(peaks > 60) & (peaks < 540)]
    dist = np.min(np.abs(inner[:, None] - b[None, :]), axis=1)
    assert dist.max() <= 2


def test_reach_phase_is_one_monotone_cycle() -> None:
    t = np.linspace(0, 1, 50)[:, None]
    s = 3 * t**2 - 2 * t**3
    start, goal = np.array([0.0, 0, 0]), np.array([0.3, 0.1, 0.2])
    path = start + s * (goal - start)
    ph = reach_phase(path, goal)
    assert ph[0] == 0 and np.all(np.diff(ph) >= 0) and ph[-1] < TWO_PI
    assert ph[-1] > TWO_PI * 0.999
    np.testing.assert_allclose(ph, TWO_PI * np.minimum(s[:, 0], 1 - 1e-9), atol=1e-9)


# ----------------------------------------------------------------------------- styles


def test_speed_gait_thresholds() -> None:
    fps = 30.0
    speed = np.concatenate([np.zeros(60), np.full(60, 1.0), np.full(60, 2.2), np.full(60, 4.0)])
    ids, names = speed_gait(speed, fps, "quadruped")
    assert names == ("idle", "walk", "trot", "run")
    for k in range(4):
        seg = ids[60 * k + 15 : 60 * k + 45]
        assert np.all(seg == k)
    ids_b, names_b = speed_gait(speed, fps, "biped")
    assert names_b == ("idle", "walk", "run") and ids_b[-10:].tolist() == [2] * 10
    np.testing.assert_array_equal(one_hot(np.array([0, 2]), 3), [[1, 0, 0], [0, 0, 1]])
    with pytest.raises(ConfigError):
        one_hot(np.array([3]), 3)


def test_bandai_labels_from_name_and_sidecar(tmp_path: Path) -> None:
    (tmp_path / "cfg").mkdir()
    (tmp_path / "data").mkdir()
    (tmp_path / "cfg" / "content_label.txt").write_text("dataset-1_walk\ndataset-1_run\n")
    (tmp_path / "cfg" / "style_label.txt").write_text("dataset-1_normal\ndataset-1_happy\n")
    clip = tmp_path / "data" / "dataset-1_run_happy_003.bvh"
    clip.with_suffix(".json").write_text(json.dumps({"content": 1, "style": 1}))
    lab = bandai_labels(clip)
    assert lab is not None
    assert (lab.content, lab.style) == ("run", "happy")
    assert lab.contents == ("walk", "run")
    clip.with_suffix(".json").write_text(json.dumps({"content": 0, "style": 1}))
    with pytest.raises(FileFormatError, match="file name says run/happy"):
        bandai_labels(clip)
    assert bandai_labels(tmp_path / "D1_001.bvh") is None
