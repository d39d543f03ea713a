"""Depth bin classification (paper section 3.3): 8 classes = the 7 bins of 100 m over [0, 700) + the overflow bin.

The bins themselves live in pipeline.depthbins (one source for heads, metrics and figures); this module only turns
them into torch targets, losses and decodings.

- CE: softmax + cross-entropy against the target class.
- Soft-Argmax: SA(y, beta) = sum_i i * softmax(beta * y)_i, a differentiable bin index; the loss is SL1 or MSE
  between that index and the target index.
- Decode: argmax -> bin centre (pipeline.depthbins.CENTRES_M; the overflow class decodes to 750 m).
  The returned probabilities are the distribution the loss trained: softmax(y) for CE, softmax(beta * y) for
  Soft-Argmax (same argmax; it matters for bin interpolation, which reads the probabilities' shape).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor

from models.depth.distance_losses import LossFn
from pipeline import depthbins

NUM_CLASSES = depthbins.NUM_CLASSES
SOFT_ARGMAX_BETA = 3.0


def bin_targets(target_m: Tensor) -> Tensor:
    """Class index (int64, 0..7) of every range, by pipeline.depthbins.bin_index; an unknown range is an error."""
    idx = depthbins.bin_index(target_m.detach().to("cpu", torch.float64).numpy())
    if (idx < 0).any():
        raise ValueError("depth targets must be finite ranges in metres (rows without a range carry no depth loss)")
    return torch.from_numpy(idx).to(target_m.device)


def bin_centres(index: Tensor, dtype: torch.dtype = torch.float32) -> Tensor:
    centres = torch.as_tensor(depthbins.CENTRES_M, dtype=dtype, device=index.device)
    return centres[index]


def cross_entropy(raw: Tensor, target_idx: Tensor) -> Tensor:
    if raw.shape[0] == 0:
        return raw.sum() * 0.0
    return F.cross_entropy(raw, target_idx)


def soft_argmax(raw: Tensor, beta: float = SOFT_ARGMAX_BETA) -> Tensor:
    """sum_i i * softmax(beta * raw)_i over the last dimension."""
    index = torch.arange(raw.shape[-1], dtype=raw.dtype, device=raw.device)
    return (torch.softmax(beta * raw, dim=-1) * index).sum(dim=-1)


def soft_argmax_loss(raw: Tensor, target_idx: Tensor, distance: LossFn, beta: float = SOFT_ARGMAX_BETA) -> Tensor:
    return distance(soft_argmax(raw, beta), target_idx.to(raw.dtype))


def decode(raw: Tensor, beta: float = 1.0) -> tuple[Tensor, Tensor]:
    """(depth [m] of the argmax bin's centre, probabilities softmax(beta * raw))."""
    probs = torch.softmax(beta * raw, dim=-1)
    return bin_centres(raw.argmax(dim=-1), raw.dtype), probs

