"""Model size and cost: parameters and GFLOPs (torch.utils.flop_counter) of a variant at an input size.

Convention: torch's FlopCounterMode counts a multiply-add as 2 FLOPs; batch 1, a square input. PAPER.md: the paper's
GFLOPs column equals this count at 1232 x 1232 (a quarter of the pixels of its 2464 x 2464 input), e.g. 2D only
223.2 GFLOPs at 2464 here vs 56.1 in the paper.
"""

from __future__ import annotations

from typing import Any

import torch
from torch.utils.flop_counter import FlopCounterMode

from models.network.yolox import count_parameters

CONVENTION = "torch.utils.flop_counter: 1 multiply-add = 2 FLOPs; batch 1; {n}x{n} input"


@torch.no_grad()
def count_gflops(model: torch.nn.Module, input_size: int) -> float:
    model.eval()
    device = next(model.parameters()).device
    with FlopCounterMode(display=False) as counter:
        model(torch.zeros(1, 3, input_size, input_size, device=device))
    return counter.get_total_flops() / 1e9


def model_info(variant, input_size: int | None = None) -> dict[str, Any]:
    """Parameters and GFLOPs of a registry variant (input size: the variant's train.input_size by default)."""
    from models.build import build_codec, build_model

    codec = build_codec(variant)
    model = build_model(variant, codec)
    n = int(input_size or variant.train.get("input_size", 320))
    return {
        "variant": variant.name,
        "parameters": count_parameters(model),
        "depth_outputs": model.config.depth_outputs,
        "gflops": round(count_gflops(model, n), 4),
        "gflops_convention": CONVENTION.format(n=n),
        "input_size": n,
    }
