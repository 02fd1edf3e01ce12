"""Plane and space geometry the robots share: angle wrapping, elementary rotations, roll-pitch-yaw
of a quaternion, and the knee of a two-link leg.

Pure functions on floats and small numpy arrays (no MuJoCo): the experts, odometry, the IMU
codec and the motion features all use these, so each formula is written once.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

TWO_PI = 2.0 * math.pi
"""One turn [rad]."""


def wrap_angle(t: float) -> float:
    """``t`` [rad] wrapped into ``[-pi, pi)``."""
    return (t + math.pi) % (2.0 * math.pi) - math.pi


def wrap_angles(a: npt.ArrayLike) -> np.ndarray:
    """Angles ``a`` [rad] (any shape) wrapped into ``[-pi, pi)``."""
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def rot_x(t: float) -> np.ndarray:
    """Rotation about x by ``t`` [rad], ``(3, 3)``."""
    c, s = math.cos(t), math.sin(t)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(t: float) -> np.ndarray:
    """Rotation about y by ``t`` [rad], ``(3, 3)``."""
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(t: float) -> np.ndarray:
    """Rotation about z by ``t`` [rad], ``(3, 3)``."""
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def quat_to_rpy(quat: npt.ArrayLike) -> tuple[float, float, float]:
    """Roll, pitch, yaw [rad] (z-y-x Euler angles: ``Rz(yaw) Ry(pitch) Rx(roll)``) of a
    (w, x, y, z) quaternion; pitch clamped to ``[-pi/2, pi/2]``."""
    w, x, y, z = (float(v) for v in np.asarray(quat, float))
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def rpy_to_quat(rpy: npt.ArrayLike) -> np.ndarray:
    """(w, x, y, z) ``(4,)`` of z-y-x Euler angles ``(roll, pitch, yaw)`` [rad]: ``Rz(yaw)
    Ry(pitch) Rx(roll)``."""
    r, p, y = (0.5 * float(v) for v in np.asarray(rpy, float))
    cr, sr, cp, sp = math.cos(r), math.sin(r), math.cos(p), math.sin(p)
    cy, sy = math.cos(y), math.sin(y)
    return np.array([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy])  # fmt: skip


def sagittal_angle(v: npt.ArrayLike) -> float:
    """Angle [rad] of the vector ``(x, ., z)`` in the x-z plane; ``Ry(t)`` subtracts ``t``."""
    a = np.asarray(v)
    return math.atan2(float(a[2]), float(a[0]))


def in_range(lo_hi: Sequence[float] | np.ndarray, x: float, tol: float = 1e-9) -> bool:
    """``x`` within ``[lo, hi]`` widened by ``tol``."""
    return bool(lo_hi[0] - tol <= x <= lo_hi[1] + tol)


def two_link_knee(
    a: np.ndarray,
    b: np.ndarray,
    lengths: tuple[float, float],
    d2: float,
    knee_range: Sequence[float] | np.ndarray,
) -> float | None:
    """The knee angle [rad] of a two-link chain in the x-z plane that puts its end
    ``a + Ry(q) b`` at squared distance ``d2`` [m^2] from its root: of the two roots the one in
    ``knee_range`` (nearer its middle if both are, or neither); None where ``d2`` is out of
    reach. ``a``, ``b``: the links ``(3,)`` [m], root to knee and knee to end; ``lengths``:
    theirs [m] as the leg measures them.

    From ``|a + Ry(q) b|^2 = la^2 + lb^2 + 2 la lb cos(q + arg a - arg b)``.
    """
    la, lb = lengths
    c = (d2 - la * la - lb * lb) / (2.0 * la * lb)
    if not -1.0 - 1e-9 <= c <= 1.0 + 1e-9:
        return None
    base = sagittal_angle(b) - sagittal_angle(a)
    acc = math.acos(max(-1.0, min(1.0, c)))
    mid = 0.5 * (knee_range[0] + knee_range[1])
    roots = (wrap_angle(base + acc), wrap_angle(base - acc))
    return min(roots, key=lambda x: (not in_range(knee_range, x), abs(wrap_angle(x - mid))))
