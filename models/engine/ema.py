"""Exponential moving average of the weights (YOLOX's ``ModelEMA``): the weights predictions are made with."""

from __future__ import annotations

import copy
import math

import torch
from torch import nn


def unwrap(model: nn.Module) -> nn.Module:
    """The plain module inside a DistributedDataParallel wrapper (checkpoints and EMA never see ``module.``)."""
    return model.module if isinstance(model, nn.parallel.DistributedDataParallel) else model


class ModelEMA:
    """Exponential moving average of all float state (weights and BN statistics), YOLOX's ramped decay."""

    def __init__(self, model: nn.Module, decay: float, updates: int = 0, only: tuple[str, ...] | None = None):
        """``only``: the state-name prefixes that learn (a frozen detector's weights are kept as they are, bit for
        bit, instead of being averaged with themselves to float rounding)."""
        self.ema = copy.deepcopy(unwrap(model)).eval()
        self.only = only
        for p in self.ema.parameters():
            p.requires_grad_(False)
        self.decay = decay
        self.updates = updates

    @torch.no_grad()
    def update(self, model: nn.Module) -> None:
        self.updates += 1
        d = self.decay * (1 - math.exp(-self.updates / 2000))
        msd = unwrap(model).state_dict()
        floats, float_src = [], []
        for k, v in self.ema.state_dict().items():
            if self.only is not None and not k.startswith(self.only):
                continue
            if v.dtype.is_floating_point:
                floats.append(v)
                float_src.append(msd[k].detach())
            else:
                v.copy_(msd[k])
        # one fused call over all tensors: the per-tensor Python loop cost a few % of a CPU step
        torch._foreach_mul_(floats, d)
        torch._foreach_add_(floats, float_src, alpha=1 - d)
