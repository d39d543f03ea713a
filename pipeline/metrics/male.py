"""MALE (mean absolute localization error) at one operating point, per 100 m bin, and the depth-bin confusion."""

from __future__ import annotations

import numpy as np

from pipeline.depthbins import LABELS, NUM_CLASSES, bin_index


def matched_with_range(gt_range: np.ndarray, det_depth: np.ndarray, det_scores: np.ndarray,
                       det_match_t: np.ndarray, t_c: float) -> np.ndarray:
    """Indices (in detection order) of the kept, matched detections whose ground truth has a range and that
    predict a depth: the detections MALE (and the bin-probability entropy) is computed on."""
    match = np.asarray(det_match_t)
    sel = (np.asarray(det_scores) >= t_c) & (match >= 0)
    true = np.full(len(match), np.nan)
    true[sel] = np.asarray(gt_range, np.float64)[match[sel]]
    ok = sel & np.isfinite(true) & np.isfinite(np.asarray(det_depth, np.float64))
    return np.flatnonzero(ok)


def depth_pairs(gt_range: np.ndarray, det_depth: np.ndarray, det_scores: np.ndarray, det_match_t: np.ndarray,
                t_c: float) -> tuple[np.ndarray, np.ndarray]:
    """(true range, predicted depth) of the kept, matched detections whose ground truth has a range and that
    predict a depth, in detection order."""
    idx = matched_with_range(gt_range, det_depth, det_scores, det_match_t, t_c)
    true = np.asarray(gt_range, np.float64)[np.asarray(det_match_t)[idx]]
    return true, np.asarray(det_depth, np.float64)[idx]


def male(true_m: np.ndarray, pred_m: np.ndarray) -> float | None:
    return float(np.mean(np.abs(pred_m - true_m))) if len(true_m) else None


def male_per_bin(true_m: np.ndarray, pred_m: np.ndarray) -> dict[str, dict[str, float | int | None]]:
    """MALE by the bin of the true range (the 7 bins of 100 m and the overflow bin), with its count."""
    true_bin = bin_index(true_m)
    err = np.abs(pred_m - true_m)
    out = {}
    for b, label in enumerate(LABELS):
        e = err[true_bin == b]
        out[label] = {"male": float(e.mean()) if len(e) else None, "n": int(len(e))}
    return out


def recall_per_bin(gt_range: np.ndarray, det_scores: np.ndarray, det_match_t: np.ndarray,
                   t_c: float) -> dict[str, dict[str, float | int | None]]:
    """Share of the ground truth with a range, by its 100 m bin, that a kept detection (score >= t_c) matched."""
    true_bin = bin_index(gt_range)
    found = np.zeros(len(true_bin), bool)
    sel = (np.asarray(det_scores) >= t_c) & (det_match_t >= 0)
    found[det_match_t[sel]] = True
    out = {}
    for b, label in enumerate(LABELS):
        in_bin = true_bin == b
        n = int(in_bin.sum())
        out[label] = {"recall": float(found[in_bin].mean()) if n else None, "n": n}
    return out


def confusion_matrix(true_m: np.ndarray, pred_m: np.ndarray) -> np.ndarray:
    """(NUM_CLASSES, NUM_CLASSES) counts, rows = true bin, columns = predicted bin."""
    cell = bin_index(true_m) * NUM_CLASSES + bin_index(pred_m)
    return np.bincount(cell, minlength=NUM_CLASSES * NUM_CLASSES).reshape(NUM_CLASSES, NUM_CLASSES)
