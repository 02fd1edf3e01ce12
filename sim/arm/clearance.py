"""A soft mink task that keeps the arm's links clear of obstacles.

:class:`mink.CollisionAvoidanceLimit` is a hard velocity damper: a link may approach an
obstacle down to the minimum distance and then slides along that boundary. An expert that
hugs the boundary is hard to imitate: a learned copy that is off by a centimetre touches.
This task adds, for every link nearer than ``distance`` to an obstacle, one residual that asks
the link to move away by ``gain * (distance - d)`` per step, so the expert keeps its links
off the hard limit where it can and gives way smoothly where it cannot (the end-effector task
and the hard limit stay in charge; this only shapes the null space and the approach).

Row ``i`` is link ``i``'s distance to its nearest obstacle ``d_i`` with the Jacobian
``J_i = -n_i^T J_p(p_i)`` (``p_i`` the link's nearest point, ``n_i`` the unit vector from it to
the obstacle), so that ``J_i dq`` is the rate at which ``d_i`` grows; the error is
``min(0, d_i - distance)``. Rows of links farther away are zero.
"""

from __future__ import annotations

import mink
import mujoco
import numpy as np

from robopfnn.errors import ConfigError
from sim.arm.features import (
    ArmFeatureSpec,
    arm_feature_spec,
    link_distance_jacobian,
    link_obstacle_geometry,
)


class ClearanceTask(mink.Task):
    """Soft push of every link within ``distance`` of an obstacle away from it.

    Args:
        model: The compiled scene (the configuration's model).
        distance: Clearance the task asks for [m].
        cost: Weight of each row, in the units of a position task's cost [1/m].
        gain: Fraction of the shortfall to make up per step, in (0, 1].

    Raises:
        ConfigError: a non-positive distance or cost, or a gain outside (0, 1].
    """

    def __init__(
        self, model: mujoco.MjModel, distance: float, cost: float, gain: float = 0.3
    ) -> None:
        if distance <= 0 or cost <= 0:
            raise ConfigError(f"clearance distance and cost must be > 0, got {distance}, {cost}")
        if not 0 < gain <= 1:
            raise ConfigError(f"clearance gain must be in (0, 1], got {gain}")
        self.spec: ArmFeatureSpec = arm_feature_spec(model, distance)
        super().__init__(cost=np.full(self.spec.n_links, float(cost)), gain=gain)
        self.distance = float(distance)

    def _geometry(self, configuration: mink.Configuration) -> tuple[np.ndarray, np.ndarray]:
        m, d = configuration.model, configuration.data
        geometry = link_obstacle_geometry(m, d, self.spec)
        jac = link_distance_jacobian(m, d, self.spec, geometry)  # spec.distmax = distance
        return np.minimum(0.0, geometry[0] - self.distance), jac

    def compute_error(self, configuration: mink.Configuration) -> np.ndarray:
        """Per link ``min(0, d - distance)`` [m]."""
        return self._geometry(configuration)[0]

    def compute_jacobian(self, configuration: mink.Configuration) -> np.ndarray:
        """Per link the distance's Jacobian ``(L, nv)`` (zero rows for links far enough away)."""
        return self._geometry(configuration)[1]

    def compute_qp_objective(self, configuration: mink.Configuration) -> mink.Objective:
        error, jacobian = self._geometry(configuration)
        return self._assemble_qp(error, jacobian, configuration._eye_nv)

    def compute_qp_residual(
        self, configuration: mink.Configuration
    ) -> tuple[np.ndarray, np.ndarray, float]:
        error, jacobian = self._geometry(configuration)
        return self._weighted_residual(error, jacobian)
