"""COCO's average precision from precomputed matches, with a weight per image: what a flight bootstrap needs.

``pycocotools`` (``pipeline.metrics.coco``) gives the reported mAP; a bootstrap needs it a thousand times on
resampled flights, so this computes it from ``matching.match`` (which decides as pycocotools does) and weights:
an image drawn k times weighs k. Order of detections as COCOeval.accumulate: images in id order, inside one the
score order (stable), then a stable sort by score over all. A detection drawn k times gives one point of the
precision/recall curve instead of k; the interpolated precision is the same unless another detection has exactly
its score. maxDets 100 per (image, class), area range 'all', 101 recall thresholds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

RECALL_THRESHOLDS = np.linspace(0.0, 1.00, int(np.round((1.00 - 0.0) / 0.01)) + 1, endpoint=True)
MAX_DETS = 100


@dataclass(frozen=True)
class APInputs:
    """Per class, its detections in accumulate order: image (frame) index and true-positive flag per threshold."""

    det_frame: tuple[np.ndarray, ...]   # per class (N_c,)
    det_tp: tuple[np.ndarray, ...]      # per class (N_c, T) bool
    gt_frame: tuple[np.ndarray, ...]    # per class (M_c,)


def ap_inputs(gt_labels, gt_frame, det_labels, det_frame, det_scores, det_match, num_classes: int) -> APInputs:
    det_labels, det_frame = np.asarray(det_labels), np.asarray(det_frame)
    scores = np.asarray(det_scores, np.float64)
    n = len(scores)
    per_image = np.lexsort((np.arange(n), -scores, det_frame))            # image order, score order inside
    group = det_frame[per_image] * num_classes + det_labels[per_image]
    first = np.searchsorted(group, group, side="left")
    in_top = (np.arange(n) - first) < MAX_DETS                              # maxDets per (image, class)
    per_image = per_image[in_top]
    order = per_image[np.argsort(-scores[per_image], kind="mergesort")]
    tp = np.asarray(det_match) >= 0
    gt_labels, gt_frame = np.asarray(gt_labels), np.asarray(gt_frame)
    sel = [order[det_labels[order] == c] for c in range(num_classes)]
    return APInputs(tuple(det_frame[s] for s in sel), tuple(tp[s] for s in sel),
                    tuple(gt_frame[gt_labels == c] for c in range(num_classes)))


def average_precision(inputs: APInputs, frame_weight: np.ndarray) -> np.ndarray:
    """(T, C) AP per threshold and class; NaN where the class has no (weighted) ground truth, as COCO's -1."""
    n_thr = inputs.det_tp[0].shape[1] if inputs.det_tp else 0
    out = np.full((n_thr, len(inputs.det_tp)), np.nan)
    w = np.asarray(frame_weight, np.float64)
    for c, (frames, tp, gframes) in enumerate(zip(inputs.det_frame, inputs.det_tp, inputs.gt_frame)):
        n_gt = w[gframes].sum()
        if n_gt <= 0:
            continue
        wd = w[frames]
        keep = wd > 0
        if not keep.any():
            out[:, c] = 0.0
            continue
        wd, tp = wd[keep], tp[keep]
        tps = np.cumsum(wd[:, None] * tp, axis=0)
        fps = np.cumsum(wd[:, None] * ~tp, axis=0)
        recall = tps / n_gt
        precision = tps / (tps + fps)
        precision = np.maximum.accumulate(precision[::-1], axis=0)[::-1]   # COCO's envelope
        # every threshold's searchsorted at once: column t shifted by 2t keeps the columns apart and sorted
        n = len(recall)
        shift = 2.0 * np.arange(n_thr)
        idx = np.searchsorted((recall + shift).T.ravel(), (RECALL_THRESHOLDS[None, :] + shift[:, None]).ravel(),
                              side="left").reshape(n_thr, -1) - (n * np.arange(n_thr))[:, None]
        q = np.where(idx < n, precision.T[np.arange(n_thr)[:, None], np.minimum(idx, n - 1)], 0.0)
        out[:, c] = q.mean(axis=1)
    return out


def mean_ap(ap: np.ndarray, thresholds: np.ndarray) -> dict[str, float | None]:
    """{"map", "map50"} as ``coco.summarize``: means over the (threshold, class) cells with ground truth."""
    def mean(a: np.ndarray) -> float | None:
        a = a[np.isfinite(a)]
        return float(a.mean()) if a.size else None

    return {"map": mean(ap), "map50": mean(ap[np.flatnonzero(np.isclose(thresholds, 0.5))])}
