"""Left-right mirroring of legged PFNN rows: each demonstration also as its mirror image.

Mirroring through the base's sagittal plane (``y -> -y``) maps a walk to the same walk
mirrored: left and right legs swap; a joint about the base's x or z axis (abduction) changes
sign, one about the y axis (hip, knee) keeps it (a reflection ``M`` turns a rotation about axis
``a`` by ``t`` into one about ``M a`` by ``-t``); vectors keep ``(x, z)`` and negate ``y``
(gravity, lateral positions and velocities), the angular velocity, a pseudovector, negates
``x`` and ``z`` (roll and yaw rates); heights swap their right and left rays, the obstacle fan
maps the ray at angle ``a`` to the one at ``-a``. The gait phase moves by the offset that
gives each mirrored leg its partner's schedule: ``pi`` for the trot and the lateral-sequence
walk; a schedule without such an offset is refused. Styled rows keep their style one-hot, and
each row's phase moves by the offset of its own style's gait.

The joint map is derived from the model: joints named ``<leg>_<part>`` with legs ``fl fr hl
hr`` (or ``left_``/``right_``), paired by swapping the side letter, their sign from each
joint's axis in its body frame.
"""

from __future__ import annotations

import re

import mujoco
import numpy as np

from robopfnn.errors import ConfigError
from robopfnn.geometry import TWO_PI, wrap_angles
from robopfnn.layout import Layout
from sim.legged.features import LeggedFeatureConfig
from sim.legged.gait import GaitSpec
from sim.legged.styles import style_of_rows

_SWAP = (("fl", "fr"), ("hl", "hr"), ("left", "right"))


def _partner(name: str) -> str:
    for a, b in _SWAP:
        for x, y in ((a, b), (b, a)):
            if re.match(rf"^{x}(_|$)", name):
                return y + name[len(x) :]
    return name


def joint_mirror(model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
    """``(perm, sign)``, each ``(n,)`` in actuator order: mirrored ``q = sign * q[perm]``.

    Raises:
        ConfigError: a joint has no partner of the other side, or an axis that is neither
            in nor across the sagittal plane.
    """
    jnt = model.actuator_trnid[:, 0]
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, int(j)) or "" for j in jnt]
    index = {n: i for i, n in enumerate(names)}
    perm = np.zeros(len(names), int)
    sign = np.zeros(len(names))
    for i, (n, j) in enumerate(zip(names, jnt, strict=True)):
        p = _partner(n)
        if p not in index:
            raise ConfigError(f"joint {n!r} has no mirror partner {p!r}")
        perm[i] = index[p]
        axis = np.abs(model.jnt_axis[int(j)])
        if axis[1] > 0.99:
            sign[i] = 1.0
        elif axis[1] < 0.01:
            sign[i] = -1.0
        else:
            raise ConfigError(f"joint {n!r} axis {model.jnt_axis[int(j)]} is oblique to the plane")
    return perm, sign


def phase_shift(spec: GaitSpec, foot_perm: np.ndarray) -> float:
    """Phase offset [rad] giving each mirrored foot its partner's schedule.

    Raises:
        ConfigError: the gait is not mirror-symmetric under a phase shift.
    """
    off = np.asarray(spec.offsets)
    shifts = (off - off[foot_perm]) % 1.0  # mirrored leg i runs leg perm[i]'s schedule
    gap = np.abs((shifts - shifts[0] + 0.5) % 1.0 - 0.5)
    if np.max(gap) > 1e-9:
        raise ConfigError(f"gait {spec.name!r} has no mirror image by a phase shift")
    return float(shifts[0] * TWO_PI)


def fan_mirror(cfg: LeggedFeatureConfig) -> np.ndarray:
    """Index of the ray at ``-a`` for each fan ray at ``a``, ``(R,)``."""
    ang = cfg.fan_angles()
    d = np.abs(wrap_angles(-ang[:, None] - ang[None, :]))
    j = np.argmin(d, axis=1)
    if np.max(d[np.arange(len(ang)), j]) > 1e-6:
        raise ConfigError("the obstacle fan is not symmetric about the facing direction")
    return np.asarray(j)


class Mirror:
    """Mirrors rows of one legged task's layouts.

    Args:
        model: The robot (for the joint map).
        feet: Foot names in the output's contact order (for their pairing).
        cfg: Feature settings of the input.
        gait: The demonstrations' gait (for the phase shift).
        input_layout, output_layout: The layouts the rows follow.
        style_gaits: With styled rows (a ``traj_style`` input), the gait of each style in
            one-hot order: each row's phase shift is that of its style's gait.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        feet: tuple[str, ...],
        cfg: LeggedFeatureConfig,
        gait: GaitSpec,
        input_layout: Layout,
        output_layout: Layout,
        style_gaits: list[GaitSpec] | None = None,
    ) -> None:
        self.perm, self.sign = joint_mirror(model)
        self.feet = np.array([feet.index(_partner(f)) for f in feet])
        self.fan = fan_mirror(cfg)
        self.shift = phase_shift(gait, self.feet)
        self.sin, self.sout = input_layout.slices(), output_layout.slices()
        self.cfg = cfg
        self.style_shifts: np.ndarray | None = None
        if style_gaits is not None:
            if "traj_style" not in self.sin or len(style_gaits) != cfg.n_styles:
                raise ConfigError(
                    f"{len(style_gaits)} style gaits for a style input of {cfg.n_styles}"
                )
            self.style_shifts = np.array([phase_shift(g, self.feet) for g in style_gaits])

    def _joints(self, a: np.ndarray) -> np.ndarray:
        return a[:, self.perm] * self.sign

    def inputs(self, X: np.ndarray) -> np.ndarray:
        """Mirrored inputs ``(T, nx)``."""
        M = X.copy()
        for g in ("traj_past", "traj_future"):
            v = M[:, self.sin[g]].reshape(len(M), -1, 4)
            v[:, :, 1] *= -1  # left
            v[:, :, 3] *= -1  # facing's left component
            M[:, self.sin[g]] = v.reshape(len(M), -1)
        h = M[:, self.sin["heights"]].reshape(len(M), -1, 3)
        M[:, self.sin["heights"]] = h[:, :, ::-1].reshape(len(M), -1)
        M[:, self.sin["obst_fan"]] = X[:, self.sin["obst_fan"]][:, self.fan]
        M[:, self.sin["gravity"]] *= np.array([1.0, -1.0, 1.0])
        M[:, self.sin["gyro"]] *= np.array([-1.0, 1.0, -1.0])
        if "base_vel" in self.sin:
            M[:, self.sin["base_vel"]] *= np.array([1.0, -1.0, -1.0])
        for g in ("q", "dq", "target_lead"):
            if g in self.sin:
                M[:, self.sin[g]] = self._joints(X[:, self.sin[g]])
        return M

    def outputs(self, Y: np.ndarray) -> np.ndarray:
        """Mirrored outputs ``(T, ny)``."""
        M = Y.copy()
        M[:, self.sout["dq_target"]] = self._joints(Y[:, self.sout["dq_target"]])
        M[:, self.sout["contacts"]] = Y[:, self.sout["contacts"]][:, self.feet]
        M[:, self.sout["root_vel"]] *= np.array([1.0, -1.0, -1.0])
        return M

    def phases(self, P: np.ndarray, X: np.ndarray | None = None) -> np.ndarray:
        """Mirrored phases ``(T,)`` [rad]; styled rows need their inputs ``X``."""
        shift: float | np.ndarray = self.shift
        if self.style_shifts is not None:
            if X is None:
                raise ConfigError("mirroring styled phases needs the rows' inputs")
            now = self.cfg.n_past  # the current sample's style
            shift = self.style_shifts[
                style_of_rows(X[:, self.sin["traj_style"]], self.cfg.n_styles, now)
            ]
        return np.asarray((P + shift) % TWO_PI, dtype=P.dtype)

    def rows(
        self, X: np.ndarray, Y: np.ndarray, P: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The mirror images of rows ``(X, Y, P)``."""
        return self.inputs(X), self.outputs(Y), self.phases(P, X)
