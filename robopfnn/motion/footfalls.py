"""A quadruped's gait from its footfalls: walk, pace, trot, canter; idle and sit from the body.

Unlabelled quadruped mocap (the shared dog) has no gait names, and speed alone mixes them: the
dog trots and canters at overlapping speeds. The footfall pattern tells them apart (Hildebrand's
gait diagrams): over each stride of the left forepaw, from one of its touchdowns to the next,
each other paw's touchdown is placed as a share of the stride, its **lag** ``[0, 1)``. In the
order (right fore, left hind, right hind), the symmetric gaits' lags are

- **trot** ``(0.5, 0.5, 0.0)``: diagonal pairs land together;
- **pace** ``(0.5, 0.0, 0.5)``: lateral pairs land together;
- **walk** ``(0.5, 0.75, 0.25)`` (lateral sequence: left hind, left fore, right hind, right
  fore, a quarter apart) or ``(0.5, 0.25, 0.75)`` (diagonal sequence);

and a **canter** (or gallop) is asymmetric: the forepaws do not land half a stride apart
(``|lag_rf - 0.5| > asymmetry``). A symmetric stride takes the template nearest to its lags
(circular distance, the largest over the three paws); its ``template_distance`` says how well
it fits. A stride that is too long, or where a paw does not land, is no stride.

Frames outside any stride: **sit** where the hips stand lower than ``sit_height`` of the clip's
standing height (the median hip height over frames where all four paws are down and the body
is still) and the body is still, else **idle** where the smoothed speed is under
``idle_speed_mps``, else the nearest stride's gait within ``fill_s``, else walk. Runs shorter
than ``min_run_s`` merge into their neighbours. "Sit" covers lying down too.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robopfnn.errors import ConfigError
from robopfnn.motion.contacts import onsets
from robopfnn.motion.trajectory import gaussian_smooth

FOOTFALL_GAITS = ("idle", "sit", "walk", "pace", "trot", "canter")
"""The gait names :func:`footfall_gait` gives, in its label order."""
TEMPLATES = {
    "trot": ((0.5, 0.5, 0.0),),
    "pace": ((0.5, 0.0, 0.5),),
    "walk": ((0.5, 0.75, 0.25), (0.5, 0.25, 0.75)),
}
"""Touchdown lags (right fore, left hind, right hind) of the symmetric gaits [stride]."""


@dataclass(frozen=True)
class FootfallConfig:
    """Settings of :func:`footfall_gait`.

    Attributes:
        asymmetry: Largest ``|lag_rf - 0.5|`` of a symmetric stride [stride].
        max_stride_s: Longest stride [s]; a longer gap between touchdowns is no stride.
        idle_speed_mps: Smoothed speed under which a frame outside strides is idle [m/s].
        sit_height: Share of the standing hip height under which a still body sits [-].
        fill_s: How far a stride's gait reaches into unlabelled moving frames [s].
        min_run_s: Gait runs shorter than this merge into their neighbours [s].
        smooth_s: Gaussian smoothing of speed and hip height, sigma [s].
    """

    asymmetry: float = 0.15
    max_stride_s: float = 1.5
    idle_speed_mps: float = 0.25
    sit_height: float = 0.75
    fill_s: float = 0.5
    min_run_s: float = 0.4
    smooth_s: float = 0.25

    def __post_init__(self) -> None:
        if not 0 < self.asymmetry < 0.5:
            raise ConfigError("FootfallConfig.asymmetry must lie in (0, 0.5)")
        if not 0 < self.sit_height < 1:
            raise ConfigError("FootfallConfig.sit_height must lie in (0, 1)")
        for name in ("max_stride_s", "idle_speed_mps", "fill_s", "min_run_s", "smooth_s"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"FootfallConfig.{name} must be > 0")


@dataclass(frozen=True)
class Stride:
    """One stride of the left forepaw: frames ``[start, stop)``, the other paws' lags, the
    gait it was given and how far its lags lie from that gait's template (symmetric gaits;
    for a canter its forepaws' asymmetry)."""

    start: int
    stop: int
    lags: tuple[float, float, float]
    gait: str
    template_distance: float


def _circ(a: np.ndarray | float, b: np.ndarray | float) -> np.ndarray:
    d = np.abs(np.asarray(a) - np.asarray(b)) % 1.0
    return np.minimum(d, 1.0 - d)


def classify_lags(lags: tuple[float, float, float], cfg: FootfallConfig) -> tuple[str, float]:
    """The gait of one stride's lags (right fore, left hind, right hind) and its distance
    from the template (see the module docstring)."""
    asym = float(_circ(lags[0], 0.5))
    if asym > cfg.asymmetry:
        return "canter", asym
    best, dist = "walk", np.inf
    for gait, templates in TEMPLATES.items():
        for t in templates:
            d = float(_circ(np.asarray(lags), np.asarray(t)).max())
            if d < dist:
                best, dist = gait, d
    return best, dist


def strides(contacts: np.ndarray, fps: float, cfg: FootfallConfig | None = None) -> list[Stride]:
    """The left forepaw's strides of ``contacts`` ``(F, 4)`` (left fore, right fore, left
    hind, right hind), each classified."""
    cfg = cfg or FootfallConfig()
    c = np.asarray(contacts, dtype=bool)
    if c.ndim != 2 or c.shape[1] != 4:
        raise ConfigError(f"footfalls need contacts (F, 4), got {c.shape}")
    touch = [onsets(c[:, k]) for k in range(4)]
    out = []
    longest = cfg.max_stride_s * fps
    for a, b in zip(touch[0][:-1], touch[0][1:], strict=True):
        if b - a > longest:
            continue
        lags = []
        for k in (1, 2, 3):
            inside = touch[k][(touch[k] >= a) & (touch[k] < b)]
            if inside.size != 1:
                break
            lags.append(float((inside[0] - a) / (b - a)))
        if len(lags) == 3:
            lag3 = (lags[0], lags[1], lags[2])
            gait, dist = classify_lags(lag3, cfg)
            out.append(Stride(int(a), int(b), lag3, gait, dist))
    return out


def footfall_gait(
    contacts: np.ndarray,
    speed: np.ndarray,
    hip_height: np.ndarray,
    fps: float,
    cfg: FootfallConfig | None = None,
) -> tuple[np.ndarray, tuple[str, ...], list[Stride]]:
    """Gait ids ``(F,)`` into :data:`FOOTFALL_GAITS`, the names, and the strides they came from.

    Args:
        contacts: ``(F, 4)`` bool, paws in the order left fore, right fore, left hind, right
            hind.
        speed: Horizontal root speed ``(F,)`` [m/s].
        hip_height: Height of the hips over the floor ``(F,)`` [m].
        fps: Frames per second.
        cfg: Settings.
    """
    cfg = cfg or FootfallConfig()
    n = len(speed)
    if len(contacts) != n or len(hip_height) != n:
        raise ConfigError("contacts, speed and hip height need one row a frame")
    names = FOOTFALL_GAITS
    ids = np.full(n, -1, dtype=np.int64)
    found = strides(contacts, fps, cfg)
    for s in found:
        ids[s.start : s.stop] = names.index(s.gait)
    sigma = cfg.smooth_s * fps
    v = gaussian_smooth(np.asarray(speed, dtype=np.float64), sigma)
    h = gaussian_smooth(np.asarray(hip_height, dtype=np.float64), sigma)
    still = v < cfg.idle_speed_mps
    standing = still & np.all(np.asarray(contacts, dtype=bool), axis=1)
    stand_h = float(np.median(h[standing])) if standing.any() else float(np.median(h))
    free = ids < 0
    ids[free & still] = names.index("idle")
    ids[free & still & (h < cfg.sit_height * stand_h)] = names.index("sit")
    _fill(ids, round(cfg.fill_s * fps), names.index("walk"))
    return _merge_short(ids, max(1, round(cfg.min_run_s * fps))), names, found


def _fill(ids: np.ndarray, reach: int, default: int) -> None:
    """Unlabelled frames take the nearest labelled frame's gait within ``reach`` frames, else
    ``default`` (in place)."""
    known = np.flatnonzero(ids >= 0)
    todo = np.flatnonzero(ids < 0)
    if not todo.size:
        return
    if not known.size:
        ids[todo] = default
        return
    at = np.clip(np.searchsorted(known, todo), 1, len(known)) - 1
    nxt = np.minimum(at + 1, len(known) - 1)
    near = np.where(np.abs(known[nxt] - todo) < np.abs(known[at] - todo), known[nxt], known[at])
    ids[todo] = np.where(np.abs(near - todo) <= reach, ids[near], default)


def _merge_short(ids: np.ndarray, min_len: int) -> np.ndarray:
    """Runs shorter than ``min_len`` frames take the longer of their neighbours' gaits."""
    out = ids.copy()
    while True:
        change = np.flatnonzero(np.diff(out)) + 1
        starts, ends = np.r_[0, change], np.r_[change, len(out)]
        lengths = ends - starts
        short = [i for i in np.argsort(lengths) if lengths[i] < min_len and len(starts) > 1]
        if not short:
            return out
        i = short[0]
        left = lengths[i - 1] if i > 0 else -1
        right = lengths[i + 1] if i + 1 < len(starts) else -1
        j = i - 1 if left >= right else i + 1
        out[starts[i] : ends[i]] = out[starts[j]]
