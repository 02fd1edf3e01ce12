"""``robopfnn label`` and ``robopfnn dataset``: mocap to labelled clips to training data."""

from __future__ import annotations

import argparse
import json
import logging
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from robopfnn.cli._common import layout_lines, notice
from robopfnn.cli._paths import in_file, in_path, out_dir, out_file
from robopfnn.errors import ConfigError, RobopfnnError
from robopfnn.params import add_flags, bounded, check_fields, param

log = logging.getLogger(__name__)

MAX_FPS = 480.0
"""Highest resampling rate [frames/s]: 4x the 120 fps of fast mocap; a clip's memory grows
with it (``label --fps 1e6`` would need tens of GB)."""


@dataclass(frozen=True)
class LabelOptions:
    """The flags of ``robopfnn label`` (passed on to :class:`robopfnn.motion.labelling.LabelConfig`
    and :func:`robopfnn.motion.clip.resample`)."""

    skeleton: Literal["auto", "biped", "quadruped"] = param(
        "auto", "skeleton kind; auto guesses it from the body's proportions"
    )
    scale: float = param(0.01, "file units to metres (cm: 0.01)", gt=0, le=1000)
    fps: float | None = param(None, "resample clips to this rate [frames/s]", gt=0, le=MAX_FPS)
    plots: bool = param(True, "write a PNG of contacts, phase and speed per clip")

    def __post_init__(self) -> None:
        check_fields(self, "label")


@dataclass(frozen=True)
class DatasetOptions:
    """The flags of ``robopfnn dataset`` (passed on to
    :class:`robopfnn.motion.features.FeatureConfig`)."""

    fps: float | None = param(
        None, "resample all clips to this rate [frames/s]", gt=0, le=MAX_FPS
    )
    mirror: bool = param(False, "add left/right mirrored copies")
    labels: str | None = param(None, "comma-separated label kinds (default: all shared)")
    robot: str | None = param(None, "name stored in the dataset (default mocap-<kind>)")
    samples: int = param(12, "trajectory samples", ge=2, le=120)
    unset_labels: str | None = param(
        None, "KIND:SHARE[,...]: that share of rows without a name of that label kind (a "
        "character then also moves with none asked for, e.g. style:0.3)"
    )

    def __post_init__(self) -> None:
        check_fields(self, "dataset")
        unset_shares(self.unset_labels)


def unset_shares(text: str | None) -> tuple[tuple[str, float], ...]:
    """``"style:0.3,gait:0.1"`` as ``(("style", 0.3), ("gait", 0.1))``; ConfigError if bad."""
    out = []
    for part in (text or "").split(","):
        if not part.strip():
            continue
        kind, _, share = part.partition(":")
        try:
            value = float(share)
        except ValueError:
            raise ConfigError(f"--unset-labels {part!r}: expected KIND:SHARE") from None
        if not kind.strip() or not 0 <= value < 1:
            raise ConfigError(f"--unset-labels {part!r}: expected KIND:SHARE, SHARE in [0, 1)")
        out.append((kind.strip(), value))
    return tuple(out)


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``label`` and ``dataset`` subcommands."""
    p = sub.add_parser(
        "label",
        help="label BVH mocap (contacts, phase, gait/style) into clip files",
        description="Label a BVH file or every *.bvh in a folder: writes CLIPS_DIR/<name>.npz, "
        "a PNG of contacts, phase and speed per clip, and CLIPS_DIR/summary.json. Files that "
        "cannot be labelled are skipped with a notice on stderr; exit code 1 if some were, 2 "
        "if all were.",
    )
    p.add_argument("input", type=in_path(), metavar="BVH_OR_DIR")
    p.add_argument("-o", "--output", type=out_dir(), required=True, metavar="CLIPS_DIR")
    add_flags(p, LabelOptions)
    p.set_defaults(func=_label)

    d = sub.add_parser(
        "dataset",
        help="turn labelled clips into a PFNN training dataset (.npz)",
        description="Build (X, Y, P) from every clip *.npz in CLIPS_DIR and print its layout.",
    )
    d.add_argument("input", type=in_path(), metavar="CLIPS_DIR")
    d.add_argument("-o", "--output", type=out_file(".npz"), required=True, metavar="DATA.npz")
    add_flags(d, DatasetOptions)
    d.set_defaults(func=_dataset)
    _register_tune(sub)


def _register_tune(sub: argparse._SubParsersAction) -> None:
    t = sub.add_parser(
        "tune-character",
        help="choose a mocap character's runtime settings on validation timelines",
        description="Run the character of MODEL over seeded random command timelines for each "
        "share of its predicted pose fed back (joint_smooth 0.1, 0.2, 0.3, 0.5), keep the one "
        "with the fewest diverged runs and then the lowest speed error, and write the model "
        "with it as the character's default to OUTPUT.",
    )
    t.add_argument("model", type=in_file(), metavar="MODEL")
    t.add_argument("-o", "--output", type=out_file(".npz"), required=True, metavar="OUT.npz")
    t.add_argument("--timelines", type=bounded(int, ge=1, le=1000), default=10,
                   help="validation timelines per candidate [10]")  # fmt: skip
    t.add_argument("--seed", type=bounded(int, ge=0, le=2**32 - 1), default=900_000,
                   help="first timeline seed [900000]")  # fmt: skip
    t.set_defaults(func=_tune)


def _tune(args: argparse.Namespace) -> int:
    import json

    from robopfnn.motion.character_tune import tune_runtime, with_runtime
    from robopfnn.pfnn.modelfile import load_model, save_model

    model = load_model(args.model)
    seeds = range(args.seed, args.seed + args.timelines)
    best, rows = tune_runtime(model, seeds)
    for r in rows:
        print(json.dumps(r))
    note = f"tune-character: {args.timelines} random timelines from seed {args.seed}"
    path = save_model(with_runtime(model, best, note), args.output)
    print(f"wrote {path}: runtime {best}")
    return 0


def _files(root: Path, pattern: str, what: str) -> list[Path]:
    if root.is_file():
        return [root]
    if not root.is_dir():
        raise ConfigError(f"{root}: no such file or folder")
    files = sorted(root.glob(pattern))
    if not files:
        raise ConfigError(f"{root}: no {what} ({pattern}) in this folder")
    return files


def _label(args: argparse.Namespace) -> int:
    import numpy as np
    from tqdm import tqdm

    from robopfnn.motion.clip import save_clip
    from robopfnn.motion.clip_plot import plot_clip
    from robopfnn.motion.labelling import LabelConfig
    from robopfnn.motion.phase_label import cycle_boundaries
    from robopfnn.params import from_args

    opts: LabelOptions = from_args(LabelOptions, args)
    cfg = LabelConfig(scale=opts.scale, skeleton=opts.skeleton)
    files = _files(args.input, "*.bvh", "BVH files")
    out: Path = args.output
    summary: dict[str, Any] = {"clips": [], "failed": []}
    for f in tqdm(files, desc="label", unit="clip", disable=len(files) == 1):
        try:
            clip = _label_one(f, cfg, opts)
        except RobopfnnError as exc:
            if len(files) == 1:  # one file: its error is the command's, and nothing is written
                raise
            tqdm.write(f"robopfnn label: skipping {f}: {exc}", file=sys.stderr)
            summary["failed"].append({"file": str(f), "error": str(exc)})
            continue
        out.mkdir(parents=True, exist_ok=True)
        path = save_clip(clip, out / f"{f.stem}.npz")
        if opts.plots:
            plot_clip(clip, out / f"{f.stem}.png")
        cyc = np.diff(cycle_boundaries(clip.phase)) / clip.fps
        summary["clips"].append(
            {
                "clip": path.name,
                "source": str(f),
                "skeleton": clip.skeleton,
                "frames": clip.n_frames,
                "fps": clip.fps,
                "median_cycle_s": float(np.median(cyc)) if cyc.size else None,
                "contact_fraction": clip.contacts.mean(axis=0).round(3).tolist(),
                "labels": {
                    k: clip.label_names[k][int(np.bincount(v).argmax())]
                    for k, v in clip.labels.items()
                },
            }
        )
    n_ok, n_bad = len(summary["clips"]), len(summary["failed"])
    if not n_ok:
        raise ConfigError(f"{args.input}: none of the {n_bad} BVH files could be labelled")
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    print(f"labelled {n_ok} clip(s) into {out}" + (f"; {n_bad} skipped" if n_bad else ""))
    return 0 if not n_bad else 1


def _label_one(path: Path, cfg: Any, opts: LabelOptions) -> Any:
    """The labelled (and resampled) clip of one BVH file; an explicit ``--skeleton`` must
    agree with the file's proportions (:func:`robopfnn.motion.labelling.guess_skeleton`)."""
    from robopfnn.motion.bvh import read_bvh
    from robopfnn.motion.clip import resample
    from robopfnn.motion.labelling import guess_skeleton, label_bvh, root_index, skeleton_points

    bvh = read_bvh(path)
    if opts.skeleton != "auto":
        names, parents, pos, _ = skeleton_points(bvh, opts.scale)
        guess = guess_skeleton(names, parents, pos, root_index(names, parents))
        if guess != opts.skeleton:
            raise ConfigError(
                f"{path}: --skeleton {opts.skeleton} contradicts the file, whose proportions "
                f"(torso against leg) are a {guess}'s; give --skeleton {guess} or auto"
            )
    clip = label_bvh(bvh, cfg, source=path)
    return clip if opts.fps is None else resample(clip, opts.fps)


def _not_a_robot(name: str | None) -> None:
    """Refuse to name a clip dataset after a robot: its model would be no controller of it."""
    from sim.registry import task_names

    if name in task_names():
        raise ConfigError(
            f"--robot {name}: a dataset of clips (mocap, or a robot's motion from `replay -o`) "
            "trains a character of the clips' skeleton, not a controller of the robot (that is "
            "`datagen`); drop --robot and run the model with `play --character human|dog "
            "--model MODEL`"
        )


def _dataset(args: argparse.Namespace) -> int:
    from robopfnn.motion.clip import load_clip
    from robopfnn.motion.features import FeatureConfig, build_dataset
    from robopfnn.params import from_args

    opts: DatasetOptions = from_args(DatasetOptions, args)
    _not_a_robot(opts.robot)
    files = [p for p in _files(args.input, "*.npz", "clip files") if p.name != "summary.json"]
    clips, failed = [], []
    for f in files:
        try:
            clips.append(load_clip(f))
        except RobopfnnError as exc:
            if len(files) == 1:
                raise
            notice("dataset", f"skipping {f}: {exc}")
            failed.append(str(f))
    if not clips:
        raise ConfigError(f"{args.input}: no readable clip files")
    # keep the skeleton most clips share; report the others instead of failing
    key = max({c.joint_names for c in clips}, key=lambda k: sum(c.joint_names == k for c in clips))
    odd = [c for c in clips if c.joint_names != key]
    for c in odd:
        notice("dataset", f"skipping {c.source}: a different skeleton than the majority")
        failed.append(c.source)
    clips = [c for c in clips if c.joint_names == key]
    kinds = tuple(k for k in opts.labels.split(",") if k) if opts.labels else None
    cfg = FeatureConfig(
        n_samples=opts.samples,
        label_kinds=kinds,
        fps=opts.fps,
        mirror=opts.mirror,
        robot=opts.robot,
        unset_labels=unset_shares(opts.unset_labels),
    )
    ds = build_dataset(clips, cfg)
    path = ds.save(args.output)
    print(f"wrote {path}: X {ds.X.shape}, Y {ds.Y.shape}, P {ds.P.shape} from {len(clips)} clip(s)")
    for side, layout in (("input", ds.input_layout), ("output", ds.output_layout)):
        print("\n".join(layout_lines(side, layout)))
    if failed:
        print(f"{len(failed)} file(s) skipped")
    return 0 if not failed else 1
