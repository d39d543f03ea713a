"""Conv + BatchNorm folded into one conv for inference (YOLOX's ``fuse_model``): the same function of the input
to float rounding, one pass over memory less per block. Training never sees it: checkpoints keep the BN layers.

On a 2-core CPU, a batch of 8 at 320 px in channels_last runs about 1.2x faster fused (bench.bench_inference).
"""

from __future__ import annotations

import copy

import torch
from torch import nn

from models.network.blocks import BaseConv


@torch.no_grad()
def fold_batchnorm(conv: nn.Conv2d, bn: nn.BatchNorm2d) -> nn.Conv2d:
    """``bn(conv(x))`` with BN's running statistics as one conv with a bias."""
    scale = bn.weight / torch.sqrt(bn.running_var + bn.eps)
    fused = nn.Conv2d(conv.in_channels, conv.out_channels, conv.kernel_size, conv.stride, conv.padding,
                      conv.dilation, conv.groups, bias=True, padding_mode=conv.padding_mode)
    fused = fused.to(device=conv.weight.device, dtype=conv.weight.dtype)
    fused.weight.copy_(conv.weight * scale.reshape(-1, 1, 1, 1))
    bias = conv.bias if conv.bias is not None else torch.zeros_like(bn.running_mean)
    fused.bias.copy_((bias - bn.running_mean) * scale + bn.bias)
    return fused


def fuse_model(model: nn.Module) -> nn.Module:
    """An eval-mode copy of ``model`` whose conv-BN-SiLU blocks are conv-SiLU (``model`` itself is left as it is)."""
    fused = copy.deepcopy(model).eval()
    for module in fused.modules():
        if isinstance(module, BaseConv) and isinstance(module.bn, nn.BatchNorm2d):
            module.conv = fold_batchnorm(module.conv, module.bn)
            module.bn = nn.Identity()
    for p in fused.parameters():
        p.requires_grad_(False)
    return fused
