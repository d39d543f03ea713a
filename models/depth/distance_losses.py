"""Distance losses of the regression and Soft-Argmax heads (paper section 4.2): Smooth L1, MSE and berHu.

Every loss takes predictions and targets of shape [N] and returns the mean over the N rows; N == 0 gives a zero
that is still connected to `pred`, so a batch without ranged objects backpropagates cleanly.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import Tensor

LossFn = Callable[[Tensor, Tensor], Tensor]

BERHU_C_FRACTION = 0.2      # Laina et al.: c = max|residual| / 5
BERHU_C_MIN = 1e-12         # c = 0 (every residual zero) would divide by zero in the quadratic branch


def _mean(values: Tensor, pred: Tensor) -> Tensor:
    return values.mean() if values.numel() else pred.sum() * 0.0


def smooth_l1(pred: Tensor, target: Tensor, beta: float = 1.0) -> Tensor:
    """0.5 r^2 / beta where |r| < beta, else |r| - 0.5 beta (beta = 1 as in the paper)."""
    r = (pred - target).abs()
    return _mean(torch.where(r < beta, 0.5 * r * r / beta, r - 0.5 * beta), pred)


def mse(pred: Tensor, target: Tensor) -> Tensor:
    return _mean((pred - target) ** 2, pred)


def berhu(pred: Tensor, target: Tensor, c_fraction: float = BERHU_C_FRACTION) -> Tensor:
    """Reverse Huber: |r| where |r| <= c, else (r^2 + c^2) / (2c), c = c_fraction * max|r| over the batch.

    c is detached (a pseudo-constant, as in Laina et al.) and kept above BERHU_C_MIN: with all residuals zero every
    row takes the |r| branch, so the loss is exactly 0 and the gradient is finite (0).
    """
    r = (pred - target).abs()
    if r.numel() == 0:
        return pred.sum() * 0.0
    c = (c_fraction * r.detach().max()).clamp(min=BERHU_C_MIN)
    return torch.where(r <= c, r, (r * r + c * c) / (2.0 * c)).mean()


LOSSES: dict[str, LossFn] = {"sl1": smooth_l1, "mse": mse, "berhu": berhu}
