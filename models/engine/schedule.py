"""YOLOX's 'warmcos' learning-rate schedule and its SGD parameter groups; what part of the model learns."""

from __future__ import annotations

import math
from typing import Any

from torch import nn

TRAINABLE = ("all", "depth_head")
DEPTH_HEAD_PREFIXES = ("head.depth_convs.", "head.depth_pred.")


def learning_rate(iteration: int, iters_per_epoch: int, cfg: Any) -> float:
    """YOLOX's 'warmcos' schedule at a (0-based) global iteration; lr = lr_per_image * (global) batch."""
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
