"""YOLOX = PAFPN (with its CSPDarknet) + head, built from a variant's settings."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from models.network.head import STRIDES, YOLOXHead
from models.network.pafpn import YOLOPAFPN

NUM_CLASSES = 6  # pipeline.aot.CLASSES


@dataclass(frozen=True)
class NetworkConfig:
    depth: float = 0.33     # YOLOX-Tiny
    width: float = 0.375
    num_classes: int = NUM_CLASSES
    depth_outputs: int = 0  # 0: the 2D-only detector
    depthwise: bool = False


class YOLOX(nn.Module):
    def __init__(self, config: NetworkConfig = NetworkConfig()):
        super().__init__()
        self.config = config
        self.backbone = YOLOPAFPN(config.depth, config.width, config.depthwise)
        self.head = YOLOXHead(config.num_classes, config.width, config.depth_outputs, config.depthwise)

    @property
    def strides(self) -> tuple[int, ...]:
        return self.head.strides

    def forward(self, images: torch.Tensor, with_depth: bool = True) -> torch.Tensor:
        """images [B, 3, S, S] (0-255 floats, S a multiple of 32) -> raw outputs [B, A, 5 + C + D] (D = 0 when
        not ``with_depth``)."""
        return self.head(self.backbone(images), with_depth)

    def forward_levels(self, images: torch.Tensor) -> list[torch.Tensor]:
        return self.head.forward_levels(self.backbone(images))


def build_yolox(depth_outputs: int = 0, num_classes: int = NUM_CLASSES) -> YOLOX:
    """YOLOX-Tiny with an optional shared depth head of ``depth_outputs`` channels."""
    return YOLOX(NetworkConfig(num_classes=num_classes, depth_outputs=depth_outputs))


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())


__all__ = ["NUM_CLASSES", "STRIDES", "NetworkConfig", "YOLOX", "build_yolox", "count_parameters"]
