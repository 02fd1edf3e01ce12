"""Phase labels in [rad], ``[0, 2 pi)``, for bipeds, quadrupeds and arm reaches.

- **Biped** (:func:`biped_phase`), from foot contacts as in the original PFNN: phase 0 at each
  left-foot touchdown, pi at each right-foot touchdown, linear in between. Two touchdowns of the
  same foot in a row span a whole cycle. Where nobody steps (standing, before the first and
  after the last touchdown) the phase runs on at a constant rate: that of the neighbouring
  step where there is one, else one cycle per ``standing_period_s``; a gap longer than
  ``max_step_s`` between touchdowns is standing and gets whole extra cycles at about that rate.
- **Quadruped** (:func:`sine_phase`, :func:`quadruped_phase`), the seed work's method: over a
  sliding window of about 1 s, fit ``y = a sin(b x - c) + m x + d`` to foot motion (``x`` in
  frames; labelling uses the left minus the right forepaw height); the fitted sine's argument
  at the window centre gives the phase, its turning points (maxima) the cycle boundaries. The
  fit is exact least squares for ``a, c, m, d`` on a grid of frequencies ``b`` (a 4-column
  linear problem per ``b``, solved for all windows at once), keeping the ``b`` with the least
  residual. Where the fit is unclear (small amplitude or a poor fit) the phase runs on at
  ``1 / standing_period_s``. Contacts, where clear, fix the zero: the lag from the fitted
  turning point to the reference foot's touchdown (left forepaw) depends on the gait's duty
  factor, so it is measured at every touchdown inside a clear fit, interpolated between them and
  smoothed over ``offset_smooth_s``, and subtracted; 0 then falls on touchdowns as for the biped.
  The chained phase never runs backwards. :func:`boundary_agreement` reports how well the cycle
  boundaries agree with touchdowns.
- **Arm / reach** (:func:`reach_phase`): one reach from its start to its goal is one cycle. The
  phase is ``2 pi`` times the reach's progress ``s = 1 - |goal - x| / |goal - x0|``, clipped to
  ``[0, 1)`` and made non-decreasing; it starts at 0 and approaches ``2 pi`` at the goal, where
  the next reach starts again at 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robopfnn.errors import ConfigError
from robopfnn.geometry import TWO_PI
from robopfnn.motion.contacts import onsets
from robopfnn.motion.trajectory import gaussian_smooth


@dataclass(frozen=True)
class PhaseConfig:
    """Phase labelling settings.

    Attributes:
        standing_period_s: Cycle length where there is no stepping [s].
        max_step_s: Longest gap between touchdowns still counted as one step [s].
        window_s: Sine-fit window length [s] (about 1 s in the seed work).
        min_period_s: Shortest cycle the sine fit considers [s].
        max_period_s: Longest cycle the sine fit considers [s].
        n_frequencies: Grid size of the frequency search.
        min_amplitude_m: Smallest sine amplitude counted as cyclic motion [m].
        min_fit_r2: Smallest fraction of the window's variance the sine must explain.
        offset_smooth_s: Gaussian smoothing (sigma) of the touchdown lag of the quadruped
            phase [s]; much longer than a cycle, so single touchdowns stay a real check.
    """

    standing_period_s: float = 1.0
    max_step_s: float = 1.5
    window_s: float = 1.0
    min_period_s: float = 0.25
    max_period_s: float = 2.0
    n_frequencies: int = 64
    min_amplitude_m: float = 0.01
    min_fit_r2: float = 0.5
    offset_smooth_s: float = 1.5

    def __post_init__(self) -> None:
        if not (0 < self.min_period_s < self.max_period_s):
            raise ConfigError("PhaseConfig needs 0 < min_period_s < max_period_s")
        for name in ("standing_period_s", "max_step_s", "window_s"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"PhaseConfig.{name} must be > 0")
        if self.n_frequencies < 2:
            raise ConfigError("PhaseConfig.n_frequencies must be >= 2")


def wrap_phase(p: np.ndarray) -> np.ndarray:
    """Phase modulo 2 pi in ``[0, 2 pi)``; values within 1e-9 below 2 pi (round-off of an
    exact multiple) become 0, so a touchdown frame is the first frame of its cycle."""
    out = np.mod(p, TWO_PI)
    out[out > TWO_PI - 1e-9] = 0.0
    return out


def _interpolate_anchors(
    n_frames: int, frames: np.ndarray, values: np.ndarray, head_rate: float, tail_rate: float
) -> np.ndarray:
    """Unwrapped phase through anchors, extrapolated at the given rates [rad/frame]."""
    t = np.arange(n_frames, dtype=np.float64)
    out = np.interp(t, frames, values)
    before = t < frames[0]
    after = t > frames[-1]
    out[before] = values[0] - head_rate * (frames[0] - t[before])
    out[after] = values[-1] + tail_rate * (t[after] - frames[-1])
    return out


def biped_phase(
    left: np.ndarray, right: np.ndarray, fps: float, config: PhaseConfig | None = None
) -> np.ndarray:
    """Phase ``(F,)`` [rad] from left and right foot contacts ``(F,)`` bool."""
    cfg = config or PhaseConfig()
    n = len(left)
    idle = TWO_PI / (cfg.standing_period_s * fps)
    events = sorted(
        [(int(f), 0.0) for f in onsets(left)] + [(int(f), np.pi) for f in onsets(right)]
    )
    if not events:
        return wrap_phase(np.arange(n) * idle)
    frames = [events[0][0]]
    values = [events[0][1]]
    max_gap = cfg.max_step_s * fps
    for f, target in events[1:]:
        if f == frames[-1]:  # both feet land on the same frame: keep the first
            continue
        delta = (target - values[-1]) % TWO_PI
        if delta < 1e-9:
            delta = TWO_PI
        gap = f - frames[-1]
        if gap > max_gap:  # standing in between: whole cycles at about the idle rate
            delta += TWO_PI * max(0, round((gap * idle - delta) / TWO_PI))
        frames.append(f)
        values.append(values[-1] + delta)
    fr = np.array(frames, dtype=np.float64)
    va = np.array(values)
    rates = np.diff(va) / np.diff(fr) if len(fr) > 1 else np.array([])
    steps = np.diff(fr) <= max_gap if len(fr) > 1 else np.array([], dtype=bool)
    head = float(rates[0]) if len(rates) and steps[0] else idle
    tail = float(rates[-1]) if len(rates) and steps[-1] else idle
    return wrap_phase(_interpolate_anchors(n, fr, va, head, tail))


def contact_phase(contact: np.ndarray, fps: float, config: PhaseConfig | None = None) -> np.ndarray:
    """Phase ``(F,)`` from one foot: 0 at each touchdown, linear to the next."""
    cfg = config or PhaseConfig()
    never = np.zeros_like(contact, dtype=bool)
    return biped_phase(contact, never, fps, cfg)


@dataclass(frozen=True)
class SineFit:
    """Per-frame result of the sliding sine fit (arrays ``(F,)``).

    Attributes:
        phase: Sine argument at the window centre minus pi/2 [rad], ``[0, 2 pi)``: 0 at the
            fitted sine's maxima (turning points).
        rate: Fitted angular frequency ``b`` [rad/frame].
        amplitude: ``a`` [units of the signal].
        r2: Fraction of the window's variance (about its mean) the whole fit explains.
        clear: Where the fit is trusted (amplitude and r2 above the thresholds).
    """

    phase: np.ndarray
    rate: np.ndarray
    amplitude: np.ndarray
    r2: np.ndarray
    clear: np.ndarray


def fit_sine_windows(signal: np.ndarray, fps: float, config: PhaseConfig | None = None) -> SineFit:
    """Least-squares fit of ``a sin(b x - c) + m x + d`` around every frame of ``signal (F,)``."""
    cfg = config or PhaseConfig()
    y = np.asarray(signal, dtype=np.float64)
    n = len(y)
    half = max(2, round(cfg.window_s * fps / 2))
    x = np.arange(-half, half + 1, dtype=np.float64)  # (W,)
    padded = np.concatenate([np.full(half, y[0]), y, np.full(half, y[-1])])
    win = np.lib.stride_tricks.sliding_window_view(padded, len(x))  # (F, W)
    periods = np.geomspace(cfg.min_period_s, cfg.max_period_s, cfg.n_frequencies) * fps
    b = TWO_PI / periods  # (B,)
    # design (B, W, 4): sin(bx), cos(bx), x, 1
    bx = b[:, None] * x[None, :]
    design = np.stack(
        [np.sin(bx), np.cos(bx), np.broadcast_to(x, bx.shape), np.ones_like(bx)], axis=-1
    )
    gram_inv = np.linalg.pinv(np.einsum("bwi,bwj->bij", design, design))  # (B, 4, 4)
    aty = np.einsum("fw,bwi->bfi", win, design)  # (B, F, 4)
    coef = np.einsum("bij,bfj->bfi", gram_inv, aty)
    explained = np.sum(coef * aty, axis=-1)  # (B, F) = |projection|^2
    total = np.sum(win * win, axis=1)  # (F,)
    best = np.argmax(explained, axis=0)  # least residual
    rows = np.arange(n)
    c = coef[best, rows]  # (F, 4)
    s_coef, k_coef = c[:, 0], c[:, 1]
    amplitude = np.hypot(s_coef, k_coef)
    # a sin(bx - c0) = a cos c0 sin bx - a sin c0 cos bx  ->  c0 = atan2(-k, s)
    arg_centre = -np.arctan2(-k_coef, s_coef)
    phase = np.mod(arg_centre - np.pi / 2, TWO_PI)
    var = total - win.sum(axis=1) ** 2 / len(x)
    resid = np.maximum(total - explained[best, rows], 0.0)
    r2 = np.where(var > 1e-12, 1.0 - resid / np.maximum(var, 1e-12), 0.0)
    clear = (amplitude >= cfg.min_amplitude_m) & (r2 >= cfg.min_fit_r2)
    return SineFit(phase=phase, rate=b[best], amplitude=amplitude, r2=r2, clear=clear)


def sine_phase(signal: np.ndarray, fps: float, config: PhaseConfig | None = None) -> SineFit:
    """Monotone phase from the sliding sine fit (see the module docstring).

    The per-window phases are chained frame to frame: the step is the wrapped difference of
    consecutive window phases where both fits are clear (never backwards, at most half a
    cycle), else one cycle per ``standing_period_s``. ``phase`` of the result is this chained
    phase; the other fields are the raw fit.
    """
    cfg = config or PhaseConfig()
    fit = fit_sine_windows(signal, fps, cfg)
    idle = TWO_PI / (cfg.standing_period_s * fps)
    d = np.mod(np.diff(fit.phase), TWO_PI)
    both = fit.clear[1:] & fit.clear[:-1]
    ok = both & (d < np.pi)
    step = np.where(ok, d, np.where(both, fit.rate[1:], idle))
    chained = np.concatenate([[fit.phase[0]], fit.phase[0] + np.cumsum(step)])
    return SineFit(
        phase=np.mod(chained, TWO_PI),
        rate=fit.rate,
        amplitude=fit.amplitude,
        r2=fit.r2,
        clear=fit.clear,
    )


def circular_mean(angles: np.ndarray) -> float:
    """Mean direction [rad] of angles."""
    return float(np.arctan2(np.mean(np.sin(angles)), np.mean(np.cos(angles))))


def quadruped_phase(
    signal: np.ndarray,
    reference_contact: np.ndarray,
    fps: float,
    config: PhaseConfig | None = None,
) -> tuple[np.ndarray, SineFit, np.ndarray]:
    """Sine-fit phase with its zero moved onto the reference foot's touchdowns.

    Args:
        signal: Cyclic foot motion ``(F,)`` [m], e.g. the difference of the forepaw heights.
        reference_contact: Contacts of the reference foot ``(F,)`` bool.
        fps: Frame rate [1/s].
        config: Settings.

    Returns:
        ``(phase (F,), fit, offset (F,))``: the phase, the raw sine fit, and the lag [rad]
        subtracted from the fitted phase at each frame (constant 0 where no touchdown lies in a
        clear fit).
    """
    cfg = config or PhaseConfig()
    fit = sine_phase(signal, fps, cfg)
    n = len(fit.phase)
    touch = onsets(reference_contact)
    touch = touch[fit.clear[touch]] if touch.size else touch
    if touch.size < 2:
        return fit.phase.copy(), fit, np.zeros(n)
    lag = np.unwrap(fit.phase[touch])
    offset = np.interp(np.arange(n), touch, lag)
    offset = gaussian_smooth(offset, cfg.offset_smooth_s * fps)
    raw = np.unwrap(fit.phase) - offset
    steps = np.maximum(np.diff(raw), 0.0)  # never backwards
    chained = np.concatenate([[raw[0]], raw[0] + np.cumsum(steps)])
    return wrap_phase(chained), fit, offset


def cycle_boundaries(phase: np.ndarray) -> np.ndarray:
    """Frames where the phase wraps from near 2 pi back to near 0 (start of a cycle)."""
    d = np.diff(phase)
    return np.flatnonzero(d < -np.pi) + 1


def boundary_agreement(
    boundaries: np.ndarray, events: np.ndarray, tolerance: int
) -> tuple[float, np.ndarray]:
    """Fraction of ``events`` with a boundary within ``tolerance`` frames, and the distances."""
    if events.size == 0:
        return float("nan"), np.zeros(0)
    if boundaries.size == 0:
        return 0.0, np.full(events.shape, np.inf)
    dist = np.min(np.abs(events[:, None] - boundaries[None, :]), axis=1)
    return float(np.mean(dist <= tolerance)), dist


def reach_phase(positions: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """Phase ``(F,)`` of one reach of an end effector ``(F, 3)`` towards ``goal (3,)``."""
    positions = np.asarray(positions, dtype=np.float64)
    start = np.linalg.norm(goal - positions[0])
    if start < 1e-12:
        return np.zeros(len(positions))
    progress = 1.0 - np.linalg.norm(goal - positions, axis=1) / start
    progress = np.maximum.accumulate(np.clip(progress, 0.0, 1.0 - 1e-9))
    return TWO_PI * progress
