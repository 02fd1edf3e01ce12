"""The gait clock: a contact scheduler whose phase is the PFNN's phase.

A gait is periodic: every foot is on the ground (stance) for a fraction ``duty`` of the cycle
and in the air (swing) for the rest, and each foot's touchdown comes at its own ``offset`` into
the cycle. The clock's phase ``p in [0, 2 pi)`` is defined so that ``p = 0`` is the touchdown
of the first leg (``fl``), as Pupper's controller counts ticks through a table of contact
phases but on a continuous clock, so any control period gives the same schedule.

- **trot**: diagonal pairs (fl+hr, fr+hl) swing in turn; between the two swings all four feet
  are down for ``overlap_s`` (Pupper's 4-phase table ``overlap, swing, overlap, swing``).
- **walk**: one foot swings at a time in the lateral sequence hl, fl, hr, fr (each touchdown a
  quarter cycle after the previous one), so at least three feet are always down.

A :class:`GaitSpec` may also schedule another number of feet (the biped's two, whose clock
counts from the left foot's touchdown); ``trot`` and ``walk`` are four-legged.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from robopfnn.errors import ConfigError
from robopfnn.geometry import TWO_PI


@dataclass(frozen=True)
class GaitSpec:
    """A periodic contact schedule, by default for four legs (``fl fr hl hr``).

    Attributes:
        name: Gait name, also the style label (``"trot"``, ``"walk"``).
        period_s: Cycle time [s].
        duty: Fraction of the cycle each foot is in stance, in (0, 1).
        offsets: Touchdown of each leg as a fraction of the cycle, ``(n_feet,)`` (4 for the
            quadruped's gaits); ``offsets[0] = 0``.
    """

    name: str
    period_s: float
    duty: float
    offsets: tuple[float, ...]

    def __post_init__(self) -> None:
        if not self.period_s > 0:
            raise ConfigError(f"gait {self.name!r}: period must be > 0 s, got {self.period_s}")
        if not 0.0 < self.duty < 1.0:
            raise ConfigError(f"gait {self.name!r}: duty must be in (0, 1), got {self.duty}")
        if len(self.offsets) < 1 or self.offsets[0] != 0.0:
            raise ConfigError(f"gait {self.name!r}: offsets with offsets[0] = 0 expected")

    @property
    def frequency_hz(self) -> float:
        """Cycles per second [Hz]."""
        return 1.0 / self.period_s

    @property
    def stance_s(self) -> float:
        """Time each foot spends on the ground per cycle [s]."""
        return self.duty * self.period_s

    @property
    def swing_s(self) -> float:
        """Time each foot spends in the air per cycle [s]."""
        return (1.0 - self.duty) * self.period_s


def trot(swing_s: float = 0.25, overlap_s: float = 0.05) -> GaitSpec:
    """A trot: diagonal pairs swing for ``swing_s``, all four down for ``overlap_s`` between."""
    if swing_s <= 0 or overlap_s < 0:
        raise ConfigError(f"trot: swing {swing_s} s must be > 0 and overlap {overlap_s} s >= 0")
    period = 2.0 * (swing_s + overlap_s)
    return GaitSpec("trot", period, 1.0 - swing_s / period, (0.0, 0.5, 0.5, 0.0))


def walk(swing_s: float = 0.2, overlap_s: float = 0.06) -> GaitSpec:
    """A lateral-sequence walk: one foot at a time swings for ``swing_s``, then all four are
    down for ``overlap_s`` before the next foot lifts."""
    if swing_s <= 0 or overlap_s < 0:
        raise ConfigError(f"walk: swing {swing_s} s must be > 0 and overlap {overlap_s} s >= 0")
    period = 4.0 * (swing_s + overlap_s)
    # touchdowns: fl 0, hr 1/4, fr 1/2, hl 3/4 (so hl, fl, hr, fr follow one another)
    return GaitSpec("walk", period, 1.0 - swing_s / period, (0.0, 0.5, 0.75, 0.25))


GAITS = ("trot", "walk")
"""Names of the gaits :func:`gait_by_name` knows."""


def gait_by_name(name: str) -> GaitSpec:
    """The default :class:`GaitSpec` of ``name``; raises ConfigError for an unknown gait."""
    if name == "trot":
        return trot()
    if name == "walk":
        return walk()
    raise ConfigError(f"unknown gait {name!r}; known gaits: {', '.join(GAITS)}")


def leg_cycle(spec: GaitSpec, phase: float) -> np.ndarray:
    """Each leg's time since its touchdown as a fraction of the cycle, ``(n_feet,)`` in [0, 1)."""
    u = (phase / TWO_PI) % 1.0
    return (u - np.asarray(spec.offsets)) % 1.0


def scheduled_contacts(spec: GaitSpec, phase: float) -> np.ndarray:
    """Which feet the schedule has on the ground at ``phase`` [rad], ``(n_feet,)`` bool."""
    return leg_cycle(spec, phase) < spec.duty


class GaitClock:
    """The running gait clock of a controller.

    Args:
        spec: The gait.
        phase: Start phase [rad].
    """

    def __init__(self, spec: GaitSpec, phase: float = 0.0) -> None:
        self.spec = spec
        self._phase = phase % TWO_PI

    @property
    def phase(self) -> float:
        """Gait phase [rad] in [0, 2 pi); 0 at the touchdown of ``fl``."""
        return self._phase

    def reset(self, phase: float = 0.0) -> None:
        """Restart the clock at ``phase`` [rad]."""
        self._phase = phase % TWO_PI

    def advance(self, dt: float) -> float:
        """Move the clock on by ``dt`` [s]; returns the phase increment [rad]."""
        dphi = TWO_PI * dt / self.spec.period_s
        self._phase = (self._phase + dphi) % TWO_PI
        return dphi

    def contacts(self) -> np.ndarray:
        """Scheduled foot contacts now, ``(n_feet,)`` bool."""
        return scheduled_contacts(self.spec, self._phase)

    def stance_progress(self) -> np.ndarray:
        """Fraction of its stance each leg has done, ``(n_feet,)``; > 1 for legs in swing."""
        return leg_cycle(self.spec, self._phase) / self.spec.duty

    def swing_progress(self) -> np.ndarray:
        """Fraction of its swing each leg has done, ``(n_feet,)`` in [0, 1]; 0 in stance."""
        u = leg_cycle(self.spec, self._phase)
        s = (u - self.spec.duty) / (1.0 - self.spec.duty)
        return np.clip(s, 0.0, 1.0)


class ClockedExpert:
    """What the gait experts share: a gait clock, a velocity command and the heading they
    steer to (subclasses call :meth:`_start` and set ``_heading``)."""

    clock: GaitClock
    dt: float
    lo: np.ndarray
    hi: np.ndarray
    _cmd: np.ndarray
    _cmd_f: np.ndarray
    _heading: float | None

    def _start(self, model: mujoco.MjModel, spec: GaitSpec, control_period_s: float) -> None:
        """The clock of ``spec``, the control period [s] (checked against the model's
        timestep), the actuators' ranges and a zero command (requested and rate-limited)."""
        from sim.env import substeps_for

        substeps_for(model, control_period_s)
        self.dt = control_period_s
        self.clock = GaitClock(spec)
        self.lo = model.actuator_ctrlrange[:, 0].copy()
        self.hi = model.actuator_ctrlrange[:, 1].copy()
        self._cmd = np.zeros(2)  # requested (vx, yaw rate)
        self._cmd_f = np.zeros(2)  # rate-limited command in use

    @property
    def commanded(self) -> tuple[float, float]:
        """The clipped command (forward speed [m/s], yaw rate [rad/s])."""
        return float(self._cmd[0]), float(self._cmd[1])

    @property
    def phase(self) -> float:
        """Gait phase [rad] in [0, 2 pi); 0 at the first foot's touchdown (``fl`` of the
        quadruped, the biped's left foot)."""
        return self.clock.phase

    @property
    def contacts(self) -> np.ndarray:
        """Scheduled foot contacts ``(n_feet,)`` bool, in the gait's foot order."""
        return self.clock.contacts()

    @property
    def gait(self) -> str:
        """Gait name (the style label)."""
        return self.clock.spec.name

    @property
    def heading_ref(self) -> float | None:
        """Heading the expert steers to [rad]: the start yaw plus the integral of the
        rate-limited yaw rate command; None before the first step."""
        return self._heading
