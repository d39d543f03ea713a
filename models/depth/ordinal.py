"""Ordinal regression of the depth bin (DORN, Fu et al. 2018), applied per object (paper section 4.2).

The label l in 0..7 is the class of pipeline.depthbins (7 bins of 100 m + overflow). K = 7 binary classifiers:
classifier k (k = 0..6) answers "l > k" from the interleaved channel pair (2k, 2k+1); P_k = softmax(pair)[1],
i.e. channel 2k+1 is "yes". So 2K = 14 outputs.

  loss   = -( sum_{k < l} log P_k + sum_{k >= l} log(1 - P_k) )   summed over k, mean over objects
  decode   l = count(P_k >= 0.5), depth = centre of bin l

Both log-terms come from log_softmax of the pair, so they are exact and never -inf for finite outputs; nothing
clamps the logits (public DORN code clamps, which zeroes the gradient of confident mistakes). Targets use a strict
"l > k" (public code's "<=" shifts every label by one bin).

Per-bin probabilities, for bin interpolation and the predictions table (decided here):
  P(l = i) = P_{i-1} - P_i  with P_{-1} = 1 and P_7 = 0,
clipped at 0 (the K classifiers are independent, so P_k need not decrease in k) and renormalised. Before
clipping the terms telescope to 1, so the sum after clipping is >= 1 and renormalising is always defined.
The argmax of these probabilities can differ from the counting decode when the P_k are not monotone; depth_m
follows the counting decode, as in DORN.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor

from models.depth.classification import bin_centres
from pipeline import depthbins

NUM_CLASSIFIERS = depthbins.NUM_BINS          # K = 7: "l > 0", ..., "l > 6"
NUM_OUTPUTS = 2 * NUM_CLASSIFIERS             # 14


def _pair_log_probs(raw: Tensor) -> tuple[Tensor, Tensor]:
    """(log P_k, log(1 - P_k)), each [N, K], from the interleaved channel pairs of raw [N, 2K]."""
    pairs = F.log_softmax(raw.reshape(raw.shape[0], NUM_CLASSIFIERS, 2), dim=-1)
    return pairs[..., 1], pairs[..., 0]


def ordinal_targets(label: Tensor) -> Tensor:
    """[N, K] bool: classifier k's target "l > k" for bin labels l in 0..7."""
    k = torch.arange(NUM_CLASSIFIERS, device=label.device)
    return label[:, None] > k[None, :]


def ordinal_loss(raw: Tensor, label: Tensor) -> Tensor:
    if raw.shape[0] == 0:
        return raw.sum() * 0.0
    log_p, log_not_p = _pair_log_probs(raw)
    per_classifier = torch.where(ordinal_targets(label), log_p, log_not_p)
    return -per_classifier.sum(dim=1).mean()


def exceed_probs(raw: Tensor) -> Tensor:
    """P_k = P(l > k), [N, K]."""
    return _pair_log_probs(raw)[0].exp()


def bin_probs(p_exceed: Tensor) -> Tensor:
    """Per-bin probabilities [N, K+1] from P_k (see the module docstring)."""
    n = p_exceed.shape[0]
    ones = p_exceed.new_ones(n, 1)
    zeros = p_exceed.new_zeros(n, 1)
    cumulative = torch.cat([ones, p_exceed, zeros], dim=1)        # P_{-1} = 1, P_0 .. P_6, P_7 = 0
    p = (cumulative[:, :-1] - cumulative[:, 1:]).clamp(min=0.0)
    return p / p.sum(dim=1, keepdim=True)


def decode(raw: Tensor) -> tuple[Tensor, Tensor]:
    """(depth [m] = centre of bin count(P_k >= 0.5), per-bin probabilities [N, 8])."""
    pairs = raw.reshape(raw.shape[0], NUM_CLASSIFIERS, 2)
    # P_k >= 0.5 exactly when the "yes" logit is not below the "no" logit; comparing logits avoids a rounding
    # error of exp(log_softmax) deciding a tie.
    label = (pairs[..., 1] >= pairs[..., 0]).sum(dim=1)
    return bin_centres(label, raw.dtype), bin_probs(exceed_probs(raw))
