"""The training loop (YOLOX's ``Trainer``): one process, or one rank of a torchrun job.

SGD (nesterov, momentum 0.9; weight decay only on conv/linear weights), lr = lr_per_image * global batch, YOLOX's
warm-up + cosine schedule (models.engine.schedule), constant min lr in the final no-aug epochs (which also switch
the L1 loss on), EMA of the weights. Seeded: model init from ``seed``, sample order from (seed, epoch),
augmentation from (seed, epoch, index); resuming at an epoch boundary reproduces the weights of an uninterrupted
run exactly (same device and thread count). Under DDP every rank computes the same updates, and only rank 0 writes.

``fit`` runs the epochs: the state and its resume (models.engine.state, by the identity of models.engine.identity),
then per epoch the updates, the validation and the save. Where a step's losses come from is its ``Steps``:
``ShardSteps`` (the shards through the whole network, below) or ``models.engine.frozen.CachedSteps`` (a frozen
detector's cached features through the depth head alone).
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import torch
from torch import nn
from tqdm import tqdm

from models.checkpoint import CHECKPOINT_NAME
from models.data import SampleSource
from models.decode import make_anchors
from models.device import Precision, images_to_device, resolve_device
from models.engine.dvclive_log import write_curves
from models.engine.distributed import World, barrier, padded_epoch_length
from models.engine.ema import unwrap
from models.engine.identity import fingerprint
from models.engine.loader import epoch_loader, epoch_plan
from models.engine.schedule import learning_rate, set_train_mode
from models.engine.state import TrainState, check_same_start, new_state, resume, save
from models.engine.train_config import TrainConfig
from models.yolox_loss import yolox_loss

LOSS_KEYS = ("total", "iou", "obj", "cls", "l1", "de")


@dataclass(frozen=True)
class FitOptions:
    """What one ``fit`` needs beyond the model, its steps and the TrainConfig."""
    codec: Any = None                 # the depth codec (None: 2D only)
    w_de: float = 0.0                 # L = L_OD + w_de * L_DE
    inputs: Mapping[str, Any] | None = None  # the inputs' identity (models.engine.identity.input_fingerprint)
    init_report: Mapping[str, Any] | None = None  # what the initial weights loaded: kept in checkpoint and summary
    resume: bool = True               # False: start over whatever checkpoint there is
    progress: bool = True             # a progress bar and messages (rank 0)
    stop_after_epochs: int | None = None  # stop early, as an interruption would (tests)
    world: World = World()            # this process's rank, the process group already initialised
    # scores the EMA weights (models.engine.validation) after every cfg.val_every-th epoch and the last, on rank 0
    validate: Callable[[nn.Module], dict[str, Any]] | None = None
    curves_dir: str | Path | None = None  # rank 0 rewrites the dvclive curves there after every epoch
    # the code that trains (pipeline.core.code_deps.code_identity): an unfinished checkpoint records it and resumes
    # only under the same code; a finished one leaves it out, so that an edit that changes no number changes no byte
    code: str | None = None


class Steps(Protocol):
    """Where a fit's updates come from: its batches and each batch's losses (``LOSS_KEYS``, ``total`` the one
    backpropagated). ``fit`` owns the rest: schedule, backward, EMA, history, validation, save."""
    name: str              # what the steps read (named in messages)
    num_samples: int       # images per epoch (part of the identity)

    def iters_per_epoch(self, cfg: TrainConfig, world: World) -> int: ...
    def start(self, state: TrainState, cfg: TrainConfig, options: FitOptions) -> None: ...
    def batches(self, epoch: int, cfg: TrainConfig, world: World) -> Iterator[Any]: ...
    def losses(self, state: TrainState, batch: Any, epoch: int) -> tuple[dict[str, torch.Tensor], int]: ...


class ShardSteps:
    """The whole network on a split's samples (models.data.SampleSource), DDP-wrapped under torchrun: YOLOX's step,
    the depth loss on SimOTA's assignment."""

    def __init__(self, source: SampleSource):
        self.source = source
        self.name = source.name or "samples"
        self.num_samples = source.num_samples

    def iters_per_epoch(self, cfg: TrainConfig, world: World) -> int:
        return max(1, math.ceil(padded_epoch_length(self.num_samples, cfg.batch, world.size) / cfg.batch))

    def start(self, state: TrainState, cfg: TrainConfig, options: FitOptions) -> None:
        self.cfg, self.options = cfg, options
        self.device = next(state.model.parameters()).device
        self.train_model = _wrap_ddp(state.model, cfg, self.device, options.world)
        self.anchors = make_anchors((cfg.train_side, cfg.train_side), unwrap(state.model).strides,
                                    device=self.device)

    def batches(self, epoch: int, cfg: TrainConfig, world: World) -> Iterator[Any]:
        return epoch_loader(self.source, epoch_plan(cfg, epoch), world, workers=cfg.workers,
                            pin_memory=self.device.type == "cuda")

    def losses(self, state: TrainState, batch: Any, epoch: int) -> tuple[dict[str, torch.Tensor], int]:
        cfg, options = self.cfg, self.options
        images = images_to_device(batch.images, self.device, cfg.channels_last)
        with state.precision.autocast():
            raw = self.train_model(images)
        labels = [t.to(self.device, non_blocking=True) for t in batch.labels]
        # the loss in fp32 from here: SimOTA costs, IoU, depth log-softmax and the ordinal loss
        losses = yolox_loss(raw.float(), labels, self.anchors, unwrap(state.model).config.num_classes,
                            use_l1=epoch >= cfg.epochs - cfg.no_aug_epochs, codec=options.codec, w_de=options.w_de)
        return losses, batch.images.shape[0]


def fit(model: nn.Module, steps: Steps, cfg: TrainConfig, out_dir: str | Path,
        options: FitOptions = FitOptions()) -> dict[str, Any]:
    """Train ``model`` in place (it ends on the training device); rank 0 writes ``out_dir/last.pt`` after every
    epoch. Returns the summary.

    An unfinished checkpoint with the same identity (models.engine.identity) is resumed; a finished or different
    one is replaced. Validation and the curves (``options``) go into the epoch's history entry (``val``).
    """
    world = options.world
    ckpt_path = Path(out_dir) / CHECKPOINT_NAME
    device = resolve_device(cfg.device, local_rank=world.local_rank)
    precision = Precision(device, cfg.precision)
    if cfg.batch < world.size:
        raise ValueError(f"train.batch {cfg.batch} is the global batch: it needs at least one sample for each of "
                         f"the {world.size} ranks")
    iters_per_epoch = steps.iters_per_epoch(cfg, world)
    identity = fingerprint(cfg, num_samples=steps.num_samples, w_de=options.w_de, world_size=world.size,
                           inputs=options.inputs)
    identity["train"]["precision"] = precision.precision   # auto as resolved: another machine's bf16 never resumes

    unfinished = identity if options.code is None else {**identity, "code": options.code}
    state = new_state(model, cfg, device, precision, unfinished, options.init_report)
    if options.resume:
        resume(state, ckpt_path, cfg, world)
    check_same_start(state, ckpt_path, world)
    steps.start(state, cfg, options)
    bar = tqdm(total=cfg.epochs * iters_per_epoch, initial=state.epoch * iters_per_epoch, unit="it",
               disable=not (options.progress and world.is_main), dynamic_ncols=True)
    t0, images_seen = time.perf_counter(), 0
    stop = cfg.epochs if options.stop_after_epochs is None else \
        min(cfg.epochs, state.epoch + options.stop_after_epochs)
    try:
        for epoch in range(state.epoch, stop):
            entry, images = train_epoch(steps, state, cfg, options, epoch, iters_per_epoch, bar)
            images_seen += images
            validate_epoch(state, cfg, options, entry)
            state.history.append(entry)
            state.epoch = epoch + 1
            if state.epoch == cfg.epochs:
                state.identity = identity
            if world.is_main:
                save(state, ckpt_path, iters_per_epoch)
                if options.curves_dir is not None:
                    write_curves(options.curves_dir, state.history)
            barrier(world)
    except BaseException as exc:
        if world.distributed:
            # the other ranks only see a closed connection or a timeout: this line says which rank failed and why
            print(f"rank {world.rank}/{world.size}: error: {exc}", file=sys.stderr, flush=True)
            exc.rank_reported = True
        raise
    bar.close()
    _print_speed(images_seen * world.size, time.perf_counter() - t0, options, device, steps.name, precision.precision)
    return {
        "epochs": cfg.epochs, "epochs_done": len(state.history), "iters_per_epoch": iters_per_epoch,
        "precision": precision.precision,   # as it ran (train.precision auto resolved on this machine)
        "images_per_epoch": steps.num_samples, "input_size": cfg.input_size, "batch": cfg.batch,
        "history": state.history, "init": dict(state.init_report or {}),
    }


def train_epoch(steps: Steps, state: TrainState, cfg: TrainConfig, options: FitOptions, epoch: int,
                iters_per_epoch: int, bar: tqdm) -> tuple[dict[str, Any], int]:
    """One epoch's updates. Returns its history entry (rank 0's mean losses -- each rank sees its own share of
    the batch -- and the epoch's last learning rate) and the number of images this rank trained on."""
    world = options.world
    set_train_mode(state.model, cfg.trainable)
    sums = dict.fromkeys(LOSS_KEYS, 0.0)
    n_iter, images_seen, lr = 0, 0, None
    for i, batch in enumerate(steps.batches(epoch, cfg, world)):
        lr = learning_rate(epoch * iters_per_epoch + i, iters_per_epoch, cfg)
        for group in state.optimizer.param_groups:
            group["lr"] = lr
        losses, images = steps.losses(state, batch, epoch)
        if not torch.isfinite(losses["total"]):
            raise FloatingPointError(f"rank {world.rank}: non-finite loss at epoch {epoch + 1}, iteration "
                                     f"{i + 1} ({steps.name}): { {k: float(v) for k, v in losses.items()} }")
        state.optimizer.zero_grad(set_to_none=True)
        state.precision.backward_and_step(losses["total"], state.optimizer)
        state.ema.update(state.model)
        n_iter += 1
        images_seen += images
        values = {k: float(losses[k].detach()) for k in LOSS_KEYS}
        for k in LOSS_KEYS:
            sums[k] += values[k]
        if world.is_main and options.progress:
            bar.set_description(f"epoch {epoch + 1}/{cfg.epochs}")
            bar.set_postfix({k: f"{values[k]:.3f}" for k in LOSS_KEYS if k != "de" or options.codec is not None}
                            | {"lr": f"{lr:.2e}"}, refresh=False)
        bar.update(1)
    entry = {"epoch": epoch + 1, "iterations": n_iter, **{k: sums[k] / max(n_iter, 1) for k in LOSS_KEYS},
             "lr": lr if n_iter else None}
    return entry, images_seen


def validate_epoch(state: TrainState, cfg: TrainConfig, options: FitOptions, entry: dict[str, Any]) -> None:
    """The EMA weights' validation scores into the epoch's ``entry`` (rank 0, on the epochs that validate)."""
    if options.validate is None or not options.world.is_main or not _validates(entry["epoch"], cfg):
        return
    entry["val"] = options.validate(state.ema.ema)
    if options.progress:
        print(f"epoch {entry['epoch']}/{cfg.epochs}: val " + ", ".join(
            f"{k} {'--' if v is None else format(v, '.4f')}" for k, v in entry["val"].items()))


def _print_speed(images: int, elapsed: float, options: FitOptions, device: torch.device, name: str,
                 precision: str) -> None:
    if images and options.progress and options.world.is_main:
        print(f"trained {images} images of {name} in {elapsed:.1f} s: {images / elapsed:.2f} images/s "
              f"({options.world.size} process(es), {device.type}, {precision})")


def _validates(epoch: int, cfg: TrainConfig) -> bool:
    """Validation after every ``val_every``-th epoch and always after the last one."""
    return epoch == cfg.epochs or epoch % cfg.val_every == 0


def _wrap_ddp(model: nn.Module, cfg: TrainConfig, device: torch.device, world: World) -> nn.Module:
    if not world.distributed:
        return model
    if cfg.sync_bn:
        if device.type != "cuda":
            raise ValueError("train.sync_bn needs CUDA (torch's SyncBatchNorm has no CPU kernel); set sync_bn: false")
        model = nn.SyncBatchNorm.convert_sync_batchnorm(model)
    ids = [device.index] if device.type == "cuda" else None
    # a frozen detector leaves parameters without gradients: DDP must then look for them
    return nn.parallel.DistributedDataParallel(model, device_ids=ids,
                                               find_unused_parameters=cfg.trainable != "all")
