"""From raw head outputs to boxes: the grid decode, and the way back through the letterbox to frame pixels."""

from __future__ import annotations

from dataclasses import dataclass

import torch


@dataclass(frozen=True)
class Anchors:
    grid: torch.Tensor     # [A, 2] cell indices (x, y) of each anchor, stride 8 level first
    strides: torch.Tensor  # [A]

    @property
    def centres(self) -> torch.Tensor:
        """Pixel centre of each cell: the centre prior of SimOTA."""
        return (self.grid + 0.5) * self.strides[:, None]


def make_anchors(input_hw: tuple[int, int], strides: tuple[int, ...], device=None,
                 dtype=torch.float32) -> Anchors:
    grids, stride_list = [], []
    for s in strides:
        h, w = -(-input_hw[0] // s), -(-input_hw[1] // s)  # ceil, as the stride-2 convs produce
        yy, xx = torch.meshgrid(torch.arange(h, device=device), torch.arange(w, device=device), indexing="ij")
        grids.append(torch.stack((xx, yy), -1).reshape(-1, 2).to(dtype))
        stride_list.append(torch.full((h * w,), float(s), device=device, dtype=dtype))
    return Anchors(torch.cat(grids), torch.cat(stride_list))


def decode_boxes(raw_box: torch.Tensor, anchors: Anchors) -> torch.Tensor:
    """raw [..., A, 4] (dx, dy, log w, log h in stride units) -> boxes [..., A, 4] cxcywh in input pixels."""
    s = anchors.strides[:, None]
    xy = (raw_box[..., :2] + anchors.grid) * s
    wh = torch.exp(raw_box[..., 2:4].clamp(max=20.0)) * s  # clamp: a wild early logit must not give inf
    return torch.cat((xy, wh), dim=-1)


def decode_outputs(raw: torch.Tensor, anchors: Anchors, num_classes: int) -> dict[str, torch.Tensor]:
    """raw [B, A, 5 + C + D] -> boxes (cxcywh, input px), obj / cls probabilities, raw depth outputs."""
    return {
        "boxes": decode_boxes(raw[..., :4], anchors),
        "obj": raw[..., 4].sigmoid(),
        "cls": raw[..., 5:5 + num_classes].sigmoid(),
        "depth_raw": raw[..., 5 + num_classes:],
    }


def cxcywh_to_xyxy(b: torch.Tensor) -> torch.Tensor:
    return torch.cat((b[..., :2] - b[..., 2:] / 2, b[..., :2] + b[..., 2:] / 2), dim=-1)


def to_frame_pixels(boxes_xyxy: torch.Tensor, ratio: float | tuple[float, float], offset: tuple[float, float],
                    frame_wh: tuple[int, int]) -> torch.Tensor:
    """Input-pixel boxes -> frame-pixel boxes, undoing the resize (``ratio``: one for letterbox, (x, y) for
    stretch) and the paste at ``offset``, clipping to the frame."""
    rx, ry = ratio if isinstance(ratio, (tuple, list)) else (ratio, ratio)
    ox, oy = offset
    out = boxes_xyxy.clone()
    out[..., 0::2] = ((out[..., 0::2] - ox) / rx).clamp(0, frame_wh[0])
    out[..., 1::2] = ((out[..., 1::2] - oy) / ry).clamp(0, frame_wh[1])
    return out
