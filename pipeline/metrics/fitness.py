"""The paper's Fitness score: max over (t_c, t_IoU) of the harmonic mean of mF1_OD and mF1_DE (PAPER.md).

Greedy matching in score order means that dropping detections below t_c never changes how the kept ones
matched; so matches are computed once per t_IoU and every t_c follows from cumulative sums over the score.
Decisions: classes (and depth bins) absent from both ground truth and kept predictions at an operating point are
left out of its mean (an empty mean is 0); mF1_DE averages the 7 in-range bins of ``pipeline.depthbins``:
a depth in the overflow bin (>= 700 m) or no depth at all is a miss for the ground-truth bin, and no bin of its own.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.depthbins import NUM_BINS, NUM_CLASSES, bin_index



def tc_grid(step: float = 0.01) -> np.ndarray:
    """{0, step, ..., 1}; rounded so that a score of exactly 0.07 is kept at t_c = 0.07."""
    n = int(round(1.0 / step))
    if n < 1 or not np.isclose(n * step, 1.0):
        raise ValueError(f"t_c step {step} must divide 1")
    return np.round(np.arange(n + 1) * step, 9)


TC_GRID = tc_grid(0.01)   # the paper's {0.00, 0.01, ..., 1.00}
NO_DEPTH = NUM_CLASSES   # extra confusion column for a matched detection without a predicted depth


@dataclass(frozen=True)
class FitnessGrid:
    t_c: np.ndarray       # (K,)
    t_iou: np.ndarray     # (T,)
    mf1_od: np.ndarray    # (K, T)
    mf1_de: np.ndarray    # (K, T), NaN when the model predicts no depth
    f1_comb: np.ndarray   # (K, T), NaN when the model predicts no depth

    @property
    def best(self) -> tuple[int, int] | None:
        """(k, t) of the maximum F1_comb; ties go to the lowest t_c, then the lowest t_IoU; None without depth."""
        if np.isnan(self.f1_comb).all():
            return None
        k, t = np.unravel_index(int(np.nanargmax(self.f1_comb)), self.f1_comb.shape)
        return int(k), int(t)

    @property
    def fitness(self) -> float | None:
        best = self.best
        return None if best is None else float(self.f1_comb[best])


def kept_from(scores: np.ndarray, t_c: np.ndarray = TC_GRID) -> np.ndarray:
    """Per detection, how many t_c values keep it (score >= t_c): kept at grid index k iff k < kept_from."""
    return np.searchsorted(np.asarray(t_c, np.float64), np.asarray(scores, np.float64), side="right")


def _counts_above(level: np.ndarray, cell: np.ndarray, n_cells: int, n_levels: int, weights=None) -> np.ndarray:
    """counts[k, c] = number (or weight) of items in cell c with level > k, for k in 0..n_levels-1."""
    hist = np.bincount(level * n_cells + cell, weights=weights, minlength=(n_levels + 1) * n_cells)
    hist = hist.reshape(n_levels + 1, n_cells)
    return np.cumsum(hist[::-1], axis=0)[::-1][1:]


def _mean_f1(tp: np.ndarray, denom: np.ndarray) -> np.ndarray:
    """Mean over the last axis of 2 TP / denom, over the entries with denom > 0 (0 when none)."""
    present = denom > 0
    f1 = np.divide(2.0 * tp, denom, out=np.zeros(tp.shape, np.float64), where=present)
    n = present.sum(axis=-1)
    return np.divide(f1.sum(axis=-1), n, out=np.zeros(n.shape, np.float64), where=n > 0)


def harmonic_mean(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    s = a + b
    return np.divide(2.0 * a * b, s, out=np.zeros(np.broadcast(a, b).shape, np.float64), where=s > 0)


def object_f1(gt_labels, det_labels, det_level, det_match, num_classes: int, n_levels: int) -> np.ndarray:
    """mF1_OD (K, T). F1 = 2TP / (2TP + FP + FN) = 2TP / (kept + n_gt) per class."""
    n_gt = np.bincount(gt_labels, minlength=num_classes).astype(np.float64)
    kept = _counts_above(det_level, det_labels, num_classes, n_levels)                       # (K, C)
    out = np.empty((n_levels, det_match.shape[1]))
    for t in range(det_match.shape[1]):
        tp = _counts_above(det_level, det_labels, num_classes, n_levels, weights=(det_match[:, t] >= 0) * 1.0)
        out[:, t] = _mean_f1(tp, kept + n_gt[None, :])
    return out


def depth_confusion_grid(gt_range, det_depth, det_level, det_match, n_levels: int) -> np.ndarray:
    """(K, T, NUM_CLASSES, NUM_CLASSES + 1) counts of (gt bin, predicted bin | no depth) over kept matches."""
    pred_bin = bin_index(det_depth)
    pred_bin = np.where(pred_bin < 0, NO_DEPTH, pred_bin)
    n_cols = NUM_CLASSES + 1
    out = np.zeros((n_levels, det_match.shape[1], NUM_CLASSES, n_cols))
    for t in range(det_match.shape[1]):
        m = det_match[:, t]
        sel = m >= 0
        gt_bin = bin_index(gt_range[m[sel]])
        known = gt_bin >= 0
        cell = gt_bin[known] * n_cols + pred_bin[sel][known]
        out[:, t] = _counts_above(det_level[sel][known], cell, NUM_CLASSES * n_cols, n_levels).reshape(
            n_levels, NUM_CLASSES, n_cols)
    return out


def depth_f1(confusion: np.ndarray) -> np.ndarray:
    """mF1_DE over the in-range bins from a (..., NUM_CLASSES, NUM_CLASSES + 1) confusion."""
    diag = np.diagonal(confusion[..., :NUM_CLASSES], axis1=-2, axis2=-1)      # (..., NUM_CLASSES)
    rows = confusion.sum(axis=-1)                                            # ground truth per bin
    cols = confusion[..., :NUM_CLASSES].sum(axis=-2)                         # predictions per bin
    return _mean_f1(diag[..., :NUM_BINS], (rows + cols)[..., :NUM_BINS])


def fitness_grid(
    gt_labels: np.ndarray,
    gt_range: np.ndarray,
    det_labels: np.ndarray,
    det_scores: np.ndarray,
    det_depth: np.ndarray | None,
    det_match: np.ndarray,
    t_iou: np.ndarray,
    num_classes: int,
    t_c: np.ndarray = TC_GRID,
) -> FitnessGrid:
    """The full grid. ``det_match`` (N, T) from ``matching.match``; ``det_depth`` None for a 2D-only model."""
    t_c = np.asarray(t_c, np.float64)
    level = kept_from(det_scores, t_c)
    mf1_od = object_f1(np.asarray(gt_labels), np.asarray(det_labels), level, det_match, num_classes, len(t_c))
    if det_depth is None:
        nan = np.full_like(mf1_od, np.nan)
        return FitnessGrid(t_c, np.asarray(t_iou), mf1_od, nan, nan)
    confusion = depth_confusion_grid(np.asarray(gt_range), np.asarray(det_depth), level, det_match, len(t_c))
    mf1_de = depth_f1(confusion)
    return FitnessGrid(t_c, np.asarray(t_iou), mf1_od, mf1_de, harmonic_mean(mf1_od, mf1_de))
