"""The numpy PFNN arm controller: input vector, goal trajectory, phase, closed loop."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from robopfnn.controller import (
    TWO_PI,
    ArmControllerConfig,
    ArmFeatureConfig,
    ArmInputBuilder,
    ArmObservation,
    ArmPFNNController,
    arc_direction,
    arm_input_layout,
    arm_output_layout,
    feature_config_for,
    future_trajectory,
)
from robopfnn.errors import ConfigError, ModelMismatchError


def _obs(q: np.ndarray, ee: np.ndarray, goal: np.ndarray, n_links: int = 3) -> ArmObservation:
    return ArmObservation(
        q=q,
        dq=np.zeros_like(q),
        ee_pos=ee,
        goal_offset=goal - ee,
        obst_dist=np.full(n_links, 0.1),
        obst_dir=np.tile([1.0, 0.0, 0.0], (n_links, 1)),
    )


def test_layout_sizes() -> None:
    cfg = ArmFeatureConfig(n_samples=6)
    lay = arm_input_layout(7, 9, cfg)
    assert lay.size == 7 + 7 + 7 + 3 + 3 + 18 + 18 + 9 + 27
    assert arm_output_layout(7).size == 8
    assert arm_output_layout(7).names == ("dq_target", "phase_delta")


def test_link_points_add_a_group_that_the_builder_fills_and_the_layout_names() -> None:
    cfg = ArmFeatureConfig(guide="straight", link_points=True)
    lay = arm_input_layout(2, 3, cfg)
    assert lay.names[-1] == "obst_point" and lay.size == arm_input_layout(2, 3).size + 9
    assert feature_config_for(lay) == cfg
    assert feature_config_for(arm_input_layout(2, 3)).link_points is False
    b = ArmInputBuilder(2, 3, 0.04, cfg)
    obs = _obs(np.zeros(2), np.array([0.1, 0.0, 0.0]), np.array([0.3, 0.0, 0.3]))
    with pytest.raises(ConfigError, match="obst_point"):
        b.build(obs)
    pts = np.arange(9.0).reshape(3, 3)
    with_pts = dataclasses.replace(obs, obst_point=pts)
    x = b.build(with_pts)
    np.testing.assert_array_equal(x[lay.slices()["obst_point"]], pts.ravel())


def test_goal_posture_group_holds_the_gap_to_the_goal_posture() -> None:
    cfg = ArmFeatureConfig(guide="straight", goal_posture=True)
    lay = arm_input_layout(2, 3, cfg)
    assert lay.names[-1] == "goal_posture" and lay.size == arm_input_layout(2, 3).size + 2
    assert feature_config_for(lay) == cfg
    assert feature_config_for(arm_input_layout(2, 3)).goal_posture is False
    b = ArmInputBuilder(2, 3, 0.04, cfg)
    obs = _obs(np.array([0.1, -0.2]), np.array([0.1, 0.0, 0.0]), np.array([0.3, 0.0, 0.3]))
    with pytest.raises(ConfigError, match="set_goal_posture"):
        b.build(obs)
    with pytest.raises(ConfigError, match="2 joint angles"):
        b.set_goal_posture(np.zeros(3))
    b.set_goal_posture(np.array([0.5, 0.5]))
    np.testing.assert_allclose(b.build(obs)[lay.slices()["goal_posture"]], [0.4, 0.7])
    b.reset()  # a new reach keeps the posture until it is set again
    np.testing.assert_allclose(b.build(obs)[lay.slices()["goal_posture"]], [0.4, 0.7])


def test_link_jacobian_group_carries_the_distance_gradients() -> None:
    cfg = ArmFeatureConfig(guide="straight", link_jacobian=True)
    lay = arm_input_layout(2, 3, cfg)
    assert lay.names[-1] == "obst_jac" and lay.size == arm_input_layout(2, 3).size + 6
    assert feature_config_for(lay) == cfg
    b = ArmInputBuilder(2, 3, 0.04, cfg)
    obs = _obs(np.zeros(2), np.array([0.1, 0.0, 0.0]), np.array([0.3, 0.0, 0.3]))
    with pytest.raises(ConfigError, match="obst_jac"):
        b.build(obs)
    jac = np.arange(6.0).reshape(3, 2)
    x = b.build(dataclasses.replace(obs, obst_jac=jac))
    np.testing.assert_array_equal(x[lay.slices()["obst_jac"]], jac.ravel())


def test_arc_direction_straight_at_same_azimuth_and_around_the_base_otherwise() -> None:
    d, n = arc_direction(np.array([0.2, 0.0, 0.1]), np.array([0.3, 0.0, 0.2]))
    np.testing.assert_allclose(d, np.array([1.0, 0.0, 1.0]) / np.sqrt(2))
    assert n == pytest.approx(np.hypot(0.1, 0.1))
    # to the opposite side: the path starts tangentially (along +-y), not through the base
    d, n = arc_direction(np.array([0.2, 0.0, 0.1]), np.array([-0.2, 0.01, 0.1]))
    assert abs(d[1]) > 0.99
    assert n == pytest.approx(0.2 * np.pi, rel=0.05)


def test_future_trajectory_moves_at_nominal_speed_and_ends_at_goal() -> None:
    cfg = ArmFeatureConfig(n_samples=6, stride=4, nominal_speed=0.1)
    ee = np.array([0.2, 0.0, 0.1])
    goal_off = np.array([0.0, 0.0, 0.1])
    pts = future_trajectory(ee, goal_off, 0.04, cfg)
    assert pts.shape == (6, 3)
    # samples every 0.16 s at 0.1 m/s: 1.6 cm apart until the goal at 10 cm
    np.testing.assert_allclose(pts[:6, 2], np.minimum(0.016 * np.arange(1, 7), 0.1), atol=1e-12)
    far = future_trajectory(ee, np.array([0.0, 0.0, 0.01]), 0.04, cfg)
    np.testing.assert_allclose(far, np.tile([0.0, 0.0, 0.01], (6, 1)))
    np.testing.assert_array_equal(future_trajectory(ee, np.zeros(3), 0.04, cfg), 0.0)


def test_builder_keeps_past_trajectory() -> None:
    cfg = ArmFeatureConfig(n_samples=2, stride=2)
    b = ArmInputBuilder(1, 3, 0.04, cfg)
    sl = b.layout.slices()
    goal = np.array([0.3, 0.0, 0.3])
    x = b.build(_obs(np.zeros(1), np.array([0.1, 0.0, 0.0]), goal))
    np.testing.assert_array_equal(x[sl["traj_past"]], 0.0)  # at rest before the first step
    for k in range(1, 5):
        x = b.build(_obs(np.zeros(1), np.array([0.1, 0.0, 0.01 * k]), goal))
    # now at z = 0.04; samples 4 and 2 steps back were at z = 0.0 and 0.02
    np.testing.assert_allclose(x[sl["traj_past"]], [0, 0, -0.04, 0, 0, -0.02], atol=1e-12)
    np.testing.assert_allclose(x[sl["goal_offset"]], goal - [0.1, 0.0, 0.04])
    np.testing.assert_allclose(x[sl["obst_dist"]], 0.1)


class _Linear:
    """A stand-in network: dq_target = gain * goal_offset_z on joint 0, phase += 0.1."""

    def __init__(self, layout_in: object, n: int) -> None:
        self.sl = arm_input_layout(n, 3).slices()
        self.n = n
        self.phases: list[float] = []

    def __call__(self, x: np.ndarray, phase: float | np.ndarray) -> np.ndarray:
        self.phases.append(float(phase))
        y = np.zeros(self.n + 1)
        y[0] = 2.0 * x[self.sl["goal_offset"]][2]
        y[self.n] = 0.1
        return y


def test_controller_closes_the_loop_clips_and_advances_phase() -> None:
    n = 2
    net = _Linear(None, n)
    ctrl = ArmPFNNController(
        net,
        arm_input_layout(n, 3),
        arm_output_layout(n),
        n_joints=n,
        n_links=3,
        control_period_s=0.04,
        cfg=ArmControllerConfig(max_step_rad=0.05),
    )
    ctrl.reset()
    q = np.array([0.3, -0.2])
    out = ctrl.step(_obs(q, np.array([0.2, 0.0, 0.0]), np.array([0.2, 0.0, 0.01])))
    np.testing.assert_allclose(out, q + np.array([0.02, 0.0]))
    out = ctrl.step(_obs(q, np.array([0.2, 0.0, 0.0]), np.array([0.2, 0.0, 1.0])))
    np.testing.assert_allclose(out, q + np.array([0.05, 0.0]))  # clipped to max_step_rad
    assert net.phases == pytest.approx([0.0, 0.1])
    # the previous command is part of the next input, relative to the measured angles
    x = ctrl.builder.build(_obs(q - 0.01, np.zeros(3), np.ones(3)))
    np.testing.assert_allclose(x[arm_input_layout(n, 3).slice("last_target")], [0.06, 0.01])
    for _ in range(70):
        ctrl.step(_obs(q, np.zeros(3), np.ones(3)))
    assert 0.0 <= ctrl.phase < TWO_PI  # wraps: a new reach cycle
    assert ctrl.phase == pytest.approx((72 * 0.1) % TWO_PI)


def test_controller_refuses_a_mismatched_model() -> None:
    with pytest.raises(ModelMismatchError, match="does not fit the arm with 7 joints and 9 links"):
        ArmPFNNController(
            _Linear(None, 7), arm_input_layout(7, 8), arm_output_layout(7), 7, 9, 0.04
        )
    with pytest.raises(ModelMismatchError, match="output layout"):
        ArmPFNNController(
            _Linear(None, 7), arm_input_layout(7, 9), arm_output_layout(6), 7, 9, 0.04
        )
