"""``robopfnn train``, ``ensemble``, ``export`` and ``inspect``: the PFNN commands.

``train`` exposes every :class:`robopfnn.pfnn.training.TrainConfig` field as a flag and runs under
``torchrun`` unchanged (rank 0 writes the outputs).
"""

from __future__ import annotations

import argparse
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from robopfnn.cli._common import layout_lines
from robopfnn.cli._paths import check_output_dir, in_file, model_file, out_dir, out_file
from robopfnn.errors import ConfigError
from robopfnn.params import check_fields, param

CORES = os.cpu_count() or 1
"""CPU cores of this machine; more torch threads than cores only slow training down."""

CHECKPOINT = "checkpoint.pt"
"""The checkpoint's name in the run folder (robopfnn.pfnn.training writes it)."""


@dataclass(frozen=True)
class TrainRunOptions:
    """The flags of ``robopfnn train`` beyond :class:`robopfnn.pfnn.train_config.TrainConfig`."""

    threads: int = param(0, "torch CPU threads (0: torch's default)", ge=0, le=CORES)
    resume: bool = param(False, "continue from the run folder's checkpoint (it must exist)")

    def __post_init__(self) -> None:
        check_fields(self, "train")


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``train``, ``ensemble``, ``export`` and ``inspect`` subcommands."""
    _register_train(sub)
    _register_model_tools(sub)


def _register_train(sub: argparse._SubParsersAction) -> None:
    from robopfnn.params import add_flags
    from robopfnn.pfnn.train_config import TrainConfig

    p = sub.add_parser(
        "train",
        help="train a PFNN on a dataset .npz",
        description="Train a PFNN on a robopfnn dataset; writes the model file, and a run "
        "directory with checkpoint.pt, history.json, loss_curve.png and config.json.",
    )
    p.add_argument(
        "data", type=in_file(), help="dataset .npz (robopfnn dataset / datagen output)"
    )
    p.add_argument(
        "-o", "--output", type=out_file(".npz", beside=(".config.json",)), required=True,
        help="model file to write (.npz); MODEL.config.json goes beside it",
    )  # fmt: skip
    p.add_argument(
        "--run-dir", type=out_dir(), default=None, help="checkpoints and logs (default: MODEL_run/)"
    )
    p.add_argument(
        "--init", type=model_file("arm"), default=None, metavar="MODEL",
        help="fine-tune: start from this model's weights and normalisation (a model file or a "
        "robot's name for its shipped model); same robot, layouts and --hidden",
    )  # fmt: skip
    add_flags(p, TrainRunOptions)
    add_flags(p, TrainConfig)
    p.set_defaults(func=_train)


def _register_model_tools(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "ensemble",
        help="average several trained PFNNs into one model file",
        description="Write one PFNN whose output is the mean of the given models' outputs "
        "(same robot, joints and layouts): their layers stacked, block-diagonal in the middle "
        "(robopfnn.pfnn.ensemble). It runs on the same runtime; width and cost add up.",
    )
    p.add_argument("models", type=in_file(), nargs="+", help="model files (.npz), two or more")
    p.add_argument(
        "-o", "--output", type=out_file(".npz"), required=True, help="model file to write (.npz)"
    )
    p.set_defaults(func=_ensemble)

    p = sub.add_parser(
        "export",
        help="export a model to the original PFNN demo's weight files",
        description="Write W0_000.bin ... b2_049.bin, Xmean/Xstd/Ymean/Ystd.bin (raw "
        "little-endian float32, 50 phases) and robopfnn.json into DIR.",
    )
    p.add_argument("model", type=model_file("arm"),
                   help="model file (.npz), or a robot's name for its shipped model ('default': "
                   "the arm's)")
    p.add_argument("--format", choices=["pfnn-bin"], required=True, help="output format")
    p.add_argument("dir", type=out_dir(), help="output directory")
    p.set_defaults(func=_export)

    p = sub.add_parser(
        "inspect",
        help="describe a model file",
        description="Print sizes, feature layouts, robot and joints, and the training summary "
        "of a model file, and run it once with the numpy runtime.",
    )
    p.add_argument("model", type=model_file("arm"),
                   help="model file (.npz), or a robot's name for its shipped model ('default': "
                   "the arm's)")
    p.add_argument("--json", action="store_true", help="print the header as JSON")
    p.set_defaults(func=_inspect)


def _train(args: argparse.Namespace) -> int:
    from robopfnn.params import from_args
    from robopfnn.pfnn.train_config import TrainConfig

    config = from_args(TrainConfig, args)
    opts: TrainRunOptions = from_args(TrainRunOptions, args)
    out: Path = args.output
    run_dir = check_output_dir(args.run_dir or out.with_name(out.stem + "_run"))
    if opts.resume and not (run_dir / CHECKPOINT).is_file():
        raise ConfigError(f"--resume: there is no checkpoint {run_dir / CHECKPOINT} to resume")

    import torch

    from robopfnn.dataset import Dataset
    from robopfnn.pfnn.modelfile import load_model, save_model
    from robopfnn.pfnn.training import train

    if opts.threads:
        torch.set_num_threads(opts.threads)
    dataset = Dataset.load(args.data)
    init = None if args.init is None else load_model(args.init)
    model = train(dataset, config, run_dir, resume=opts.resume, init=init)
    if int(os.environ.get("RANK", "0")) == 0:
        save_model(model, out)
        out.with_name(out.stem + ".config.json").write_text(
            json.dumps(model.train_config, indent=1, sort_keys=True)
        )
        s = model.train_config
        print(
            f"wrote {out} ({model.nx}-{model.hidden}-{model.hidden}-{model.ny}, "
            f"{s['epochs_run']} epochs, best epoch {s['best_epoch']}, "
            f"best {'val' if s['n_val'] else 'train'} mse {s['best_score']:.5g}, "
            f"kept epoch {s['selected_epoch']}); run dir {run_dir}"
        )
    return 0


def _ensemble(args: argparse.Namespace) -> int:
    from robopfnn.pfnn.ensemble import average_models
    from robopfnn.pfnn.modelfile import load_model, save_model

    if len(args.models) < 2:
        raise ConfigError(f"give two or more model files to average, got {len(args.models)}")
    model = average_models([load_model(p) for p in args.models])
    save_model(model, args.output)
    widths = "+".join(str(e["hidden"]) for e in model.train_config["ensemble"])
    size_mb = args.output.stat().st_size / 1e6
    print(
        f"wrote {args.output}: mean of {len(args.models)} models, {model.nx}-{model.hidden}"
        f"({widths})-{model.hidden}-{model.ny}, {size_mb:.1f} MB"
    )
    return 0


def _export(args: argparse.Namespace) -> int:
    from robopfnn.pfnn.modelfile import load_model
    from robopfnn.pfnn.pfnn_bin import export_pfnn_bin

    model = load_model(args.model)
    files = export_pfnn_bin(model, args.dir)
    print(f"wrote {len(files)} files to {args.dir}")
    return 0


def _inspect(args: argparse.Namespace) -> int:
    import numpy as np

    from robopfnn.pfnn.modelfile import load_model, model_header
    from robopfnn.pfnn.runtime import PFNNRuntime

    model = load_model(args.model)
    header = model_header(model)
    if args.json:
        print(json.dumps(header, indent=1, sort_keys=True))
        return 0
    lines = [
        f"{args.model}: robopfnn PFNN, format version {header['format_version']}",
        f"  network   {model.nx} -> {model.hidden} -> {model.hidden} -> {model.ny}, "
        f"4 control points, {model.n_parameters:,} parameters",
        f"  robot     {model.robot}, control period {model.control_period_s * 1000:g} ms",
        f"  joints    {', '.join(model.joint_names) or '(none)'}",
    ]
    lines += layout_lines("input", model.input_layout, "  ")
    lines += layout_lines("output", model.output_layout, "  ")
    tc: dict[str, Any] = model.train_config
    if "ensemble" in tc:
        members = tc["ensemble"]
        lines.append(
            f"  ensemble  mean of {len(members)} PFNNs, hidden widths "
            + ", ".join(str(m.get("hidden")) for m in members)
        )
    elif tc:
        cfg = tc.get("config", {})
        lines.append(
            f"  training  {tc.get('epochs_run')} epochs on {tc.get('n_train')} rows "
            f"(+{tc.get('n_val')} validation), best epoch {tc.get('best_epoch')}, "
            f"best mse {tc.get('best_score')}, device {tc.get('device')} x{tc.get('world_size')}"
        )
        lines.append("  config    " + ", ".join(f"{k}={v}" for k, v in cfg.items()))
    lines.append(f"  data hash {model.data_hash or '(unknown)'}")
    rt = PFNNRuntime(model, "cubic")
    y = rt(model.Xmean, 0.0)
    ok = "finite" if np.all(np.isfinite(y)) else "NOT FINITE"
    lines.append(
        f"  runtime   numpy cubic on the mean input at phase 0: {y.shape[0]} outputs, {ok}"
    )
    print("\n".join(lines))
    return 0
