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

    def __init__(self, model: nn.Module, decay: float, updates: int = 0, only: tuple[str, ...] | None = None,
                 ramp: float = 2000.0):
        """The decay after ``n`` updates is ``decay * (1 - exp(-n / ramp))`` (YOLOX: ramp 2000, for runs of 10^5
        steps; a run of a few hundred steps at that ramp averages almost nothing). ``only``: the state-name prefixes
        that learn (a frozen detector's weights are kept as they are, bit for bit, instead of being averaged with
        themselves to float rounding)."""
        self.ema = copy.deepcopy(unwrap(model)).eval()
        self.only = only
        for p in self.ema.parameters():
            p.requires_grad_(False)
        self.decay = decay
        self.ramp = ramp
        self.updates = updates
        self._pairs: tuple[int, list, list, list, list] | None = None

    def _state_pairs(self, model: nn.Module) -> tuple[list, list, list, list]:
        """(EMA floats, model floats, EMA others, model others): the tensors updated, matched by name once per model
        (state_dict gives the module's own tensors, which training updates in place; building the two dicts at every
        step cost more than a depth head's whole update)."""
        if self._pairs is None or self._pairs[0] != id(model):
            msd = model.state_dict()
            floats, float_src, others, other_src = [], [], [], []
            for k, v in self.ema.state_dict().items():
                if self.only is not None and not k.startswith(self.only):
                    continue
                (floats if v.dtype.is_floating_point else others).append(v)
                (float_src if v.dtype.is_floating_point else other_src).append(msd[k].detach())
            self._pairs = (id(model), floats, float_src, others, other_src)
        return self._pairs[1:]

    @torch.no_grad()
    def update(self, model: nn.Module) -> None:
        self.updates += 1
        d = self.decay * (1 - math.exp(-self.updates / self.ramp))
        floats, float_src, others, other_src = self._state_pairs(unwrap(model))
        for v, src in zip(others, other_src):
            v.copy_(src)
        # one fused call over all tensors: the per-tensor Python loop cost a few % of a CPU step
        torch._foreach_mul_(floats, d)
        torch._foreach_add_(floats, float_src, alpha=1 - d)
