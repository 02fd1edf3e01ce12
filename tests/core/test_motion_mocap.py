"""The motion pipeline on the real shared mocap (Bandai-Namco human, MANN dog).

Every clip of both sets is parsed and labelled exactly once per test session (fixtures below);
the tests then check what a person would check by eye.
"""

from __future__ import annotations

import itertools
import re
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from robopfnn.errors import ConfigError
from robopfnn.motion.bvh import read_bvh
from robopfnn.motion.clip import Clip, mirror
from robopfnn.motion.contacts import detect_contacts, foot_groups, onsets
from robopfnn.motion.features import FeatureConfig, build_dataset
from robopfnn.motion.labelling import LabelConfig, label_bvh
from robopfnn.motion.phase_label import (
    biped_phase,
    boundary_agreement,
    circular_mean,
    cycle_boundaries,
    sine_phase,
)

N_BANDAI, N_DOG = 174, 39
# Dog cross-check: sine-fit cycle boundaries vs left-forepaw touchdowns on walk/trot stretches.
AGREE_TOLERANCE_FRAMES = 6  # 0.1 s at 60 fps
AGREE_MIN_FRACTION = 0.85  # measured: 0.93 (raw fit), 0.91 (labelled) of 498 touchdowns
AGREE_MAX_MEDIAN_FRAMES = 2  # measured: 1


def _label_all(files: list[Path], skeleton: str) -> dict[str, Clip]:
    cfg = LabelConfig(skeleton=skeleton)
    out = {}
    for f in files:
        bvh = read_bvh(f)
        assert bvh.n_frames > 0
        out[f.name] = label_bvh(bvh, cfg, source=f)
    return out


@pytest.fixture(scope="session")
def bandai(shared_mocap: Path) -> dict[str, Clip]:
    files = sorted((shared_mocap / "bandai1" / "data").glob("*.bvh"))
    assert len(files) == N_BANDAI
    return _label_all(files, "auto")


@pytest.fixture(scope="session")
def dog(shared_mocap: Path) -> dict[str, Clip]:
    files = sorted((shared_mocap / "dog").glob("*.bvh"))
    assert len(files) == N_DOG
    return _label_all(files, "auto")


def _bandai_key(name: str) -> tuple[str, str]:
    m = re.match(r"dataset-1_([a-z-]+)_([a-z-]+)_\d+\.bvh", name)
    assert m, name
    return m[1], m[2]


def _left_cycles_s(clip: Clip) -> np.ndarray:
    return np.diff(onsets(clip.contacts[:, 0])) / clip.fps


def test_all_clips_parse_and_label(bandai: dict[str, Clip], dog: dict[str, Clip]) -> None:
    assert len(bandai) == N_BANDAI and len(dog) == N_DOG
    assert sum(c.n_frames for c in bandai.values()) == 31914
    assert sum(c.n_frames for c in dog.values()) == 81604
    assert {c.skeleton for c in bandai.values()} == {"biped"}
    assert {c.skeleton for c in dog.values()} == {"quadruped"}
    for c in (*bandai.values(), *dog.values()):
        assert np.isfinite(c.positions).all() and np.isfinite(c.phase).all()
        assert (c.phase >= 0).all() and (c.phase < 2 * np.pi).all()
    labels = {
        (
            c.label_names["content"][c.labels["content"][0]],
            c.label_names["style"][c.labels["style"][0]],
        )
        for c in bandai.values()
    }
    assert labels == {_bandai_key(name) for name in bandai}


def test_feet_end_on_the_floor(bandai: dict[str, Clip], dog: dict[str, Clip]) -> None:
    # After the ground fit (10th percentile of the lowest still foot point) every clip's lowest
    # foot point reaches the floor, rests on it (5th percentile within 1 cm) and never sinks
    # more than the few centimetres of a mocap glitch (worst dog frame: -5 cm).
    for clip in (*bandai.values(), *dog.values()):
        groups = foot_groups(clip.joint_names, clip.parents, clip.skeleton)
        feet = sorted({j for g in groups for j in g.joints})
        per_frame = clip.positions[:, feet, 1].min(axis=1)
        assert -0.06 < per_frame.min() <= 0.005, (clip.source, per_frame.min())
        assert abs(np.percentile(per_frame, 5)) < 0.01, clip.source


def test_walk_step_cycles(bandai: dict[str, Clip]) -> None:
    """Left-to-left step cycles of the walk clips.

    At a normal walking pace (median root speed >= 0.8 m/s) the cycle lies in 0.7-1.4 s. The
    slow styles (sad, proud, not-confident: 0.4-0.7 m/s) really do walk slower, with cycles of
    1.4-1.9 s and cleanly alternating touchdowns, so for them only 0.7-2.0 s is asserted, and
    across all walk clips slower walking must mean longer cycles.
    """
    speeds, cycles_med = [], []
    for name, clip in bandai.items():
        content, _ = _bandai_key(name)
        if content != "walk":
            continue
        cycles = _left_cycles_s(clip)
        if cycles.size == 0:
            assert clip.duration_s < 1.5, name  # only the 1-s "normal" clips lack a cycle
            continue
        speed = float(np.median(clip.speed()))
        med = float(np.median(cycles))
        if speed >= 0.8:
            assert 0.7 <= med <= 1.4, (name, speed, cycles)
        else:
            assert 0.7 <= med <= 2.0, (name, speed, cycles)
        speeds.append(speed)
        cycles_med.append(med)
        # touchdowns alternate left/right, and the phase wraps exactly at left touchdowns
        lo, ro = onsets(clip.contacts[:, 0]), onsets(clip.contacts[:, 1])
        between = [np.count_nonzero((ro > a) & (ro < b)) for a, b in itertools.pairwise(lo)]
        assert np.mean(np.array(between) == 1) >= 0.9, name
        np.testing.assert_array_equal(cycle_boundaries(clip.phase), lo)
    assert len(speeds) >= 28
    assert np.corrcoef(speeds, cycles_med)[0, 1] < -0.5


def test_run_cycles_shorter_than_walk_of_the_same_style(bandai: dict[str, Clip]) -> None:
    walk: dict[str, list[float]] = {}
    run: dict[str, list[float]] = {}
    for name, clip in bandai.items():
        content, style = _bandai_key(name)
        target = walk if content == "walk" else run if content == "run" else None
        if target is not None:
            target.setdefault(style, []).extend(_left_cycles_s(clip).tolist())
    compared = 0
    for style in sorted(walk):
        if walk[style] and run.get(style):
            assert np.median(run[style]) < np.median(walk[style]), style
            compared += 1
    assert compared >= 12


def test_dog_sine_phase_agrees_with_contacts(dog: dict[str, Clip]) -> None:
    """On walk/trot stretches of at least 2 s, cycle boundaries fall on touchdowns of the left
    forepaw.

    Two checks: (1) the raw sine fit, which never sees a contact, after removing one constant
    lag per stretch (the lag from turning point to touchdown depends on the duty factor);
    (2) the labelled phase as stored, whose zero is the smoothed touchdown lag.
    """
    raw_d, labelled_d = [], []
    for clip in dog.values():
        groups = foot_groups(clip.joint_names, clip.parents, "quadruped")
        h = [clip.positions[:, list(g.joints), 1].min(axis=1) for g in groups[:2]]
        fitted = sine_phase(h[0] - h[1], clip.fps).phase
        gait = clip.labels["gait"]
        names = clip.label_names["gait"]
        moving = np.isin(gait, [names.index("walk"), names.index("trot")])
        edges = np.flatnonzero(np.diff(moving.astype(np.int8))) + 1
        starts, ends = np.r_[0, edges], np.r_[edges, len(moving)]
        touch = onsets(clip.contacts[:, 0])
        for s, e in zip(starts, ends, strict=True):
            if not moving[s] or e - s < 2 * clip.fps:
                continue
            t = touch[(touch >= s + 15) & (touch < e - 15)]
            if len(t) < 3:
                continue
            ph = fitted[s:e]
            shifted = np.mod(ph - circular_mean(ph[t - s]), 2 * np.pi)
            _, d = boundary_agreement(cycle_boundaries(shifted) + s, t, AGREE_TOLERANCE_FRAMES)
            raw_d.extend(d.tolist())
            _, d = boundary_agreement(cycle_boundaries(clip.phase), t, AGREE_TOLERANCE_FRAMES)
            labelled_d.extend(d.tolist())
    for dists in (raw_d, labelled_d):
        d = np.array(dists)
        assert d.size > 400
        assert np.median(d) <= AGREE_MAX_MEDIAN_FRAMES
        assert np.mean(d <= AGREE_TOLERANCE_FRAMES) >= AGREE_MIN_FRACTION


def test_dog_phase_never_runs_backwards(dog: dict[str, Clip]) -> None:
    for clip in dog.values():
        step = np.mod(np.diff(clip.phase), 2 * np.pi)
        assert np.all(step < np.pi), clip.source  # every step forward, less than half a cycle


def test_dog_gaits_are_found(dog: dict[str, Clip]) -> None:
    frames = np.zeros(4)
    for c in dog.values():
        frames += np.bincount(c.labels["gait"], minlength=4)
    assert (frames > 500).all()  # idle, walk, trot and run all present in the dog set


def test_mirrored_walk_swaps_contacts(bandai: dict[str, Clip]) -> None:
    clip = bandai["dataset-1_walk_happy_001.bvh"]
    m = mirror(clip)
    groups = foot_groups(m.joint_names, m.parents, "biped")
    # contacts detected from scratch on the mirrored motion = the original's, left <-> right
    again = detect_contacts(m.positions, m.rotations, m.joint_names, m.parents, groups, m.fps).feet
    assert np.mean(again == clip.contacts[:, ::-1]) > 0.99
    phase = biped_phase(again[:, 0], again[:, 1], m.fps)
    err = np.angle(np.exp(1j * (phase - m.phase)))
    assert np.median(np.abs(err)) < 1e-6


@pytest.fixture(scope="session")
def walk_dataset(bandai: dict[str, Clip]) -> Iterator[tuple[list[Clip], object]]:
    clips = [bandai[k] for k in sorted(bandai) if k.startswith("dataset-1_walk_")][:6]
    yield clips, build_dataset(clips, FeatureConfig(mirror=True))


def test_features_from_real_clips(walk_dataset: tuple[list[Clip], object]) -> None:
    from robopfnn.dataset import Dataset

    clips, ds = walk_dataset
    assert isinstance(ds, Dataset)
    j = clips[0].n_joints
    assert (
        ds.input_layout.slices()["joint_pos"].stop - ds.input_layout.slices()["joint_pos"].start
        == 3 * j
    )
    assert "phase_delta" in ds.output_layout
    rows = sum(c.n_frames - 30 - 25 - 1 for c in clips) * 2  # 30 fps: offsets -30..+25
    assert ds.n == rows
    # phase_delta is the increment of P within each clip: ~2 pi / cycle length at 30 fps
    dp = ds.Y[:, ds.output_layout.slice("phase_delta")][:, 0]
    assert 2 * np.pi / 1.4 / 30 < np.median(dp) < 2 * np.pi / 0.7 / 30
    # current trajectory sample sits at the root, facing forward
    tp = ds.X[:, ds.input_layout.slice("traj_pos")].reshape(ds.n, 12, 2)
    td = ds.X[:, ds.input_layout.slice("traj_dir")].reshape(ds.n, 12, 2)
    np.testing.assert_allclose(tp[:, 6], 0.0, atol=1e-5)
    np.testing.assert_allclose(td[:, 6], [[1.0, 0.0]] * ds.n, atol=1e-5)
    # walking forward: the last future sample is ahead, about 1 s x walking speed
    assert 0.5 < np.median(tp[:, -1, 0]) < 2.0
    # contacts output is 0/1; joints in root frame: feet under the root, head above
    c = ds.Y[:, ds.output_layout.slice("contacts")]
    assert set(np.unique(c)) <= {0.0, 1.0}
    jp = ds.X[:, ds.input_layout.slice("joint_pos")].reshape(ds.n, j, 3)
    head = clips[0].joint_names.index("Head")
    assert np.median(jp[:, head, 2]) > 1.3
    assert ds.meta["robot"] == "mocap-biped" and ds.meta["control_period_s"] == pytest.approx(
        1 / 30
    )


def test_unset_labels_zero_a_share_of_rows_and_the_rest_pose_stands(
    bandai: dict[str, Clip],
) -> None:
    names = [k for k in sorted(bandai) if k.startswith(("dataset-1_walk_", "dataset-1_bow_"))]
    clips = [bandai[k] for k in names[:3] + names[-2:]]
    ds = build_dataset(clips, FeatureConfig(label_kinds=("gait", "style"),
                                            unset_labels=(("style", 0.3),), seed=1))  # fmt: skip
    style = ds.X[:, ds.input_layout.slice("traj_style")]
    gait = ds.X[:, ds.input_layout.slice("traj_gait")]
    unset = style.sum(axis=1) == 0
    assert 0.25 < unset.mean() < 0.35 and ds.meta["character"]["label_unset"]["style"] == (
        pytest.approx(unset.mean(), abs=1e-4)
    )
    assert np.all(style[~unset].sum(axis=1) == 12) and np.all(gait.sum(axis=1) == 12)
    # the standing rows' mean pose: feet on the floor beside each other, under the root
    rest = np.array(ds.meta["character"]["rest_pose_m"])
    feet = [clips[0].joint_names.index(n) for n in ("Foot_L", "Foot_R")]
    assert np.all(np.abs(rest[feet, :2]) < 0.3) and np.all(rest[feet, 2] < 0.2)
    with pytest.raises(ConfigError, match="cannot unset label 'content'"):
        build_dataset(clips, FeatureConfig(label_kinds=("gait",),
                                           unset_labels=(("content", 0.5),)))  # fmt: skip
    with pytest.raises(ConfigError, match="must lie in"):
        FeatureConfig(unset_labels=(("style", 1.0),))


def _travel_cosine(clip: Clip) -> np.ndarray:
    v = np.gradient(clip.root_position, axis=0) * clip.fps
    s = np.linalg.norm(v, axis=1)
    moving = s > 0.5
    return np.sum(v[moving] * clip.root_forward[moving], axis=1) / s[moving]


def test_facing_follows_the_body_not_the_velocity(
    bandai: dict[str, Clip], dog: dict[str, Clip]
) -> None:
    # facing comes from the hip/shoulder pairs: walking forward it matches the travel
    # direction, walking backwards it is opposite to it
    for name, clip in bandai.items():
        content, _ = _bandai_key(name)
        cos = _travel_cosine(clip)
        if cos.size < 20:
            continue
        if content in ("walk", "run", "dash"):
            assert np.median(cos) > 0.9, name
        elif content == "walk-back":
            assert np.median(cos) < -0.9, name
    dog_cos = np.concatenate([_travel_cosine(c) for c in dog.values()])
    assert np.median(dog_cos) > 0.9


def test_dog_right_forepaw_lands_half_a_cycle_later(dog: dict[str, Clip]) -> None:
    # mirroring moves a quadruped's phase by pi (clip.mirror); that holds when the right
    # forepaw lands at phase ~pi of the left one, as in walk and trot
    at_right = []
    for clip in dog.values():
        names = clip.label_names["gait"]
        moving = np.isin(clip.labels["gait"], [names.index("walk"), names.index("trot")])
        touch = onsets(clip.contacts[:, 1])
        touch = touch[moving[touch]]
        at_right.extend(clip.phase[touch].tolist())  # phase 0 = left-forepaw touchdown
    assert len(at_right) > 400
    lag = np.mod(circular_mean(np.array(at_right)), 2 * np.pi)
    assert abs(lag - np.pi) < 0.4, lag


def test_unset_labels_flag_parses_and_refuses() -> None:
    from robopfnn.cli.motion import unset_shares

    assert unset_shares("style:0.3, gait:0") == (("style", 0.3), ("gait", 0.0))
    assert unset_shares(None) == ()
    for bad in ("style", "style:x", ":0.2", "style:1.5"):
        with pytest.raises(ConfigError, match="--unset-labels"):
            unset_shares(bad)
