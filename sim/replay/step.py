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

import daqp  # type: ignore[import-not-found]  # the QP solver mink's qpsolvers uses here
import mink
import mujoco
import numpy as np

_FAR = 1e30  # DAQP's "no bound"
_EQUALITY = 5  # DAQP's sense of an equality row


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
        self._glo = np.maximum(gain * self.lo, -_FAR)
        self._ghi = np.minimum(gain * self.hi, _FAR)
        self._lb = np.full(self.nv, -_FAR)
        self._ub = np.full(self.nv, _FAR)

    def bounds(self, q: np.ndarray, dt: float, speed: bool = True
               ) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
        """``(lb, ub)`` ``(nv,)`` of the displacement from configuration ``q`` over a step of
        ``dt`` [s]; ``speed=False`` leaves the servo speeds out."""
        qj = self.gain * q.take(self.qadr)
        lo = self._glo - qj
        hi = self._ghi - qj
        if speed:
            reach = self.speed * dt
            np.maximum(lo, -reach, out=lo)
            np.minimum(hi, reach, out=hi)
        np.maximum(hi, np.minimum(lo, 0.0), out=hi)  # beyond a limit: the way back stays open
        np.minimum(lo, np.maximum(hi, 0.0), out=lo)
        lb = self._lb.copy()
        ub = self._ub.copy()
        lb[self.dof] = lo  # finite: the ranges are clipped to DAQP's "no bound"
        ub[self.dof] = hi
        return lb, ub


def objective(configuration: mink.Configuration, tasks: Sequence[mink.Task], damping: float
              ) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """``(H (nv, nv), c (nv,))`` of the tasks plus Levenberg-Marquardt ``damping``.

    The sum over tasks of ``|W_t dq - e_t|^2`` (mink's residual form), assembled as
    ``W^T W`` of the stacked rows; a posture task, whose Jacobian is the identity, adds its
    diagonal directly.
    """
    nv = configuration.model.nv
    rows, errs = [], []
    mu = damping
    diag = np.zeros(nv)
    c = np.zeros(nv)
    H_dense = None
    for task in tasks:
        if isinstance(task, Posture):
            w2, we, m = task.residual_terms(configuration)
            diag += w2
            c -= we
            mu += m
            continue
        res = task.compute_qp_residual(configuration)
        if res is None:
            H_t, c_t = task.compute_qp_objective(configuration)
            H_dense = H_t if H_dense is None else H_dense + H_t
            c += c_t
        else:
            rows.append(res[0])
            errs.append(res[1])
            mu += res[2]
    if rows:
        W = np.vstack(rows)
        H = W.T @ W
        c -= np.concatenate(errs) @ W
    else:
        H = np.zeros((nv, nv))
    if H_dense is not None:
        H += H_dense
    H.flat[:: nv + 1] += diag + mu
    return H, c


_JAC = {"body": mujoco.mj_jacBody, "site": mujoco.mj_jacSite, "geom": mujoco.mj_jacGeom}
_OBJ = {"body": mujoco.mjtObj.mjOBJ_BODY, "site": mujoco.mjtObj.mjOBJ_SITE,
        "geom": mujoco.mjtObj.mjOBJ_GEOM}  # fmt: skip


class Target(mink.FrameTask):
    """:class:`mink.FrameTask` that, while its orientation cost is zero, is a plain position
    task in world axes: error ``p - p*``, Jacobian the frame origin's translational one.

    mink expresses a frame task's error as the body twist ``log(T_b^-1 T*)``, whose position
    part is rotated into the frame and mixed with the orientation error even when that
    costs nothing, so a frame that should only reach a point has its distance measured
    through a rotation it is free to have; and the twist costs six rows and several SE(3)
    operations per step where three rows of ``mj_jac`` suffice. Arguments as mink's, plus
    the ``model`` the frame is looked up in.
    """

    def __init__(self, model: mujoco.MjModel, frame_name: str, frame_type: str,
                 position_cost: float, orientation_cost: float, gain: float = 1.0,
                 lm_damping: float = 0.0) -> None:  # fmt: skip
        super().__init__(frame_name, frame_type, position_cost=position_cost,
                         orientation_cost=orientation_cost, gain=gain,
                         lm_damping=lm_damping)  # fmt: skip
        self.frame_id = mujoco.mj_name2id(model, _OBJ[frame_type], frame_name)
        self._jacp = np.zeros((3, model.nv))
        self._pos = {"body": "xpos", "site": "site_xpos", "geom": "geom_xpos"}[frame_type]
        self._jac = _JAC[frame_type]
        self.set_costs(self.cost.copy())

    def set_costs(self, cost: np.ndarray) -> None:
        """Position and orientation costs at once, ``(6,)`` [1/m, 1/rad], >= 0 (unchecked,
        for a cost switched on every frame)."""
        self.cost[:] = cost
        self._position_only = not cost[3:].any()

    def set_position_cost(self, position_cost: object) -> None:
        super().set_position_cost(position_cost)  # type: ignore[arg-type]
        self._position_only = not self.cost[3:].any()

    def set_orientation_cost(self, orientation_cost: object) -> None:
        super().set_orientation_cost(orientation_cost)  # type: ignore[arg-type]
        self._position_only = not self.cost[3:].any()

    def compute_qp_residual(self, configuration: mink.Configuration
                            ) -> tuple[np.ndarray, np.ndarray, float]:  # fmt: skip
        target = self.transform_target_to_world
        if not self._position_only or target is None:
            return super().compute_qp_residual(configuration)
        data = configuration.data
        self._jac(configuration.model, data, self._jacp, None, self.frame_id)
        w = self.cost[:3]
        we = w * (self.gain * (target.translation() - getattr(data, self._pos)[self.frame_id]))
        return w[:, None] * self._jacp, we, self.lm_damping * float(we @ we)


class Posture(mink.PostureTask):
    """:class:`mink.PostureTask` whose Jacobian (the identity, free-joint columns 0) the
    objective adds as a diagonal instead of ``nv`` stacked rows; arguments as mink's."""

    def __init__(self, model: mujoco.MjModel, cost: float | np.ndarray, gain: float = 1.0,
                 lm_damping: float = 0.0) -> None:  # fmt: skip
        free = [model.jnt_dofadr[j] + k for j in range(model.njnt)
                if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE for k in range(6)]  # fmt: skip
        self.dof_mask = np.ones(model.nv)
        self.dof_mask[free] = 0.0
        super().__init__(model, cost=cost, gain=gain, lm_damping=lm_damping)

    def set_cost(self, cost: object) -> None:
        super().set_cost(cost)  # type: ignore[arg-type]
        self._w = self.cost * self.dof_mask  # (nv,) row weights, 0 on the free joints
        self._w2 = self._w * self._w

    def residual_terms(self, configuration: mink.Configuration
                       ) -> tuple[np.ndarray, np.ndarray, float]:  # fmt: skip
        """With ``W = diag(w)`` and ``r = w (-gain e)``: ``(w^2, W^T r, lm_damping |r|^2)``,
        each ``(nv,)`` but the last."""
        e = self.compute_error(configuration)  # (nv,), 0 on the free joints
        r = self._w * (-self.gain * e)
        return self._w2, self._w * r, self.lm_damping * float(r @ r)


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
    rows: list[np.ndarray] = []
    upper: list[np.ndarray] = []
    for limit in limits:
        ineq = limit.compute_qp_inequalities(configuration, dt)
        if ineq.G is not None and ineq.h is not None:
            rows.append(ineq.G)
            upper.append(ineq.h)
    m_in = sum(len(u) for u in upper)
    for t in constraints:
        rows.append(t.compute_jacobian(configuration))
        upper.append(-t.gain * t.compute_error(configuration))
    x = _daqp(H, c, rows, upper, m_in, box[0], box[1])
    if x is None:
        raise mink.NoSolutionFound("daqp")
    return x / dt


def solve_qp(H: np.ndarray, c: np.ndarray, G: np.ndarray | None, h: np.ndarray | None,
             A: np.ndarray | None, b: np.ndarray | None, lb: np.ndarray, ub: np.ndarray
             ) -> np.ndarray | None:  # fmt: skip
    """``argmin 1/2 x^T H x + c^T x`` s.t. ``G x <= h``, ``A x = b``, ``lb <= x <= ub``
    by DAQP (called directly: the problem is small and built on every step, so a generic
    wrapper's checks and copies would cost as much as the solve); None when infeasible."""
    rows = [M for M in (G, A) if M is not None]
    upper = [v for v in (h, b) if v is not None]
    return _daqp(H, c, rows, upper, 0 if G is None else len(G), lb, ub)


def _daqp(H: np.ndarray, c: np.ndarray, rows: list[np.ndarray], upper: list[np.ndarray],
          m_in: int, lb: np.ndarray, ub: np.ndarray) -> np.ndarray | None:  # fmt: skip
    """DAQP on ``lb <= x <= ub`` and ``rows x <= upper``, the rows after the first ``m_in``
    equalities."""
    nv = len(c)
    if len(rows) > 1:
        A = np.concatenate(rows)
    else:
        A = rows[0] if rows else np.zeros((0, nv))
    bu = np.concatenate([ub, *upper]) if upper else ub
    bl = np.concatenate([lb, np.full(len(A), -_FAR)])
    sense = np.zeros(nv + len(A), dtype=np.int32)
    sense[nv + m_in :] = _EQUALITY
    x, _, exitflag, _ = daqp.solve(H, c, A, bu, bl, sense)
    return np.asarray(x) if exitflag > 0 else None
