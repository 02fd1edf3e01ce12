"""Train a PFNN on a :class:`robopfnn.dataset.Dataset` (torch; CPU, CUDA, or many under torchrun).

The recipe of Holden et al. 2017 with the optimiser of Loshchilov & Hutter 2017:

* inputs and outputs normalised by mean and group-averaged, group-weighted std
  (:mod:`robopfnn.pfnn.normalize`), fitted on the training rows only;
* loss ``mean((Y - Phi(X; p))^2) + gamma * (mean|W0| + mean|W1| + mean|W2|) / 3`` (L1 over
  the control-point weights; biases are not penalised). The original code divides the sum
  by 6 (its layer list also holds the 3 bias layers), so ``gamma`` here is twice the
  original's at the same value; see :class:`TrainConfig` for why the default keeps 3;
* dropout with keep probability 0.7 on each layer's input;
* AdamW with cosine warm restarts (AdamWR): learning-rate multiplier
  ``eta = (1 + cos(pi * T_cur / T_i)) / 2`` per step, first period ``T_0 = 10`` epochs, each
  next period twice as long; weight decay normalised as in the paper,
  ``lambda = lambda_norm * sqrt(b / (B * T_i))`` (``b`` batch, ``B`` training rows) and applied
  as ``theta -= eta * lambda * theta`` (not scaled by the base learning rate, as in the paper's
  Algorithm 2);
* validation split by episode when the dataset has ``episode``, else the last rows;
  early stop after ``patience`` epochs without a better validation loss; the returned model
  holds the best epoch's weights (``select="last"``: the last epoch's).

Every epoch writes ``checkpoint.pt`` (model, optimiser, epoch, the generator's state, history;
read back with ``weights_only=True``) so a run resumes exactly; plus ``history.json``,
``loss_curve.png`` and ``config.json`` (the resolved configuration). All randomness (initial
weights, shuffling, dropout masks) comes from ``torch.Generator`` s seeded by ``config.seed``,
so a CPU run is deterministic.

Distributed: when launched by ``torchrun`` (``WORLD_SIZE > 1``) the process group is set up
here (gloo on CPU, NCCL on CUDA) and the model wrapped in ``DistributedDataParallel``.
``batch_size`` is the *global* batch: every rank draws the same permutation and the same
dropout masks for the whole global batch and takes its own contiguous share of rows, and DDP
averages the gradients, so N processes compute what one process computes with that batch (to
floating-point rounding of the gradient all-reduce).
"""

from __future__ import annotations

import json
import logging
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.distributed as dist
import torch.nn.functional as F
from torch.nn.parallel import DistributedDataParallel

from robopfnn.dataset import Dataset
from robopfnn.errors import ConfigError
from robopfnn.pfnn.modelfile import PFNNModel, save_model
from robopfnn.pfnn.network import PFNN, draw_dropout_masks
from robopfnn.pfnn.normalize import Normalization, fit_normalization
from robopfnn.pfnn.train_config import TrainConfig

log = logging.getLogger(__name__)

CHECKPOINT = "checkpoint.pt"
MODEL_FILE = "model.npz"
CHECKPOINT_FORMAT = "robopfnn-checkpoint-1"

# Fields that may change between a run and its resumption.
_RESUMABLE_CHANGES = frozenset({"epochs", "patience", "select"})

__all__ = [
    "TrainConfig",
    "normalized_weight_decay",
    "restart_schedule",
    "split_rows",
    "train",
    "training_step",
]


def restart_schedule(epoch: float, period: int, mult: int) -> tuple[float, int]:
    """AdamWR's cosine multiplier at a (fractional) epoch.

    Returns:
        ``(eta, T_i)``: the multiplier in ``[0, 1]`` and the length [epochs] of the current
        period.
    """
    t, ti = epoch, period
    while t >= ti:
        t -= ti
        ti *= mult
    return 0.5 * (1.0 + math.cos(math.pi * t / ti)), ti


def normalized_weight_decay(lambda_norm: float, batch: int, n_train: int, period: int) -> float:
    """``lambda = lambda_norm * sqrt(b / (B * T))`` (Loshchilov & Hutter 2017, sec. B.1)."""
    return lambda_norm * math.sqrt(batch / (n_train * period))


def training_step(
    model: torch.nn.Module,
    net: PFNN,
    opt: torch.optim.Optimizer,
    x: torch.Tensor,
    y: torch.Tensor,
    p: torch.Tensor,
    masks: list[torch.Tensor] | None,
    gamma: float,
    *,
    weight_blend: bool = False,
) -> torch.Tensor:
    """One optimiser step on a batch; returns the (detached) MSE part of the loss.

    Args:
        model: What to call for the forward pass (``net`` itself or its DDP wrapper).
        net: The PFNN (for the L1 penalty and the reference path).
        opt: The optimiser, its ``lr``/``weight_decay`` already set for this step.
        x, y, p: Normalised inputs ``(b, nx)``, outputs ``(b, ny)``, phases ``(b,)``.
        masks: Dropout masks (see :func:`robopfnn.pfnn.network.draw_dropout_masks`) or ``None``.
        gamma: L1 weight (of :meth:`PFNN.l1_penalty`, the mean of the 3 weight means).
        weight_blend: Use the per-sample weight-blending reference forward (benchmarks).
    """
    pred = net.forward_weight_blend(x, p, masks) if weight_blend else model(x, p, masks)
    mse = F.mse_loss(pred, y)
    loss = mse + gamma * net.l1_penalty() if gamma else mse
    opt.zero_grad(set_to_none=True)
    loss.backward()
    opt.step()
    return mse.detach()


def split_rows(
    dataset: Dataset, val_fraction: float, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Training and validation row indices.

    Whole episodes go to validation (chosen at random until they hold ``val_fraction`` of the
    rows) when ``dataset.episode`` names at least two; otherwise the last rows, which are less
    correlated with the training rows than a random pick of neighbouring frames would be.
    """
    n = dataset.n
    rows = np.arange(n)
    if val_fraction == 0:
        return rows, rows[:0]
    want = max(1, round(val_fraction * n))
    if dataset.episode is not None:
        episodes = np.unique(dataset.episode)
        if len(episodes) >= 2:
            chosen: list[int] = []
            count = 0
            for e in rng.permutation(episodes)[:-1]:
                chosen.append(int(e))
                count += int(np.sum(dataset.episode == e))
                if count >= want:
                    break
            is_val = np.isin(dataset.episode, chosen)
            return rows[~is_val], rows[is_val]
    return rows[: n - want], rows[n - want :]


@dataclass(frozen=True)
class _Dist:
    rank: int
    world: int
    device: torch.device
    created_group: bool


def _setup(config: TrainConfig) -> _Dist:
    world = int(os.environ.get("WORLD_SIZE", "1"))
    want = config.device
    if want == "auto":
        want = "cuda" if torch.cuda.is_available() else "cpu"
    if want.startswith("cuda") and not torch.cuda.is_available():
        raise ConfigError(f"device {config.device!r} requested but CUDA is not available")
    if world <= 1:
        return _Dist(0, 1, torch.device(want), False)
    local_rank = int(os.environ.get("LOCAL_RANK", "0"))
    if want.startswith("cuda"):
        device = torch.device("cuda", local_rank)
        torch.cuda.set_device(device)
        backend = "nccl"
    else:
        device = torch.device("cpu")
        backend = "gloo"
    created = False
    if not dist.is_initialized():
        dist.init_process_group(backend=backend)
        created = True
    return _Dist(dist.get_rank(), dist.get_world_size(), device, created)


def _all_sum(values: torch.Tensor, ctx: _Dist) -> torch.Tensor:
    if ctx.world > 1:
        dist.all_reduce(values, op=dist.ReduceOp.SUM)
    return values


def _evaluate(net: PFNN, x: torch.Tensor, y: torch.Tensor, p: torch.Tensor, ctx: _Dist) -> float:
    """Validation MSE on normalised outputs, no dropout; rows are sharded across ranks."""
    n = x.shape[0]
    lo, hi = n * ctx.rank // ctx.world, n * (ctx.rank + 1) // ctx.world
    acc = torch.zeros(2, dtype=torch.float64, device=x.device)
    net.eval()
    with torch.no_grad():
        for a in range(lo, hi, 4096):
            b = min(a + 4096, hi)
            err = net(x[a:b], p[a:b]) - y[a:b]
            acc[0] += err.double().pow(2).sum()
            acc[1] += err.numel()
    net.train()
    acc = _all_sum(acc, ctx)
    return float(acc[0] / acc[1]) if acc[1] > 0 else float("nan")


def _plot(history: list[dict[str, Any]], path: Path) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6, 4), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    epochs = [h["epoch"] for h in history]
    ax.plot(epochs, [h["train_mse"] for h in history], label="train (with dropout)")
    val = [math.nan if h["val_mse"] is None else h["val_mse"] for h in history]
    if any(math.isfinite(v) for v in val):
        ax.plot(epochs, val, label="validation")
    ax.set_yscale("log")
    ax.set_xlabel("epoch")
    ax.set_ylabel("MSE (normalised outputs)")
    ax.set_title("PFNN training")
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    tmp = path.with_name(path.name + ".tmp.png")
    fig.savefig(tmp)
    os.replace(tmp, path)


def _clean(obj: Any) -> Any:
    """Non-finite floats -> ``None`` so the JSON is standard."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_clean(v) for v in obj]
    return obj


def _write_json(path: Path, data: Any) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(_clean(data), indent=1, sort_keys=True))
    os.replace(tmp, path)


def _meta(dataset: Dataset) -> tuple[str, tuple[str, ...], float]:
    meta = dataset.meta
    missing = [k for k in ("robot", "joint_names", "control_period_s") if k not in meta]
    if missing:
        raise ConfigError(f"dataset meta lacks {', '.join(missing)}, needed in the model file")
    return (
        str(meta["robot"]),
        tuple(str(j) for j in meta["joint_names"]),
        float(meta["control_period_s"]),
    )


def train(
    dataset: Dataset,
    config: TrainConfig,
    out_dir: str | Path,
    *,
    resume: bool = False,
    init: PFNNModel | None = None,
) -> PFNNModel:
    """Train a PFNN; see the module docstring for the recipe and the files written.

    Args:
        dataset: Training rows; ``meta`` must hold ``robot``, ``joint_names`` and
            ``control_period_s``.
        config: Hyper-parameters.
        out_dir: Directory for checkpoint, history, loss curve, resolved config and
            ``model.npz`` (rank 0 writes them).
        resume: Continue from ``out_dir/checkpoint.pt`` if present (the config may differ only
            in ``epochs`` and ``patience``; the data must be the same).
        init: Start from this model's weights and keep its normalisation (a fine-tune: the
            first step's network is ``init`` exactly); it must be of the dataset's robot,
            joints and layouts, ``config.hidden`` wide.

    Returns:
        The model of the epoch with the best validation loss (training loss without a
        validation split).

    Raises:
        ConfigError: ``init`` does not fit the dataset or the width.
    """
    robot, joint_names, period_s = _meta(dataset)
    if init is not None:
        check_init(init, dataset, config.hidden)
    out_dir = Path(out_dir)
    ctx = _setup(config)
    try:
        model = _train(
            dataset, config, out_dir, resume, ctx, (robot, joint_names, period_s), init
        )
        if ctx.created_group:
            # rank 0 still writes files after the last epoch: no rank may tear down its gloo
            # connections while another is still attached (seen as an abort of rank 1 in CI)
            dist.barrier()
        return model
    finally:
        if ctx.created_group:
            dist.destroy_process_group()


@dataclass
class _Tensors:
    """The normalised training and validation rows on the training device."""

    xtr: torch.Tensor
    ytr: torch.Tensor
    ptr: torch.Tensor
    xva: torch.Tensor
    yva: torch.Tensor
    pva: torch.Tensor
    xnorm: Normalization
    ynorm: Normalization

    @property
    def n_train(self) -> int:
        return int(self.xtr.shape[0])

    @property
    def n_val(self) -> int:
        return int(self.xva.shape[0])


def check_init(init: PFNNModel, dataset: Dataset, hidden: int) -> None:
    """Refuse a warm start that does not fit ``dataset`` or the width ``hidden``.

    Raises:
        ConfigError: every mismatch, in one message.
    """
    robot, joint_names, period_s = _meta(dataset)
    wrong = []
    if init.robot != robot or tuple(init.joint_names) != joint_names:
        wrong.append(f"it drives the {init.robot}'s {len(init.joint_names)} joints, the data "
                     f"the {robot}'s {len(joint_names)}")  # fmt: skip
    if init.input_layout != dataset.input_layout or init.output_layout != dataset.output_layout:
        wrong.append(f"its layouts ({init.nx} in, {init.ny} out) are not the data's "
                     f"({dataset.X.shape[1]} in, {dataset.Y.shape[1]} out)")  # fmt: skip
    if init.hidden != hidden:
        wrong.append(f"it is {init.hidden} wide, the training {hidden}")
    if not math.isclose(init.control_period_s, period_s):
        wrong.append(f"its control period is {init.control_period_s} s, the data's {period_s} s")
    if wrong:
        raise ConfigError("the model to start from does not fit: " + "; ".join(wrong))


def _prepare_rows(
    dataset: Dataset,
    config: TrainConfig,
    device: torch.device,
    norms: tuple[Normalization, Normalization] | None = None,
) -> _Tensors:
    """Split the rows, fit the normalisation on the training part (or take ``norms``, the
    input's and the output's) and move both parts over."""
    train_idx, val_idx = split_rows(
        dataset, config.val_fraction, np.random.default_rng(config.seed)
    )
    if len(train_idx) < config.batch_size:
        raise ConfigError(
            f"{len(train_idx)} training rows is fewer than one batch of {config.batch_size}"
        )
    if norms is None:
        xnorm = fit_normalization(dataset.X[train_idx], dataset.input_layout)
        ynorm = fit_normalization(dataset.Y[train_idx], dataset.output_layout)
    else:
        xnorm, ynorm = norms

    def rows(idx: np.ndarray) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        return (
            torch.from_numpy(xnorm.apply(dataset.X[idx])).to(device),
            torch.from_numpy(ynorm.apply(dataset.Y[idx])).to(device),
            torch.from_numpy(dataset.P[idx].astype(np.float32)).to(device),
        )

    return _Tensors(*rows(train_idx), *rows(val_idx), xnorm, ynorm)


@dataclass
class _Progress:
    """What a checkpoint carries besides the model, the optimiser and the generator."""

    best_state: dict[str, torch.Tensor]
    start_epoch: int = 0
    history: list[dict[str, Any]] = field(default_factory=list)
    best_val: float = math.inf
    best_epoch: int = -1
    bad_epochs: int = 0

    def record(self, epoch: int, score: float, net: PFNN) -> None:
        """Keep ``net``'s weights if ``score`` beats the best so far, else count a bad epoch."""
        if score < self.best_val:
            self.best_val, self.best_epoch, self.bad_epochs = score, epoch, 0
            self.best_state = _state_copy(net)
        else:
            self.bad_epochs += 1


def _state_copy(net: PFNN) -> dict[str, torch.Tensor]:
    return {k: v.detach().clone() for k, v in net.state_dict().items()}


def _save_checkpoint(
    path: Path,
    config: TrainConfig,
    data_hash: str,
    world: int,
    net: PFNN,
    opt: torch.optim.Optimizer,
    gen: torch.Generator,
    progress: _Progress,
) -> None:
    """Write ``path`` atomically (a crash mid-write leaves the previous checkpoint)."""
    ck = {
        "format": CHECKPOINT_FORMAT,
        "config": config.to_json(),
        "data_hash": data_hash,
        "world": world,
        "epoch": len(progress.history),  # epochs done: history holds every epoch from 0
        "model": net.state_dict(),
        "optim": opt.state_dict(),
        "generator": gen.get_state(),
        "history": progress.history,
        "best_val": progress.best_val,
        "best_epoch": progress.best_epoch,
        "bad_epochs": progress.bad_epochs,
        "best_state": progress.best_state,
    }
    tmp = path.with_name(path.name + ".tmp")
    torch.save(ck, tmp)
    os.replace(tmp, path)


def _load_checkpoint(
    path: Path,
    config: TrainConfig,
    data_hash: str,
    ctx: _Dist,
    net: PFNN,
    opt: torch.optim.Optimizer,
    gen: torch.Generator,
) -> _Progress:
    """Restore ``net``, ``opt`` and ``gen`` from ``path``; refuse a checkpoint of another run."""
    ck = torch.load(path, map_location=ctx.device, weights_only=True)
    if ck.get("format") != CHECKPOINT_FORMAT:
        raise ConfigError(f"{path}: not a {CHECKPOINT_FORMAT} checkpoint")
    old = ck["config"]
    changed = sorted(k for k, v in config.to_json().items() if old.get(k) != v)
    if set(changed) - _RESUMABLE_CHANGES:
        raise ConfigError(
            f"{path}: cannot resume with a different {', '.join(changed)} "
            f"(only epochs, patience and select may change)"
        )
    if ck["data_hash"] != data_hash:
        raise ConfigError(f"{path}: checkpoint was trained on different data")
    if ck["world"] != ctx.world:
        log.info("resuming a %d-process run with %d processes", ck["world"], ctx.world)
    net.load_state_dict(ck["model"])
    opt.load_state_dict(ck["optim"])
    gen.set_state(ck["generator"].cpu())  # generator states are CPU byte tensors
    progress = _Progress(
        best_state=ck["best_state"],
        start_epoch=int(ck["epoch"]),
        history=list(ck["history"]),
        best_val=float(ck["best_val"]),
        best_epoch=int(ck["best_epoch"]),
        bad_epochs=int(ck["bad_epochs"]),
    )
    log.info("resumed from %s at epoch %d", path, progress.start_epoch)
    return progress


@dataclass
class _Step:
    """Everything one optimiser step needs besides its rows."""

    model: torch.nn.Module
    net: PFNN
    opt: torch.optim.Optimizer
    gen: torch.Generator
    config: TrainConfig
    ctx: _Dist
    n_train: int

    def run_epoch(self, epoch: int, rows: _Tensors, bar: Any) -> float:
        """One pass over a fresh permutation; returns the mean training MSE over all ranks."""
        config, ctx = self.config, self.ctx
        b = config.batch_size
        local_b = b // ctx.world
        lo = ctx.rank * local_b
        steps = self.n_train // b
        device = rows.xtr.device
        perm = torch.randperm(self.n_train, generator=self.gen, device=device)
        acc = torch.zeros((), dtype=torch.float64, device=device)
        for s in range(steps):
            idx = perm[s * b : (s + 1) * b][lo : lo + local_b]
            masks = None
            if config.keep_prob < 1:
                widths = self.net.layer_widths
                masks = [
                    m[lo : lo + local_b]
                    for m in draw_dropout_masks(b, widths, config.keep_prob, self.gen, device)
                ]
            self._schedule(epoch + s / steps)
            acc += training_step(
                self.model, self.net, self.opt,
                rows.xtr[idx], rows.ytr[idx], rows.ptr[idx], masks, config.gamma,
            )  # fmt: skip
            bar.update(1)
        return float(_all_sum(acc.reshape(1), ctx)[0]) / (steps * ctx.world)

    def _schedule(self, epoch: float) -> None:
        """Set AdamWR's learning rate and decoupled weight decay for a (fractional) epoch."""
        config = self.config
        eta, ti = restart_schedule(epoch, config.restart_period, config.restart_mult)
        lam = normalized_weight_decay(config.weight_decay, config.batch_size, self.n_train, ti)
        for group in self.opt.param_groups:
            group["lr"] = config.lr * eta
            # torch multiplies weight_decay by lr: divide by the base rate so that the decay
            # applied is eta * lambda, as in the paper's Algorithm 2
            group["weight_decay"] = lam / config.lr


def _train(
    dataset: Dataset,
    config: TrainConfig,
    out_dir: Path,
    resume: bool,
    ctx: _Dist,
    meta: tuple[str, tuple[str, ...], float],
    init: PFNNModel | None,
) -> PFNNModel:
    robot, joint_names, period_s = meta
    device, b = ctx.device, config.batch_size
    if b % ctx.world:
        raise ConfigError(f"batch_size {b} is not divisible by the {ctx.world} processes")
    data_hash = dataset.content_hash()
    norms = None
    if init is not None:
        norms = (Normalization(init.Xmean, init.Xstd), Normalization(init.Ymean, init.Ystd))
    rows = _prepare_rows(dataset, config, device, norms)

    net = PFNN(
        dataset.X.shape[1], dataset.Y.shape[1], config.hidden, keep_prob=config.keep_prob,
        generator=torch.Generator().manual_seed(config.seed),
    ).to(device)  # fmt: skip
    if init is not None:
        net.load_control_points(init.weights, init.biases)
    gen = torch.Generator(device=device).manual_seed(config.seed + 1)
    fused = device.type in ("cpu", "cuda")
    opt = torch.optim.AdamW(net.parameters(), lr=config.lr, weight_decay=0.0, fused=fused)

    ckpt_path = out_dir / CHECKPOINT
    if resume and ckpt_path.is_file():
        progress = _load_checkpoint(ckpt_path, config, data_hash, ctx, net, opt, gen)
    else:
        progress = _Progress(best_state=_state_copy(net))

    model_for_step: torch.nn.Module = net
    if ctx.world > 1:
        model_for_step = DistributedDataParallel(
            net, device_ids=[device.index] if device.type == "cuda" else None
        )
    step = _Step(model_for_step, net, opt, gen, config, ctx, rows.n_train)

    resolved = _resolved(config, ctx, rows, data_hash)
    if init is not None:
        resolved["init"] = {"data_hash": init.data_hash,
                            "config": init.train_config.get("config")}  # fmt: skip
    is_main = ctx.rank == 0
    if is_main:
        out_dir.mkdir(parents=True, exist_ok=True)
        _write_json(out_dir / "config.json", resolved)

    def save(progress: _Progress) -> None:
        _save_checkpoint(ckpt_path, config, data_hash, ctx.world, net, opt, gen, progress)
        _write_json(out_dir / "history.json", progress.history)
        _plot(progress.history, out_dir / "loss_curve.png")

    stopped_early = _run_epochs(step, rows, progress, save if is_main else None)

    if config.select == "best":
        net.load_state_dict(progress.best_state)
    summary = dict(
        resolved,
        epochs_run=len(progress.history),
        best_epoch=progress.best_epoch,
        best_score=progress.best_val,
        selected_epoch=(
            progress.best_epoch if config.select == "best" else len(progress.history) - 1
        ),
        final_train_mse=progress.history[-1]["train_mse"] if progress.history else math.nan,
        stopped_early=stopped_early,
    )
    if "character" in dataset.meta:  # a mocap character's skeleton and reference figures
        summary["character"] = dataset.meta["character"]
    model = _export(net, rows, dataset, robot, joint_names, period_s, summary, data_hash)
    if is_main:
        save_model(model, out_dir / MODEL_FILE)
        _write_json(out_dir / "config.json", summary)
    return model


def _resolved(config: TrainConfig, ctx: _Dist, rows: _Tensors, data_hash: str) -> dict[str, Any]:
    """The resolved configuration written to ``config.json`` before the first epoch."""
    return {
        "config": config.to_json(),
        "device": str(ctx.device),
        "world_size": ctx.world,
        "n_train": rows.n_train,
        "n_val": rows.n_val,
        "steps_per_epoch": rows.n_train // config.batch_size,
        "weight_decay_lambda_T0": normalized_weight_decay(
            config.weight_decay, config.batch_size, rows.n_train, config.restart_period
        ),
        "data_hash": data_hash,
        "torch": torch.__version__,
    }


def _run_epochs(
    step: _Step,
    rows: _Tensors,
    progress: _Progress,
    save: Callable[[_Progress], None] | None,
) -> bool:
    """Train from ``progress.start_epoch`` to the last epoch or an early stop.

    Args:
        step: The optimiser step and its schedule.
        rows: Training and validation rows.
        progress: Updated in place: history, best epoch and its weights.
        save: Called after every epoch with ``progress`` (rank 0 only; ``None`` elsewhere).

    Returns:
        Whether training stopped early.
    """
    from tqdm import tqdm

    config, ctx, net = step.config, step.ctx, step.net
    bar = tqdm(
        total=(config.epochs - progress.start_epoch) * (rows.n_train // config.batch_size),
        disable=None if save else True, desc="train", unit="step",
    )  # fmt: skip
    stopped_early = False
    for epoch in range(progress.start_epoch, config.epochs):
        if config.patience and progress.bad_epochs >= config.patience:
            stopped_early = True
            break
        t0 = time.perf_counter()
        train_mse = step.run_epoch(epoch, rows, bar)
        val_mse = _evaluate(net, rows.xva, rows.yva, rows.pva, ctx) if rows.n_val else math.nan
        progress.record(epoch, val_mse if rows.n_val else train_mse, net)
        progress.history.append(
            {
                "epoch": epoch,
                "train_mse": train_mse,
                "val_mse": val_mse,
                "lr": config.lr
                * restart_schedule(epoch, config.restart_period, config.restart_mult)[0],
                "seconds": time.perf_counter() - t0,
            }
        )
        bar.set_postfix(train=f"{train_mse:.4g}", val=f"{val_mse:.4g}")
        if save is not None:
            log.info("epoch %d: train mse %.5g, val mse %.5g", epoch, train_mse, val_mse)
            save(progress)
    bar.close()
    return stopped_early


def _export(
    net: PFNN,
    rows: _Tensors,
    dataset: Dataset,
    robot: str,
    joint_names: tuple[str, ...],
    period_s: float,
    summary: dict[str, Any],
    data_hash: str,
) -> PFNNModel:
    """The trained network as a self-describing model (normalisation, layout, robot, config)."""
    weights, biases = net.control_points()
    return PFNNModel(
        weights=(weights[0], weights[1], weights[2]),
        biases=(biases[0], biases[1], biases[2]),
        Xmean=rows.xnorm.mean, Xstd=rows.xnorm.std, Ymean=rows.ynorm.mean, Ystd=rows.ynorm.std,
        input_layout=dataset.input_layout,
        output_layout=dataset.output_layout,
        robot=robot,
        joint_names=joint_names,
        control_period_s=period_s,
        train_config=_clean(summary),
        data_hash=data_hash,
    )  # fmt: skip
