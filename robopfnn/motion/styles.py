"""Style and gait labels: Bandai-Namco names and sidecars, a speed heuristic, one-hot.

Bandai-Namco-Research-Motiondataset-1 and -2 name clips ``dataset-N_{content}_{style}_{id}.bvh``
and ship a sidecar ``{"content": i, "style": j}`` per clip, indexing the lines of
``cfg/content_label.txt`` and ``cfg/style_label.txt`` (each line ``dataset-N_<name>``).
:func:`bandai_labels` reads both and refuses a clip whose name and sidecar disagree.

Unlabelled data (the dog) gets a **gait** from the smoothed horizontal root speed
(:func:`speed_gait`): idle / walk / run for bipeds, idle / walk / trot / run for quadrupeds;
the thresholds of :class:`GaitConfig` suit the shared data (adult human; a dog with its hips
about 0.47 m high) and are meant to be changed for other bodies.
"""

from __future__ import annotations

import itertools
import json
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from robopfnn.errors import ConfigError, FileFormatError
from robopfnn.motion.contacts import remove_short_runs
from robopfnn.motion.trajectory import gaussian_smooth

BIPED_GAITS = ("idle", "walk", "run")
QUADRUPED_GAITS = ("idle", "walk", "trot", "run")
_BANDAI = re.compile(
    r"^dataset-(?P<set>\d+)_(?P<content>[a-z-]+)_(?P<style>[a-z-]+)_(?P<id>\d+)$"
)
_BANDAI_PREFIX = re.compile(r"^dataset-\d+_")


@dataclass(frozen=True)
class GaitConfig:
    """Speed thresholds [m/s] between consecutive gaits, and smoothing.

    Attributes:
        biped: Upper speed of idle and walk for bipeds (above: run).
        quadruped: Upper speed of idle, walk and trot for quadrupeds (above: run).
        smooth_s: Gaussian smoothing of the speed, sigma [s].
        min_run_s: Gait runs shorter than this merge into their neighbours [s].
    """

    biped: tuple[float, ...] = (0.25, 1.9)
    quadruped: tuple[float, ...] = (0.25, 1.4, 3.0)
    smooth_s: float = 0.25
    min_run_s: float = 0.4

    def __post_init__(self) -> None:
        for name, n in (("biped", len(BIPED_GAITS)), ("quadruped", len(QUADRUPED_GAITS))):
            th = getattr(self, name)
            if len(th) != n - 1 or any(b <= a for a, b in itertools.pairwise(th)):
                raise ConfigError(f"GaitConfig.{name} needs {n - 1} increasing thresholds")


def read_label_file(path: Path) -> tuple[str, ...]:
    """Names in a Bandai ``cfg/*_label.txt``, without the ``dataset-N_`` prefix."""
    try:
        lines = path.read_text().splitlines()
    except OSError as exc:
        raise FileFormatError(f"{path}: cannot read label names ({exc})") from exc
    names = tuple(_BANDAI_PREFIX.sub("", ln.strip()) for ln in lines if ln.strip())
    if not names:
        raise FileFormatError(f"{path}: no label names")
    return names


@dataclass(frozen=True)
class BandaiLabels:
    """Content and style of one Bandai clip, with the full vocabularies."""

    content: str
    style: str
    contents: tuple[str, ...]
    styles: tuple[str, ...]


def bandai_labels(bvh_path: str | Path, cfg_dir: str | Path | None = None) -> BandaiLabels | None:
    """Labels of a Bandai clip from its file name and sidecar, or ``None`` if it is not one.

    Args:
        bvh_path: The ``.bvh`` file; its sidecar is the same path with ``.json``.
        cfg_dir: Folder with ``content_label.txt`` and ``style_label.txt``; default
            ``<clip folder>/../cfg``.
    """
    bvh_path = Path(bvh_path)
    m = _BANDAI.match(bvh_path.stem)
    if m is None:
        return None
    cfg = Path(cfg_dir) if cfg_dir is not None else bvh_path.parent.parent / "cfg"
    contents = read_label_file(cfg / "content_label.txt")
    styles = read_label_file(cfg / "style_label.txt")
    content, style = m["content"], m["style"]
    for name, vocab, what in ((content, contents, "content"), (style, styles, "style")):
        if name not in vocab:
            raise FileFormatError(f"{bvh_path}: {what} {name!r} is not in {cfg}")
    sidecar = bvh_path.with_suffix(".json")
    if sidecar.is_file():
        try:
            data = json.loads(sidecar.read_text())
            ci, si = int(data["content"]), int(data["style"])
        except (OSError, ValueError, KeyError, TypeError) as exc:
            msg = f"{sidecar}: expected {{'content': i, 'style': j}} ({exc})"
            raise FileFormatError(msg) from exc
        if not (0 <= ci < len(contents) and 0 <= si < len(styles)):
            raise FileFormatError(f"{sidecar}: label index out of range")
        if (contents[ci], styles[si]) != (content, style):
            raise FileFormatError(
                f"{sidecar}: says {contents[ci]}/{styles[si]} but the file name says "
                f"{content}/{style}"
            )
    return BandaiLabels(content, style, contents, styles)


def speed_gait(
    speed: np.ndarray, fps: float, skeleton: str, config: GaitConfig | None = None
) -> tuple[np.ndarray, tuple[str, ...]]:
    """Gait label per frame from horizontal root speed ``(F,)`` [m/s].

    Returns ``(ids (F,) int, names)``.
    """
    cfg = config or GaitConfig()
    names: tuple[str, ...]
    if skeleton == "quadruped":
        names, th = QUADRUPED_GAITS, cfg.quadruped
    elif skeleton == "biped":
        names, th = BIPED_GAITS, cfg.biped
    else:
        raise ConfigError(f"no gaits for skeleton {skeleton!r}")
    smooth = gaussian_smooth(np.asarray(speed, dtype=np.float64), cfg.smooth_s * fps)
    ids = np.searchsorted(np.asarray(th), smooth, side="right")
    min_len = max(1, round(cfg.min_run_s * fps))
    # merge short runs: for each gait boundary level, treat "at least level k" as a flag
    for k in range(1, len(names)):
        flag = remove_short_runs(ids >= k, min_len)
        ids = np.where(flag, np.maximum(ids, k), np.minimum(ids, k - 1))
    return ids.astype(np.int64), names


def one_hot(ids: np.ndarray, n: int) -> np.ndarray:
    """One-hot rows ``(F, n)`` float32 of integer labels ``(F,)`` in ``[0, n)``."""
    ids = np.asarray(ids, dtype=np.int64)
    if ids.size and (ids.min() < 0 or ids.max() >= n):
        raise ConfigError(f"labels must lie in [0, {n}), got {ids.min()}..{ids.max()}")
    out = np.zeros((len(ids), n), dtype=np.float32)
    out[np.arange(len(ids)), ids] = 1.0
    return out
