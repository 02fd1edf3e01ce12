"""One differential-IK step as a quadratic program, with the joint limits as bounds.

:func:`mink.solve_ik` turns the joint ranges and the servo speeds into ``4 nv`` general
inequality rows rebuilt on every step. Both only bound each joint's own displacement, so here
they are the QP's simple bounds (``lb <= dq <= ub``), which DAQP handles without rows, and
only the collision limits add rows::

    min  1/2 dq^T H dq + c^T dq          (the tasks, as mink assembles them)
    s.t. lb <= dq <= ub                   (JointBox: range and speed)
         G dq <= h                        (collision limits)
         A dq = b                         (stance pins)

The joint range bound is ``gain (q_max - q)`` like :class:`mink.ConfigurationLimit`, the speed
bound ``v_max dt`` like :class:`mink.VelocityLimit`; a joint already beyond its range may
only come back.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import mink
import mujoco
import numpy as np
import qpsolvers

_FAR = 1e30  # DAQP's "no bound"


class JointBox:
    """Bounds on one step's displacement ``(nv,)`` of every limited hinge or slide joint.

    Args:
        model: The robot (joint ranges as the IK should see them).
        speeds: Highest speed [rad/s] by joint name; joints not named have none.
        gain: Fraction of the distance to a range limit one step may cover [-].
    """

    def __init__(self, model: mujoco.MjModel, speeds: Mapping[str, float], gain: float = 0.95
                 ) -> None:  # fmt: skip
        kinds = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
        joints = [j for j in range(model.njnt) if int(model.jnt_type[j]) in kinds]
        self.nv = model.nv
        self.dof = model.jnt_dofadr[joints]
        self.qadr = model.jnt_qposadr[joints]
        limited = model.jnt_limited[joints].astype(bool)
        self.lo = np.where(limited, model.jnt_range[joints, 0], -np.inf)
        self.hi = np.where(limited, model.jnt_range[joints, 1], np.inf)
        self.speed = np.array([speeds.get(model.joint(j).name, np.inf) for j in joints])
        self.gain = gain

    def bounds(self, q: np.ndarray, dt: float, speed: bool = True
               ) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
        """``(lb, ub)`` ``(nv,)`` of the displacement from configuration ``q`` over a step of
        ``dt`` [s]; ``speed=False`` leaves the servo speeds out."""
        qj = q[self.qadr]
        lo = self.gain * (self.lo - qj)
        hi = self.gain * (self.hi - qj)
        if speed:
            lo = np.maximum(lo, -self.speed * dt)
            hi = np.minimum(hi, self.speed * dt)
        hi = np.maximum(hi, np.minimum(lo, 0.0))  # beyond a limit: the way back stays open
        lo = np.minimum(lo, np.maximum(hi, 0.0))
        lb = np.full(self.nv, -_FAR)
        ub = np.full(self.nv, _FAR)
        lb[self.dof] = np.clip(lo, -_FAR, _FAR)
        ub[self.dof] = np.clip(hi, -_FAR, _FAR)
        return lb, ub


def objective(configuration: mink.Configuration, tasks: Sequence[mink.Task], damping: float
              ) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """``(H (nv, nv), c (nv,))`` of the tasks plus Levenberg-Marquardt ``damping``."""
    nv = configuration.model.nv
    rows, errs = [], []
    mu = damping
    H_dense = np.zeros((nv, nv))
    c_dense = np.zeros(nv)
    for task in tasks:
        res = task.compute_qp_residual(configuration)
        if res is None:
            H_t, c_t = task.compute_qp_objective(configuration)
            H_dense += H_t
            c_dense += c_t
        else:
            rows.append(res[0])
            errs.append(res[1])
            mu += res[2]
    if rows:
        W = np.vstack(rows)
        H = W.T @ W + H_dense
        c = c_dense - np.concatenate(errs) @ W
    else:
        H, c = H_dense, c_dense
    H.flat[:: nv + 1] += mu
    return H, c


def solve_step(
    configuration: mink.Configuration,
    tasks: Sequence[mink.Task],
    dt: float,
    box: tuple[np.ndarray, np.ndarray],
    limits: Sequence[mink.Limit] = (),
    constraints: Sequence[mink.Task] = (),
    damping: float = 1e-3,
) -> np.ndarray:
    """Velocity ``(nv,)`` [rad/s] of one IK step of ``dt`` [s] (see the module docstring).

    Raises:
        mink.NoSolutionFound: the QP is infeasible.
    """
    H, c = objective(configuration, tasks, damping)
    G_list: list[np.ndarray] = []
    h_list: list[np.ndarray] = []
    for limit in limits:
        ineq = limit.compute_qp_inequalities(configuration, dt)
        if ineq.G is not None and ineq.h is not None:
            G_list.append(ineq.G)
            h_list.append(ineq.h)
    G = np.vstack(G_list) if G_list else None
    h = np.concatenate(h_list) if h_list else None
    A = b = None
    if constraints:
        A = np.vstack([t.compute_jacobian(configuration) for t in constraints])
        b = np.concatenate([-t.gain * t.compute_error(configuration) for t in constraints])
    problem = qpsolvers.Problem(H, c, G, h, A, b, box[0], box[1])
    result = qpsolvers.solve_problem(problem, solver="daqp")
    if not result.found or result.x is None:
        raise mink.NoSolutionFound("daqp")
    return np.asarray(result.x) / dt
