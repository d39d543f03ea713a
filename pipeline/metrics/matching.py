"""COCO-style greedy matching of detections to ground truth, for all IoU thresholds at once, vectorised.

Two criteria share the greedy walk: IoU (COCO's, the paper's; the default) and centre distance (``centre_similarity``:
a detection may take a truth whose centre lies within a radius of its own centre). AOT labels far objects with
fixed 6 x 6 or 16 x 16 px placeholder boxes, against which IoU punishes a correctly placed detection of another size.

Per (frame, class), detections in descending score order (ties keep table order) each take the still unmatched
ground truth with the highest IoU >= t; equal IoUs go to the later ground truth, as pycocotools decides.
The greedy walk is sequential only inside one (frame, class) group, so the k-th detection of every group is
processed in one numpy step ("rounds"): the number of steps is the largest group, not the number of detections.
"""

from __future__ import annotations

import numpy as np

# Exactly pycocotools' thresholds (the same float values, so IoU == t decides the same way).
IOU_THRESHOLDS = np.linspace(0.5, 0.95, int(np.round((0.95 - 0.5) / 0.05)) + 1, endpoint=True)


def pair_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """IoU of row-aligned boxes (left, top, width, height), as pycocotools' bbox IoU (no +1 pixel)."""
    iw = np.minimum(a[:, 0] + a[:, 2], b[:, 0] + b[:, 2]) - np.maximum(a[:, 0], b[:, 0])
    ih = np.minimum(a[:, 1] + a[:, 3], b[:, 1] + b[:, 3]) - np.maximum(a[:, 1], b[:, 1])
    inter = np.where((iw > 0) & (ih > 0), iw * ih, 0.0)
    union = a[:, 2] * a[:, 3] + b[:, 2] * b[:, 3] - inter
    return np.divide(inter, union, out=np.zeros_like(inter), where=union > 0)


def centre_similarity(radius_px: float, radius_factor: float):
    """Similarity ``1 - d / r`` of a detection (first argument) to a truth (second): d the distance of the box
    centres, r = max(radius_px, radius_factor * max(w, h) of the truth). It is >= 0 exactly when d <= r, so
    matching at threshold 0 takes the truths within the radius, the relatively closest first."""
    if not (radius_px >= 0 and radius_factor >= 0 and radius_px + radius_factor > 0):
        raise ValueError(f"centre radius needs radius_px >= 0, radius_factor >= 0, one > 0 "
                         f"(got {radius_px}, {radius_factor})")

    def similarity(det: np.ndarray, gt: np.ndarray) -> np.ndarray:
        d = np.hypot(det[:, 0] + det[:, 2] / 2 - gt[:, 0] - gt[:, 2] / 2,
                     det[:, 1] + det[:, 3] / 2 - gt[:, 1] - gt[:, 3] / 2)
        r = np.maximum(radius_px, radius_factor * np.maximum(gt[:, 2], gt[:, 3]))
        return 1.0 - d / r

    return similarity


CENTRE_THRESHOLDS = np.array([0.0])   # centre matching has one criterion: within the radius


def _candidate_pairs(gt_group: np.ndarray, det_group: np.ndarray, det_order: np.ndarray):
    """Every (detection, ground truth) pair of the same group: positions in ``det_order`` and gt indices."""
    gt_order = np.argsort(gt_group, kind="stable")
    gg = gt_group[gt_order]
    dg = det_group[det_order]
    lo = np.searchsorted(gg, dg, side="left")
    counts = np.searchsorted(gg, dg, side="right") - lo
    total = int(counts.sum())
    det_pos = np.repeat(np.arange(len(dg)), counts)
    within = np.arange(total) - np.repeat(np.cumsum(counts) - counts, counts)
    gt_pos = np.repeat(lo, counts) + within       # position in gt_order: the gt order inside a group
    return det_pos, gt_order[gt_pos], gt_pos


def match(
    gt_group: np.ndarray,
    gt_boxes: np.ndarray,
    det_group: np.ndarray,
    det_boxes: np.ndarray,
    det_scores: np.ndarray,
    thresholds: np.ndarray = IOU_THRESHOLDS,
    similarity=pair_iou,
) -> np.ndarray:
    """Matched ground-truth index of each detection at each threshold, (N, T) int64, -1 when unmatched.

    ``*_group`` is any integer id of (frame, class), e.g. ``frame * num_classes + label``. ``similarity(det_boxes,
    gt_boxes)`` of row-aligned pairs: IoU by default, or ``centre_similarity(...)`` with ``CENTRE_THRESHOLDS``.
    """
    thresholds = np.asarray(thresholds, np.float64)
    n_det, n_thr = len(det_scores), len(thresholds)
    out = np.full((n_det, n_thr), -1, np.int64)
    if n_det == 0 or len(gt_group) == 0:
        return out
    det_order = np.lexsort((-np.asarray(det_scores, np.float64), det_group))   # stable: ties keep table order
    det_pos, pair_gt, pair_gt_rank = _candidate_pairs(np.asarray(gt_group), np.asarray(det_group), det_order)
    iou = similarity(det_boxes[det_order[det_pos]], gt_boxes[pair_gt])
    keep = iou >= thresholds.min()
    det_pos, pair_gt, pair_gt_rank, iou = det_pos[keep], pair_gt[keep], pair_gt_rank[keep], iou[keep]
    if len(iou) == 0:
        return out

    sorted_groups = np.asarray(det_group)[det_order]
    rank = np.arange(n_det) - np.searchsorted(sorted_groups, sorted_groups, side="left")
    pair_rank = rank[det_pos]
    # Round by round; inside a detection, ascending (IoU, gt order) so that the last valid pair is COCO's pick.
    order = np.lexsort((pair_gt_rank, iou, det_pos, pair_rank))
    det_pos, pair_gt, iou, pair_rank = det_pos[order], pair_gt[order], iou[order], pair_rank[order]
    bounds = np.searchsorted(pair_rank, np.arange(int(pair_rank[-1]) + 2))

    taken = np.zeros((len(gt_group), n_thr), bool)
    for r in range(len(bounds) - 1):
        s, e = bounds[r], bounds[r + 1]
        if s == e:
            continue
        d, g, v = det_pos[s:e], pair_gt[s:e], iou[s:e]
        valid = (v[:, None] >= thresholds[None, :]) & ~taken[g]
        starts = np.flatnonzero(np.r_[True, d[1:] != d[:-1]])
        last = np.maximum.reduceat(np.where(valid, np.arange(e - s)[:, None], -1), starts, axis=0)
        seg, thr = np.nonzero(last >= 0)
        chosen = g[last[seg, thr]]
        out[det_order[d[starts[seg]]], thr] = chosen
        taken[chosen, thr] = True   # one detection per group per round: no two picks collide
    return out
