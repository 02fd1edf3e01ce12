"""Radians <-> ticks from the servo map, MJCF checks and zero-offset calibration."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from hardware.calibration import Calibration, calibrate_zero_offsets, check_against_mjcf
from hardware.servo_map import ServoMap
from robopfnn.errors import ConfigError


def test_known_values(small_map: Callable[..., ServoMap]) -> None:
    cal = Calibration(small_map())  # directions +1, -1, +1, zero offsets 2048
    np.testing.assert_array_equal(cal.to_ticks(np.array([math.pi / 2, math.pi / 2, -0.1])),
                                  [3072, 1024, 2048 - 65])
    np.testing.assert_allclose(cal.to_rad([3072, 1024, 2048]), [math.pi / 2, math.pi / 2, 0.0])
    # 1 velocity unit = 0.229 rev/min = 0.229 * 2 pi / 60 rad/s; direction applies.
    np.testing.assert_allclose(cal.velocity_to_rad_s([100, 100, 0]),
                               [2.398082, -2.398082, 0.0], rtol=1e-6)
    current, load = cal.effort([100, 500, 300])
    np.testing.assert_allclose(current, [0.269, np.nan, 0.3])  # XM430 2.69 mA, XL330 1 mA
    np.testing.assert_allclose(load, [np.nan, -0.5, np.nan])  # XL430 0.1 % units, dir -1


def test_agrees_with_servo_entry(arm_map: ServoMap) -> None:
    cal = Calibration(arm_map)
    rng = np.random.default_rng(1)
    for _ in range(20):
        q = rng.uniform(arm_map.lower, arm_map.upper)
        np.testing.assert_array_equal(cal.to_ticks(q), [s.to_ticks(a) for s, a in
                                                        zip(arm_map.servos, q, strict=True)])
        np.testing.assert_allclose(cal.to_rad(cal.to_ticks(q)), q, atol=math.pi / 4096)


def test_mjcf_check(small_map: Callable[..., ServoMap]) -> None:
    m = small_map()
    ranges = {"j0": (-2.0, 2.0), "j1": (-1.5, 1.5), "j2": (-0.5, 0.5)}
    check_against_mjcf(m, ranges)
    with pytest.raises(ConfigError, match=r"joint 'j1' \(servo 2\).*exceed the MJCF range"):
        check_against_mjcf(m, {**ranges, "j1": (-1.0, 1.0)})
    with pytest.raises(ConfigError, match=r"joint 'j2' .* is not in the MJCF"):
        check_against_mjcf(m, {"j0": (-2, 2), "j1": (-2, 2)})


def test_arm_map_fits_its_mjcf(arm_map: ServoMap) -> None:
    from sim.robot import load_model

    model = load_model("arm", scene=False)
    check_against_mjcf(arm_map, {n: tuple(model.joint(n).range) for n in arm_map.joint_names})


def test_zero_offsets_from_pose(small_map: Callable[..., ServoMap]) -> None:
    m = small_map()
    pose = np.array([0.5, 0.5, 0.0])
    present = np.array([2500, 2500, 1900])
    new = calibrate_zero_offsets(m, present, pose)
    np.testing.assert_allclose(Calibration(new).to_rad(present), pose, atol=math.pi / 4096)
    assert [s.zero_offset for s in new.servos] == [2500 - 326, 2500 + 326, 1900]
    # A pose that pushes a joint limit past tick 4095 is the wrap-around mistake: refused.
    with pytest.raises(ConfigError, match=r"j0.*outside the servo's 0..4095"):
        calibrate_zero_offsets(m, np.array([4000, 2048, 2048]), np.zeros(3))
