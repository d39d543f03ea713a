"""SimOTA label assignment (YOLOX): which anchors learn which ground-truth box.

1. Candidates: anchors whose centre lies inside a ground-truth box OR within ``center_radius`` strides of its
   centre (the centre/box prior).
2. Cost per (gt, candidate) = class cost + 3 * IoU cost + 1e5 * (not inside both the box and the centre region).
3. Dynamic k per gt: the sum of its top-10 candidate IoUs, truncated to an int, at least 1; the k cheapest
   candidates are taken. An anchor claimed by several gts keeps the cheapest one.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F

CENTER_RADIUS = 2.5
IOU_COST_WEIGHT = 3.0
OUTSIDE_COST = 1e5
TOPK_IOU = 10


@dataclass
class Assignment:
    fg_mask: torch.Tensor        # [A] bool: foreground anchors
    matched_gt: torch.Tensor     # [F] long: index of the gt of each foreground anchor (in fg_mask order)
    matched_iou: torch.Tensor    # [F] float: IoU between the prediction and its gt (the class target's soft label)

    @property
    def num_fg(self) -> int:
        return int(self.fg_mask.sum())


def box_iou_cxcywh(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Pairwise IoU [N, M] of boxes given as (cx, cy, w, h)."""
    a_tl, a_br = a[:, None, :2] - a[:, None, 2:] / 2, a[:, None, :2] + a[:, None, 2:] / 2
    b_tl, b_br = b[None, :, :2] - b[None, :, 2:] / 2, b[None, :, :2] + b[None, :, 2:] / 2
    wh = (torch.minimum(a_br, b_br) - torch.maximum(a_tl, b_tl)).clamp(min=0)
    inter = wh[..., 0] * wh[..., 1]
    union = a[:, None, 2:].prod(-1) + b[None, :, 2:].prod(-1) - inter
    return inter / union.clamp(min=1e-12)


def candidate_masks(gt_boxes: torch.Tensor, anchor_centres: torch.Tensor, anchor_strides: torch.Tensor,
                    center_radius: float = CENTER_RADIUS) -> tuple[torch.Tensor, torch.Tensor]:
    """(candidates [A] bool, in_box_and_centre [G, C] bool over the candidate columns)."""
    cx, cy = anchor_centres[:, 0][None], anchor_centres[:, 1][None]            # [1, A]
    g = gt_boxes[:, :, None]                                                    # [G, 4, 1]
    in_box = ((cx > g[:, 0] - g[:, 2] / 2) & (cx < g[:, 0] + g[:, 2] / 2)
              & (cy > g[:, 1] - g[:, 3] / 2) & (cy < g[:, 1] + g[:, 3] / 2))    # [G, A]
    r = center_radius * anchor_strides[None]
    in_centre = ((cx > g[:, 0] - r) & (cx < g[:, 0] + r) & (cy > g[:, 1] - r) & (cy < g[:, 1] + r))
    candidates = (in_box | in_centre).any(dim=0)
    both = (in_box & in_centre)[:, candidates]
    return candidates, both


def dynamic_k_matching(cost: torch.Tensor, ious: torch.Tensor, topk: int = TOPK_IOU) -> torch.Tensor:
    """matching [G, C] bool: each gt takes its dynamic-k cheapest candidates; conflicts go to the cheapest gt."""
    num_gt, num_cand = cost.shape
    matching = torch.zeros_like(cost, dtype=torch.bool)
    if num_cand == 0:
        return matching
    top_ious, _ = torch.topk(ious, min(topk, num_cand), dim=1)
    dynamic_ks = top_ious.sum(1).int().clamp(min=1)
    for g in range(num_gt):
        k = int(min(dynamic_ks[g], num_cand))
        _, idx = torch.topk(cost[g], k, largest=False)
        matching[g, idx] = True
    shared = matching.sum(0) > 1
    if shared.any():
        best = cost[:, shared].argmin(0)
        matching[:, shared] = False
        matching[best, shared.nonzero(as_tuple=True)[0]] = True
    return matching


@torch.no_grad()
def simota_assign(pred_boxes: torch.Tensor, cls_logits: torch.Tensor, obj_logits: torch.Tensor,
                  gt_boxes: torch.Tensor, gt_classes: torch.Tensor, anchor_centres: torch.Tensor,
                  anchor_strides: torch.Tensor, center_radius: float = CENTER_RADIUS) -> Assignment:
    """Assign one image. pred_boxes [A, 4] cxcywh in input pixels; cls_logits [A, C]; obj_logits [A];
    gt_boxes [G, 4] cxcywh; gt_classes [G] long; anchor_centres [A, 2] (the grid cell centres the box offsets are
    measured from); anchor_strides [A]."""
    num_anchors = pred_boxes.shape[0]
    num_gt = gt_boxes.shape[0]
    empty = Assignment(torch.zeros(num_anchors, dtype=torch.bool, device=pred_boxes.device),
                       torch.zeros(0, dtype=torch.long, device=pred_boxes.device),
                       torch.zeros(0, device=pred_boxes.device))
    if num_gt == 0:
        return empty
    candidates, in_both = candidate_masks(gt_boxes, anchor_centres, anchor_strides, center_radius)
    if not candidates.any():
        return empty
    ious = box_iou_cxcywh(gt_boxes.float(), pred_boxes[candidates].float())          # [G, C]
    iou_cost = -torch.log(ious + 1e-8)
    # Class cost: BCE of the joint score sqrt(p_cls * p_obj) against the one-hot class, summed over classes.
    p = (cls_logits[candidates].float().sigmoid() * obj_logits[candidates].float().sigmoid()[:, None]).sqrt()
    p = p[None].expand(num_gt, -1, -1)
    onehot = F.one_hot(gt_classes.long(), cls_logits.shape[1]).float()[:, None].expand_as(p)
    cls_cost = F.binary_cross_entropy(p, onehot, reduction="none").sum(-1)
    cost = cls_cost + IOU_COST_WEIGHT * iou_cost + OUTSIDE_COST * (~in_both).float()
    matching = dynamic_k_matching(cost, ious)
    taken = matching.any(0)
    fg_mask = candidates.clone()
    fg_mask[candidates] = taken
    matched_gt = matching[:, taken].float().argmax(0)
    matched_iou = (matching.float() * ious).sum(0)[taken]
    return Assignment(fg_mask, matched_gt, matched_iou)
