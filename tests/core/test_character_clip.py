"""A character's run as a clip: rotations estimated from positions against known rotations,
the axes and labels of the clip."""

from __future__ import annotations

import numpy as np
import pytest

from robopfnn.command.command import Command
from robopfnn.command.sources import TimelineSource
from robopfnn.motion.character import Character
from robopfnn.motion.character_clip import joint_rotations, run_clip
from robopfnn.motion.character_run import run_character
from tests.core.character_models import constant_output, synthetic_model


def _random_rotations(rng: np.random.Generator, n: int) -> np.ndarray:
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], axis=1)  # fmt: skip


def test_a_rigidly_turned_body_gives_its_rotation_at_every_joint() -> None:
    rng = np.random.default_rng(4)
    parents = np.array([-1, 0, 1, 1, 0, 4])  # a root with two branches, one forked
    rest = rng.normal(size=(6, 3))
    rot = _random_rotations(rng, 8)
    rot[0] = np.eye(3)
    pos = np.einsum("tij,kj->tki", rot, rest) + rng.normal(size=(8, 1, 3))
    got = joint_rotations(pos, parents, np.arange(6))
    for k in (0, 1, 4):  # two or more neighbours: the whole rotation
        assert got[:, k] == pytest.approx(rot, abs=1e-9)
    for k in (2, 3, 5):  # a leaf: its bone's direction turns as the body does
        bone = rest[parents[k]] - rest[k]
        assert np.einsum("tij,j->ti", got[:, k], bone) == pytest.approx(
            np.einsum("tij,j->ti", rot, bone), abs=1e-9
        )
    assert np.linalg.det(got) == pytest.approx(np.ones((8, 6)))


def test_joints_outside_the_body_keep_the_identity() -> None:
    pos = np.random.default_rng(0).normal(size=(3, 4, 3))
    got = joint_rotations(pos, np.array([-1, 0, 1, 2]), np.array([1, 2, 3]))
    assert got[:, 0] == pytest.approx(np.tile(np.eye(3), (3, 1, 1)))


def test_the_run_becomes_a_y_up_clip_of_its_skeleton() -> None:
    ch = Character(synthetic_model(constant_output((0.02, 0.0, 0.01), contact=1.0)))
    run = run_character(ch, TimelineSource([(0.0, Command(0.6, 0.0, 0.3))], 2.0), 2.0)
    clip = run_clip(run, ch.spec)
    assert clip.n_frames == len(run.t) and clip.joint_names == ch.spec.joint_names
    # world z up -> clip Y up, world y -> clip -Z
    assert clip.positions[..., 1] == pytest.approx(run.joints[..., 2])
    assert clip.positions[..., 2] == pytest.approx(-run.joints[..., 1])
    assert np.all(clip.root_position[:, 1] == 0.0)
    yaw = run.root[-1, 2]
    assert clip.root_forward[-1] == pytest.approx([np.cos(yaw), 0.0, -np.sin(yaw)])
    assert clip.contacts.all() and clip.contact_names == ("Foot",)
    assert clip.meta["bones"] == [[int(ch.spec.parents[j]), int(j)] for j in ch.spec.bones]
