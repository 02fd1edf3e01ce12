"""Changes of a compiled legged scene's dynamics: the servos' P gain, the floor friction and
the trunk mass.

One change at a time are the robustness conditions (``bench/bench_legged_robustness.py``);
drawn per episode from :class:`DynamicsRanges` they are domain randomisation of the training
data (``robopfnn datagen --randomize-dynamics``): a PFNN trained on the nominal servo alone
walks faster on a stiffer one and falls (docs/benchmarks.md), so the data should hold servos
and floors as they vary between rigs.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import mujoco
import numpy as np

from robopfnn.errors import ConfigError
from sim.robot import OBSTACLE_GROUP


@dataclass(frozen=True)
class DynamicsChange:
    """One change of a scene's dynamics.

    Attributes:
        p_gain: Factor on the position actuators' stiffness (their gain and bias alike).
        friction: Sliding friction of the floor and of every robot geom (None: as modelled).
            MuJoCo takes the larger of a contact pair's, so this is what a foot meets.
        trunk_mass: Factor on the base body's mass (its inertia scaled with it).
    """

    p_gain: float = 1.0
    friction: float | None = None
    trunk_mass: float = 1.0

    def __post_init__(self) -> None:
        if not (self.p_gain > 0 and self.trunk_mass > 0):
            raise ConfigError("p_gain and trunk_mass factors must be > 0")
        if self.friction is not None and not self.friction > 0:
            raise ConfigError(f"friction must be > 0, got {self.friction}")

    def apply(self, model: mujoco.MjModel, base_body: int) -> None:
        """Change ``model`` in place (a freshly compiled scene: the factors multiply)."""
        model.actuator_gainprm[:, 0] *= self.p_gain
        model.actuator_biasprm[:, 1] *= self.p_gain
        if self.friction is not None:
            floor = (model.geom_bodyid == 0) & (model.geom_group != OBSTACLE_GROUP)
            robot = model.geom_bodyid != 0
            model.geom_friction[floor | robot, 0] = self.friction
        model.body_mass[base_body] *= self.trunk_mass
        model.body_inertia[base_body] *= self.trunk_mass

    def to_json(self) -> dict[str, float | None]:
        return asdict(self)


@dataclass(frozen=True)
class DynamicsRanges:
    """Uniform ranges a :class:`DynamicsChange` is drawn from; the defaults span the
    robustness conditions (P gain x0.8..1.2, friction 0.6..1.2, trunk mass +0..20 %).

    Attributes:
        p_gain: ``(low, high)`` P gain factor.
        friction: ``(low, high)`` sliding friction.
        trunk_mass: ``(low, high)`` trunk mass factor.
    """

    p_gain: tuple[float, float] = (0.8, 1.2)
    friction: tuple[float, float] = (0.6, 1.2)
    trunk_mass: tuple[float, float] = (1.0, 1.2)

    def __post_init__(self) -> None:
        for name in ("p_gain", "friction", "trunk_mass"):
            lo, hi = getattr(self, name)
            if not 0 < lo <= hi:
                raise ConfigError(f"{name} range must satisfy 0 < low <= high, got {(lo, hi)}")

    def draw(self, rng: np.random.Generator) -> DynamicsChange:
        """One change, each factor drawn uniformly in its range."""
        return DynamicsChange(
            p_gain=float(rng.uniform(*self.p_gain)),
            friction=float(rng.uniform(*self.friction)),
            trunk_mass=float(rng.uniform(*self.trunk_mass)),
        )
