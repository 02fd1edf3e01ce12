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


def test_bones_go_back_to_their_lengths_along_their_own_directions() -> None:
    from robopfnn.motion.foot_lock import keep_bone_lengths

    stretched = LEG.copy()
    stretched[1:] += np.array([0.0, 0.0, -0.05])  # the thigh 5 cm long, the rest carried
    stretched[3] += np.array([0.05, 0.0, 0.0])  # and the toe 5 cm long
    out = keep_bone_lengths(stretched, PARENTS, LENGTHS, np.array([1, 2, 3]))
    for j in (1, 2, 3):
        assert np.linalg.norm(out[j] - out[PARENTS[j]]) == pytest.approx(LENGTHS[j])
        d_in = stretched[j] - stretched[PARENTS[j]]
        d_out = out[j] - out[PARENTS[j]]
        assert np.cross(d_in, d_out) == pytest.approx(np.zeros(3), abs=1e-12)  # same direction
    assert out[0] == pytest.approx(stretched[0])
    # a joint whose bone is not kept moves with its parent
    out = keep_bone_lengths(stretched, PARENTS, LENGTHS, np.array([1]))
    assert out[2] - out[1] == pytest.approx(stretched[2] - stretched[1])
