"""The YOLOX detector loss, unchanged (w_loc 5, w_obj 1, w_cls 1, + L1 in the final epochs), plus the depth loss.

L = L_OD + w_DE * L_DE. L_DE is the depth codec's loss over the foreground anchors whose SimOTA-matched ground
truth has a known range (a NaN range contributes nothing), so unplanned objects and ranges stripped by the label
fix still train the detector but not the depth head.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch
import torch.nn.functional as F

from models.assign.simota import simota_assign
from models.decode import Anchors, decode_boxes

W_LOC = 5.0
L1_EPS = 1e-8

# Columns of a label row (input pixels): class index, box centre/size, range in metres (NaN when unknown).
LABEL_CLASS, LABEL_BOX, LABEL_RANGE = 0, slice(1, 5), 5


def iou_loss(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """YOLOX's IoU loss, 1 - IoU^2, per row of cxcywh boxes."""
    tl = torch.maximum(pred[:, :2] - pred[:, 2:] / 2, target[:, :2] - target[:, 2:] / 2)
    br = torch.minimum(pred[:, :2] + pred[:, 2:] / 2, target[:, :2] + target[:, 2:] / 2)
    inter = (br - tl).clamp(min=0).prod(1)
    union = pred[:, 2:].prod(1) + target[:, 2:].prod(1) - inter
    iou = inter / (union + 1e-16)
    return 1 - iou ** 2


def l1_targets(gt_boxes: torch.Tensor, anchors: Anchors, fg_mask: torch.Tensor) -> torch.Tensor:
    """The raw-output values that would decode exactly to the matched gt boxes."""
    s = anchors.strides[fg_mask][:, None]
    xy = gt_boxes[:, :2] / s - anchors.grid[fg_mask]
    wh = torch.log(gt_boxes[:, 2:] / s + L1_EPS)
    return torch.cat((xy, wh), 1)


@dataclass
class Targets:
    """SimOTA's assignment of one batch: the foreground anchors and what each one is trained towards."""
    fg_mask: torch.Tensor           # [B, A] bool
    cls: torch.Tensor               # [n_fg, C]: one-hot class x matched IoU
    box: torch.Tensor               # [n_fg, 4] matched gt boxes (cxcywh, input px)
    range_m: torch.Tensor           # [n_fg] matched gt range, NaN when unknown (L_DE skips it)
    l1: torch.Tensor | None = None  # [n_fg, 4] raw-output targets of the L1 loss (use_l1 only)


def assign_targets(raw: torch.Tensor, labels: list[torch.Tensor], anchors: Anchors, num_classes: int, *,
                   use_l1: bool = False) -> Targets:
    """SimOTA per image on the detached 2D outputs (the depth outputs play no part in the assignment)."""
    boxes = decode_boxes(raw[..., :4], anchors).detach()
    obj_logits = raw[..., 4].detach()
    cls_logits = raw[..., 5:5 + num_classes].detach()
    fg_masks, cls_t, box_t, l1_t, range_t = [], [], [], [], []
    for b in range(raw.shape[0]):
        gt = labels[b].to(raw.device, raw.dtype)
        assignment = simota_assign(boxes[b], cls_logits[b], obj_logits[b],
                                   gt[:, LABEL_BOX], gt[:, LABEL_CLASS].long(), anchors.centres, anchors.strides)
        fg = assignment.fg_mask
        matched = gt[assignment.matched_gt]
        fg_masks.append(fg)
        cls_t.append(F.one_hot(matched[:, LABEL_CLASS].long(), num_classes).to(raw.dtype)
                     * assignment.matched_iou[:, None].to(raw.dtype))
        box_t.append(matched[:, LABEL_BOX])
        range_t.append(matched[:, LABEL_RANGE])
        if use_l1:
            l1_t.append(l1_targets(matched[:, LABEL_BOX], anchors, fg))
    return Targets(torch.stack(fg_masks), torch.cat(cls_t), torch.cat(box_t), torch.cat(range_t),
                   torch.cat(l1_t) if use_l1 else None)


def detector_losses(raw: torch.Tensor, targets: Targets, anchors: Anchors, num_classes: int) -> dict[str, torch.Tensor]:
    """L_OD's parts (iou, obj, cls, l1: zero unless ``targets.l1``), each already weighted and divided by num_fg."""
    boxes = decode_boxes(raw[..., :4], anchors)
    fg_mask = targets.fg_mask
    num_fg = max(int(fg_mask.sum()), 1)
    cls_logits = raw[..., 5:5 + num_classes]
    loss_iou = W_LOC * iou_loss(boxes[fg_mask], targets.box).sum() / num_fg
    loss_obj = F.binary_cross_entropy_with_logits(raw[..., 4], fg_mask.to(raw.dtype), reduction="sum") / num_fg
    loss_cls = F.binary_cross_entropy_with_logits(cls_logits[fg_mask], targets.cls, reduction="sum") / num_fg
    zero = raw.sum() * 0.0  # keeps the graph connected when a part is off
    loss_l1 = zero if targets.l1 is None else \
        F.l1_loss(raw[..., :4][fg_mask], targets.l1, reduction="sum") / num_fg
    return {"iou": loss_iou, "obj": loss_obj, "cls": loss_cls, "l1": loss_l1}


def depth_loss(depth_fg: torch.Tensor, range_m: torch.Tensor, codec: Any) -> torch.Tensor:
    """L_DE over the foreground anchors' depth outputs [n_fg, D] whose matched range is known."""
    known = torch.isfinite(range_m)
    return codec.loss(depth_fg[known], range_m[known])


def yolox_loss(raw: torch.Tensor, labels: list[torch.Tensor], anchors: Anchors, num_classes: int, *,
               use_l1: bool = False, codec: Any = None, w_de: float = 0.0) -> dict[str, torch.Tensor]:
    """raw [B, A, 5 + C + D] head outputs; labels: one [n_i, 6] tensor per image (see LABEL_*).

    Returns the total loss and its parts (iou, obj, cls, l1, de, each already weighted as summed) plus num_fg.
    """
    targets = assign_targets(raw, labels, anchors, num_classes, use_l1=use_l1)
    parts = detector_losses(raw, targets, anchors, num_classes)
    loss_de = raw.sum() * 0.0
    if codec is not None:
        loss_de = depth_loss(raw[..., 5 + num_classes:][targets.fg_mask], targets.range_m, codec)
    total = parts["iou"] + parts["obj"] + parts["cls"] + parts["l1"] + w_de * loss_de
    return {"total": total, **parts, "de": loss_de, "num_fg": torch.tensor(float(targets.fg_mask.sum()))}
