"""The decoupled YOLOX head, plus the optional depth head of the paper.

Per FPN level: a 1x1 stem to 96 channels, then a classification branch (two 3x3 convs -> class logits) and a
regression branch (two 3x3 convs -> 4 box values and 1 objectness logit). The depth head is built like the
classification branch but ONE instance is SHARED by all three levels (PAPER.md): it reads each level's stem output.

Output channels per anchor, in this order: box (4: dx, dy, log w, log h in stride units), objectness (1),
class logits (num_classes), raw depth outputs (depth_outputs, absent when 0).
"""

from __future__ import annotations

import math

import torch
from torch import nn

from models.network.blocks import BaseConv, conv_block
from models.network.pafpn import IN_CHANNELS

STRIDES = (8, 16, 32)
PRIOR_PROB = 1e-2  # initial objectness/class probability, so that early losses are not dominated by negatives


class YOLOXHead(nn.Module):
    def __init__(self, num_classes: int, width: float, depth_outputs: int = 0, depthwise: bool = False,
                 strides: tuple[int, ...] = STRIDES):
        super().__init__()
        Conv = conv_block(depthwise)
        hidden = int(256 * width)  # 96 for Tiny
        self.num_classes = num_classes
        self.depth_outputs = depth_outputs
        self.strides = tuple(strides)
        self.stems = nn.ModuleList()
        self.cls_convs = nn.ModuleList()
        self.reg_convs = nn.ModuleList()
        self.cls_preds = nn.ModuleList()
        self.reg_preds = nn.ModuleList()
        self.obj_preds = nn.ModuleList()
        for c in IN_CHANNELS[: len(strides)]:
            self.stems.append(BaseConv(int(c * width), hidden, 1, 1))
            self.cls_convs.append(nn.Sequential(Conv(hidden, hidden, 3, 1), Conv(hidden, hidden, 3, 1)))
            self.reg_convs.append(nn.Sequential(Conv(hidden, hidden, 3, 1), Conv(hidden, hidden, 3, 1)))
            self.cls_preds.append(nn.Conv2d(hidden, num_classes, 1))
            self.reg_preds.append(nn.Conv2d(hidden, 4, 1))
            self.obj_preds.append(nn.Conv2d(hidden, 1, 1))
        if depth_outputs > 0:
            self.depth_convs = nn.Sequential(Conv(hidden, hidden, 3, 1), Conv(hidden, hidden, 3, 1))
            self.depth_pred = nn.Conv2d(hidden, depth_outputs, 1)
        self.initialize_biases()

    def initialize_biases(self, prior_prob: float = PRIOR_PROB, convs: list[nn.Conv2d] | None = None) -> None:
        """The prior-probability bias on the class and objectness predictors (or only on ``convs``)."""
        bias = -math.log((1 - prior_prob) / prior_prob)
        for conv in convs if convs is not None else list(self.cls_preds) + list(self.obj_preds):
            nn.init.constant_(conv.bias, bias)

    def reset_class_layers(self) -> None:
        """Fresh class predictors (used after loading weights trained for another class set); the objectness
        predictors keep the loaded weights and biases."""
        for conv in self.cls_preds:
            conv.reset_parameters()
        self.initialize_biases(convs=list(self.cls_preds))

    def forward_levels(self, features: tuple[torch.Tensor, ...], with_depth: bool = True) -> list[torch.Tensor]:
        """One map [B, 5 + num_classes + depth_outputs, H/s, W/s] per level (no depth channels when not
        ``with_depth``: predicting evaluates the depth head at the kept detections only, ``depth_at``)."""
        outputs = []
        for i, x in enumerate(features):
            x = self.stems[i](x)
            cls_feat = self.cls_convs[i](x)
            reg_feat = self.reg_convs[i](x)
            parts = [self.reg_preds[i](reg_feat), self.obj_preds[i](reg_feat), self.cls_preds[i](cls_feat)]
            if self.depth_outputs > 0 and with_depth:
                parts.append(self.depth_pred(self.depth_convs(x)))
            outputs.append(torch.cat(parts, dim=1))
        return outputs

    def forward(self, features: tuple[torch.Tensor, ...], with_depth: bool = True) -> torch.Tensor:
        """Raw outputs of all levels flattened: [B, A, 5 + num_classes + depth_outputs], stride 8 anchors first."""
        return torch.cat([o.flatten(2) for o in self.forward_levels(features, with_depth)], dim=2).permute(0, 2, 1)

    def depth_at(self, stems: list[torch.Tensor], anchors: torch.Tensor) -> torch.Tensor:
        """[N, depth_outputs]: the shared depth head's raw outputs at N ``anchors`` ([N, 2]: image in the batch,
        anchor in forward's order) of the stem outputs ``stems`` (one [B, C, H, W] per level). Forward's depth
        channels at those anchors, to float rounding, computed on each anchor's receptive field alone: after NMS
        a frame keeps a few detections of its thousands of anchors."""
        out = stems[0].new_zeros((len(anchors), self.depth_outputs))
        start = 0
        for stem in stems:
            h, w = stem.shape[2:]
            here = ((anchors[:, 1] >= start) & (anchors[:, 1] < start + h * w)).nonzero()[:, 0]
            if len(here):
                cell = anchors[here, 1] - start
                out[here] = self._depth_windows(stem, anchors[here, 0], cell // w, cell % w)
            start += h * w
        return out

    def _depth_windows(self, stem: torch.Tensor, image: torch.Tensor, y: torch.Tensor,
                       x: torch.Tensor) -> torch.Tensor:
        """The depth head on the (2L + 1)^2 stem window around each cell (L 3x3 blocks): each block spoils the
        window's outer ring (its own zero padding), which is cut off; what lies outside the map is zeroed before
        the next block, as the full map's padding has it."""
        radius = len(self.depth_convs)
        size = 2 * radius + 1
        offsets = torch.arange(size, device=stem.device)
        rows, cols = y[:, None] + offsets, x[:, None] + offsets          # in the map padded by ``radius``
        padded = torch.nn.functional.pad(stem, (radius,) * 4)
        # The windows in the stem's layout, as the full maps run (a 1x1 weight cannot tell NHWC from NCHW)
        layout = torch.channels_last if not stem.is_contiguous() and stem.is_contiguous(
            memory_format=torch.channels_last) else torch.contiguous_format
        z = padded[image[:, None, None], :, rows[:, :, None], cols[:, None, :]]     # [N, size, size, C]
        z = z.permute(0, 3, 1, 2).contiguous(memory_format=layout)
        h, w = stem.shape[2:]
        for i, block in enumerate(self.depth_convs, 1):
            z = block(z)[:, :, 1:-1, 1:-1]
            r = radius - i
            if r:
                inside = (((rows[:, i:size - i] - radius >= 0) & (rows[:, i:size - i] - radius < h))[:, :, None]
                          & ((cols[:, i:size - i] - radius >= 0) & (cols[:, i:size - i] - radius < w))[:, None, :])
                z = z * inside[:, None].to(z.dtype)
        return self.depth_pred(z).flatten(1)
