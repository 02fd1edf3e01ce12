"""The IK's collision limit on an analytic scene: two spheres, one sliding along x (the other
slides along z, across the gap, so the pair is no parent and child of the world)."""

from __future__ import annotations

import mink
import mujoco
import numpy as np
import pytest

from sim.replay.collision import CollisionLimit

SCENE = """
<mujoco>
  <worldbody>
    <body name="a">
      <joint name="z" type="slide" axis="0 0 1"/>
      <geom name="a" type="sphere" size="0.1"/>
    </body>
    <body name="b" pos="0.5 0 0">
      <joint name="x" type="slide" axis="1 0 0"/>
      <geom name="b" type="sphere" size="0.1"/>
    </body>
  </worldbody>
</mujoco>
"""


@pytest.mark.parametrize("dt", [0.01, 0.1, 1.0])
def test_one_step_closes_at_most_gain_times_the_gap_whatever_dt(dt: float) -> None:
    model = mujoco.MjModel.from_xml_string(SCENE)
    conf = mink.Configuration(model)
    limit = CollisionLimit(model, geom_pairs=[(["a"], ["b"])], gain=0.85,
                           minimum_distance_from_collisions=0.005,
                           collision_detection_distance=0.5)  # fmt: skip
    G, h = limit.compute_qp_inequalities(conf, dt)
    assert G is not None and h is not None
    np.testing.assert_allclose(G, [[0.0, -1.0]], atol=1e-9)  # dx >= -h: b closes <= h
    np.testing.assert_allclose(h, [0.85 * (0.3 - 0.005)], atol=1e-9)
    conf.update(np.array([0.0, -0.4]))  # overlapping by 0.1 m: pushed apart, not only held
    _, h_in = limit.compute_qp_inequalities(conf, dt)
    assert h_in is not None and h_in[0] == pytest.approx(0.85 * (-0.1 - 0.005))
    limit.relaxed = True
    _, h_rel = limit.compute_qp_inequalities(conf, dt)
    assert h_rel is not None and h_rel[0] > 0  # a relaxed step may stay where it is


def test_far_pairs_add_no_rows() -> None:
    model = mujoco.MjModel.from_xml_string(SCENE)
    conf = mink.Configuration(model)
    limit = CollisionLimit(model, geom_pairs=[(["a"], ["b"])],
                           collision_detection_distance=0.1)  # fmt: skip
    assert limit.compute_qp_inequalities(conf, 0.01).inactive
