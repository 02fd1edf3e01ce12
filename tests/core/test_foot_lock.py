"""The character's foot IK: two-bone IK by hand, a stance foot held, a released one fading back."""

from __future__ import annotations

import numpy as np
import pytest

from robopfnn.errors import ConfigError
from robopfnn.motion.foot_lock import FootLock, FootLockConfig, two_bone_ik

# a leg: hip (0), knee (1), foot (2), toe (3) under the foot
PARENTS = np.array([-1, 0, 1, 2])
LENGTHS = np.array([0.0, 0.4, 0.4, 0.1])
KNEE_X = float(np.sqrt(0.4**2 - 0.35**2))
LEG = np.array([[0.0, 0.0, 0.85], [KNEE_X, 0.0, 0.5], [0.0, 0.0, 0.15], [0.1, 0.0, 0.15]])


def test_two_bone_ik_keeps_the_bones_and_bends_the_knee_the_given_way() -> None:
    hip, knee = np.array([0.0, 0.0, 0.9]), np.array([0.1, 0.0, 0.5])
    target = np.array([0.2, 0.1, 0.2])
    k, f = two_bone_ik(hip, knee, target, 0.4, 0.45)
    assert f == pytest.approx(target)
    assert np.linalg.norm(k - hip) == pytest.approx(0.4)
    assert np.linalg.norm(f - k) == pytest.approx(0.45)
    # the knee on the predicted knee's side of the hip-foot line
    axis = (target - hip) / np.linalg.norm(target - hip)
    side = lambda p: (p - hip) - np.dot(p - hip, axis) * axis  # noqa: E731
    assert np.dot(side(k), side(knee)) > 0
    # out of reach: straight towards the target, the bones kept
    k, f = two_bone_ik(hip, knee, np.array([0.0, 0.0, -1.0]), 0.4, 0.45)
    assert f == pytest.approx([0.0, 0.0, 0.05]) and k == pytest.approx([0.0, 0.0, 0.5])


def test_a_stance_foot_stays_where_it_landed_and_a_lifted_one_fades_back() -> None:
    lock = FootLock(PARENTS, np.array([2]), LENGTHS, fps=30.0, cfg=FootLockConfig(release_s=0.1))
    shown = lock(LEG, np.array([0.9]))  # lands: held where it is
    assert shown == pytest.approx(LEG)
    moved = LEG + np.array([0.03, 0.0, 0.0])  # the network lets the whole leg drift 3 cm
    for _ in range(4):
        shown = lock(moved, np.array([0.8]))
    assert shown[2] == pytest.approx(LEG[2])  # the foot stays
    assert shown[3] == pytest.approx(LEG[3])  # the toe with it
    assert shown[0] == pytest.approx(moved[0])  # the hip goes where the network put it
    assert np.linalg.norm(shown[1] - shown[0]) == pytest.approx(0.4)
    assert np.linalg.norm(shown[2] - shown[1]) == pytest.approx(0.4)
    seen = [lock(moved, np.array([0.1]))[2, 0] for _ in range(4)]  # lifts: three frames back
    assert seen == pytest.approx([0.01, 0.02, 0.03, 0.03])


def test_settings_are_checked() -> None:
    with pytest.raises(ConfigError, match="off <= on"):
        FootLockConfig(on=0.3, off=0.5)
    with pytest.raises(ConfigError, match="release_s"):
        FootLockConfig(release_s=-1.0)
