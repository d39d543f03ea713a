"""Training YOLOX-Tiny (and its depth variants) as YOLOX does, on CPU or GPU, resumable per epoch.

SGD (nesterov, momentum 0.9; weight decay only on conv/linear weights, not on BN or biases), lr = lr_per_image *
batch, YOLOX's quadratic warm-up then cosine to min_lr_ratio * lr, constant min lr in the final no-aug epochs
(which also switch the L1 loss on), EMA of the weights. Seeded: model init from ``seed``, sample order from
(seed, epoch), augmentation from (seed, epoch, index); resuming at an epoch boundary reproduces the weights of an
uninterrupted run exactly (same device and thread count).
"""

from __future__ import annotations

import copy
import math
import os
import random
import time
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import torch
from torch import nn
from tqdm import tqdm

from models.checkpoint import (CHECKPOINT_NAME, init_from_checkpoint, load_checkpoint, load_coco_weights,
                               save_checkpoint)
from models.data import AugmentConfig, SampleSource, iter_batches, prefetch
from models.decode import make_anchors
from models.losses import yolox_loss

LOSS_KEYS = ("total", "iou", "obj", "cls", "l1", "de")


@dataclass(frozen=True)
class TrainConfig:
    input_size: int = 320
    epochs: int = 5
    batch: int = 8
    lr_per_image: float = 0.01 / 64
    warmup_epochs: float = 1.0
    no_aug_epochs: int = 1        # final epochs: no augmentation, L1 loss on
    min_lr_ratio: float = 0.05
    weight_decay: float = 5e-4
    momentum: float = 0.9
    ema_decay: float = 0.9998
    augment: AugmentConfig = field(default_factory=AugmentConfig)
    seed: int = 0
    workers: int = 1              # batches prepared ahead in a background thread (0: none)
    trainable: str = "all"        # all | depth_head (the detector frozen: BN statistics and weights kept)

    @classmethod
    def from_params(cls, p: Mapping[str, Any]) -> "TrainConfig":
        names = {f for f in cls.__dataclass_fields__} - {"augment"}
        unknown = set(p) - names - {"augment"}
        if unknown:
            raise ValueError(f"train: unknown key(s) {sorted(unknown)} (known: {sorted(names | {'augment'})})")
        kwargs = {k: type(getattr(cls(), k))(p[k]) for k in names if k in p}
        cfg = cls(augment=AugmentConfig.from_params(p.get("augment")), **kwargs)
        if cfg.input_size % 32:
            raise ValueError(f"train.input_size must be a multiple of 32, got {cfg.input_size}")
        if cfg.trainable not in TRAINABLE:
            raise ValueError(f"train.trainable must be one of {TRAINABLE}, got {cfg.trainable!r}")
        return cfg


TRAINABLE = ("all", "depth_head")
DEPTH_HEAD_PREFIXES = ("head.depth_convs.", "head.depth_pred.")


def freeze_for(model: nn.Module, trainable: str) -> list[nn.Parameter]:
    """Sets ``requires_grad`` for the chosen part and returns its parameters.

    ``depth_head`` trains the shared depth head only: the detector keeps the weights it was initialised with, so
    the backward pass stops at the stem outputs (about a third of a full step's cost on CPU).
    """
    chosen = []
    for name, p in model.named_parameters():
        p.requires_grad_(trainable == "all" or name.startswith(DEPTH_HEAD_PREFIXES))
        if p.requires_grad:
            chosen.append(p)
    if not chosen:
        raise ValueError(f"train.trainable={trainable!r}: the model has no such parameters (no depth head?)")
    return chosen


def set_train_mode(model: nn.Module, trainable: str) -> None:
    """Train mode for what learns; frozen modules stay in eval mode so their BN statistics do not drift."""
    model.train(trainable == "all")
    if trainable == "depth_head":
        model.head.depth_convs.train()
        model.head.depth_pred.train()


def param_groups(model: nn.Module, weight_decay: float) -> list[dict[str, Any]]:
    """Weight decay on conv/linear weights only (BN weights and all biases are not decayed); frozen ones left out."""
    decay, no_decay = [], []
    for module in model.modules():
        for name, p in module.named_parameters(recurse=False):
            if not p.requires_grad:
                continue
            is_norm = isinstance(module, nn.modules.batchnorm._BatchNorm)
            (no_decay if is_norm or name == "bias" else decay).append(p)
    return [{"params": no_decay, "weight_decay": 0.0}, {"params": decay, "weight_decay": weight_decay}]


def learning_rate(iteration: int, iters_per_epoch: int, cfg: TrainConfig) -> float:
    """YOLOX's 'warmcos' schedule at a (0-based) global iteration."""
    base = cfg.lr_per_image * cfg.batch
    min_lr = base * cfg.min_lr_ratio
    total = cfg.epochs * iters_per_epoch
    warmup = cfg.warmup_epochs * iters_per_epoch
    no_aug = min(cfg.no_aug_epochs, cfg.epochs) * iters_per_epoch
    if warmup > 0 and iteration <= warmup:
        return base * (iteration / warmup) ** 2
    if iteration >= total - no_aug:
        return min_lr
    span = max(total - warmup - no_aug, 1)
    return min_lr + 0.5 * (base - min_lr) * (1 + math.cos(math.pi * (iteration - warmup) / span))


class ModelEMA:
    """Exponential moving average of all float state (weights and BN statistics), YOLOX's ramped decay."""

    def __init__(self, model: nn.Module, decay: float, updates: int = 0):
        self.ema = copy.deepcopy(model).eval()
        for p in self.ema.parameters():
            p.requires_grad_(False)
        self.decay = decay
        self.updates = updates

    @torch.no_grad()
    def update(self, model: nn.Module) -> None:
        self.updates += 1
        d = self.decay * (1 - math.exp(-self.updates / 2000))
        msd = model.state_dict()
        for k, v in self.ema.state_dict().items():
            if v.dtype.is_floating_point:
                v.mul_(d).add_(msd[k].detach(), alpha=1 - d)
            else:
                v.copy_(msd[k])


def _rng_state() -> dict[str, Any]:
    return {"torch": torch.get_rng_state(), "python": random.getstate()}


def _set_rng_state(state: Mapping[str, Any]) -> None:
    torch.set_rng_state(state["torch"])
    random.setstate(_as_tuple(state["python"]))


def _as_tuple(x):
    return tuple(_as_tuple(v) for v in x) if isinstance(x, (list, tuple)) else x


def fingerprint(cfg: TrainConfig, extra: Mapping[str, Any]) -> dict[str, Any]:
    """What must be equal for a checkpoint to be resumed (else training starts over)."""
    return {"train": asdict(cfg), **extra}


def fit(model: nn.Module, source: SampleSource, cfg: TrainConfig, out_dir: str | Path, *, codec: Any = None,
        w_de: float = 0.0, extra_fingerprint: Mapping[str, Any] | None = None, resume: bool = True,
        init_report: Mapping[str, Any] | None = None, progress: bool = True,
        stop_after_epochs: int | None = None) -> dict[str, Any]:
    """Train ``model`` in place; a checkpoint ``out_dir/last.pt`` after every epoch. Returns the summary.

    An unfinished checkpoint with the same fingerprint is resumed; a finished or different one is replaced (DVC
    only re-runs a stage when its inputs changed). ``stop_after_epochs`` simulates an interruption (tests).
    """
    out_dir = Path(out_dir)
    ckpt_path = out_dir / CHECKPOINT_NAME
    device = next(model.parameters()).device
    num_classes = model.config.num_classes
    iters_per_epoch = max(1, math.ceil(source.num_samples / cfg.batch))
    fp = fingerprint(cfg, {"num_samples": source.num_samples, "w_de": w_de, **(extra_fingerprint or {})})

    freeze_for(model, cfg.trainable)
    optimizer = torch.optim.SGD(param_groups(model, cfg.weight_decay), lr=0.0, momentum=cfg.momentum,
                                nesterov=True)
    ema = ModelEMA(model, cfg.ema_decay)
    start_epoch, history = 0, []
    if resume and ckpt_path.exists():
        ckpt = load_checkpoint(ckpt_path)
        if ckpt.get("fingerprint") == fp and ckpt["epoch"] < cfg.epochs:
            model.load_state_dict(ckpt["model"])
            ema.ema.load_state_dict(ckpt["ema"])
            ema.updates = int(ckpt["ema_updates"])
            optimizer.load_state_dict(ckpt["optimizer"])
            _set_rng_state(ckpt["rng"])
            start_epoch, history = int(ckpt["epoch"]), list(ckpt["history"])
            init_report = ckpt.get("init")
            print(f"resuming {ckpt_path} after epoch {start_epoch}/{cfg.epochs}")

    anchors = make_anchors((cfg.input_size, cfg.input_size), model.strides, device=device)
    bar = tqdm(total=cfg.epochs * iters_per_epoch, initial=start_epoch * iters_per_epoch, unit="it",
               disable=not progress, dynamic_ncols=True)
    t0, images_seen = time.perf_counter(), 0
    last_epoch = cfg.epochs if stop_after_epochs is None else min(cfg.epochs, start_epoch + stop_after_epochs)
    for epoch in range(start_epoch, last_epoch):
        final_phase = epoch >= cfg.epochs - cfg.no_aug_epochs
        aug = None if final_phase else cfg.augment
        set_train_mode(model, cfg.trainable)
        sums = dict.fromkeys(LOSS_KEYS, 0.0)
        n_iter = 0
        batches = prefetch(iter_batches(source.samples_for_epoch(epoch), cfg.batch, cfg.input_size, aug=aug,
                                        seed=cfg.seed, epoch=epoch), cfg.workers)
        for i, batch in enumerate(batches):
            lr = learning_rate(epoch * iters_per_epoch + i, iters_per_epoch, cfg)
            for group in optimizer.param_groups:
                group["lr"] = lr
            raw = model(batch.images.to(device))
            losses = yolox_loss(raw, batch.labels, anchors, num_classes, use_l1=final_phase, codec=codec,
                                w_de=w_de)
            if not torch.isfinite(losses["total"]):
                raise FloatingPointError(f"non-finite loss at epoch {epoch + 1}, iteration {i + 1}: "
                                         f"{ {k: float(v) for k, v in losses.items()} }")
            optimizer.zero_grad(set_to_none=True)
            losses["total"].backward()
            optimizer.step()
            ema.update(model)
            n_iter += 1
            images_seen += batch.images.shape[0]
            for k in LOSS_KEYS:
                sums[k] += float(losses[k].detach())
            bar.set_description(f"epoch {epoch + 1}/{cfg.epochs}")
            bar.set_postfix({k: f"{float(losses[k].detach()):.3f}" for k in LOSS_KEYS if k != "de" or codec is not None}
                            | {"lr": f"{lr:.2e}"}, refresh=False)
            bar.update(1)
        history.append({"epoch": epoch + 1, "iterations": n_iter,
                        **{k: sums[k] / max(n_iter, 1) for k in LOSS_KEYS}})
        save_checkpoint(ckpt_path, {
            "fingerprint": fp, "epoch": epoch + 1, "iteration": (epoch + 1) * iters_per_epoch,
            "model": model.state_dict(), "ema": ema.ema.state_dict(), "ema_updates": ema.updates,
            "optimizer": optimizer.state_dict(), "rng": _rng_state(), "history": history,
            "network": asdict(model.config), "init": dict(init_report or {}),
        })
    bar.close()
    elapsed = time.perf_counter() - t0
    if images_seen and progress:
        print(f"trained {images_seen} images in {elapsed:.0f} s: {images_seen / elapsed:.2f} images/s")
    return {
        "epochs": cfg.epochs, "epochs_done": len(history), "iters_per_epoch": iters_per_epoch,
        "images_per_epoch": source.num_samples, "input_size": cfg.input_size, "batch": cfg.batch,
        "history": history, "init": dict(init_report or {}),
    }


def initialise(model: nn.Module, init: str | None = None, coco_weights: str | None = None) -> dict[str, Any]:
    """Optional starting weights: official COCO YOLOX-Tiny weights, then/or one of our checkpoints."""
    report: dict[str, Any] = {}
    if coco_weights:
        report["coco"] = load_coco_weights(model, coco_weights)
    if init:
        report["checkpoint"] = init_from_checkpoint(model, init)
    for what, r in report.items():
        print(f"init from {r['source']}: loaded {r['loaded']}/{r['total']} tensors; "
              f"left at init: {len(r['left_at_init'])} ({', '.join(r['left_at_init'][:4])}"
              f"{', ...' if len(r['left_at_init']) > 4 else ''})")
    return report


def _depth_head_loaded(report: Mapping[str, Any]) -> bool:
    return any("head.depth_pred.bias" not in r["left_at_init"] for r in report.values())


def set_threads() -> None:
    torch.set_num_threads(os.cpu_count() or 1)


def train_variant(variant, train_shards: str | Path, out_dir: str | Path, *, coco_weights: str | None = None,
                  resume: bool = True, progress: bool = True) -> dict[str, Any]:
    """Train one registry variant on a split's shards into ``out_dir`` (last.pt + train_summary.json)."""
    import json

    from models.data import shard_source
    from models.variants import build_codec, build_model

    set_threads()
    cfg = TrainConfig.from_params(variant.train)
    torch.manual_seed(cfg.seed)
    random.seed(cfg.seed)
    codec = build_codec(variant)
    model = build_model(variant, codec)
    init_report = initialise(model, variant.init, coco_weights)
    if codec is not None and not _depth_head_loaded(init_report):
        # a fresh depth head starts at the codec's prior depth (350 m) instead of an encoding's zero
        with torch.no_grad():
            model.head.depth_pred.bias.copy_(codec.initial_bias().expand_as(model.head.depth_pred.bias))
    summary = fit(model, shard_source(str(train_shards), cfg.seed), cfg, out_dir, codec=codec, w_de=variant.w_de,
                  extra_fingerprint={"variant": variant.name, "depth": variant.depth, "init": variant.init,
                                     "coco_weights": coco_weights},
                  resume=resume, init_report=init_report, progress=progress)
    summary = {"variant": variant.name, **summary}
    Path(out_dir, "train_summary.json").write_text(json.dumps(summary, indent=2, sort_keys=True) + "\n")
    return summary
