"""One evaluation: predictions + a split's ground truth -> mAP, Fitness (with its grid), MALE, confusion."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pyarrow as pa

from pipeline.aot.classes import CLASSES
from pipeline.depthbins import LABELS
from pipeline.errors import AOTFormatError
from pipeline.metrics.coco import coco_map
from pipeline.metrics.detections import Detections, detections_from_table
from pipeline.metrics.fitness import TC_GRID, FitnessGrid, fitness_grid
from pipeline.metrics.groundtruth import GroundTruth
from pipeline.metrics.male import confusion_matrix, depth_pairs, male, male_per_bin
from pipeline.metrics.matching import IOU_THRESHOLDS, match


@dataclass(frozen=True)
class Evaluation:
    summary: dict[str, Any]          # what ``evaluate`` returns (JSON-ready)
    grid: FitnessGrid
    true_m: np.ndarray               # matched (true range, predicted depth) at the Fitness operating point
    pred_m: np.ndarray


def interpolate_depth(det: Detections, name: str, *, file: str = "<predictions>") -> Detections:
    """Replaces depth_m by ``pipeline.interpolation.refine(depth_probs, name)`` ("none": the bin centre)."""
    from pipeline.interpolation import INTERPOLATIONS, refine   # only the bin models need it

    if name not in INTERPOLATIONS:
        raise AOTFormatError(f"unknown interpolation {name!r} (known: {', '.join(INTERPOLATIONS)})", file=file)
    if det.depth_probs is None:
        if len(det) == 0:
            return det
        raise AOTFormatError(f"interpolation {name!r} needs depth_probs, which these predictions lack", file=file)
    try:
        return det.with_depth(refine(det.depth_probs, name))
    except ValueError as exc:   # wrong number of bins, negative or non-finite probabilities
        raise AOTFormatError(f"depth_probs: {exc}", file=file) from None


def _round(v: float | None, nd: int = 6) -> float | None:
    return None if v is None or not np.isfinite(v) else round(float(v), nd)


def run_evaluation(
    predictions: pa.Table,
    gt: GroundTruth,
    interpolation: str | None = None,
    *,
    with_map: bool = True,
    t_c: np.ndarray = TC_GRID,
    t_iou: np.ndarray = IOU_THRESHOLDS,
    file: str = "<predictions>",
    has_depth: bool | None = None,
) -> Evaluation:
    """``has_depth``: whether the model estimates depth (None: read it from the table; an empty table then counts
    as a depth model that scores 0, since nothing says otherwise)."""
    det = detections_from_table(predictions, gt, file=file)
    if interpolation is not None:
        det = interpolate_depth(det, interpolation, file=file)
    n_cls = len(CLASSES)
    matches = match(gt.obj_frame * n_cls + gt.labels, gt.boxes, det.frame * n_cls + det.labels, det.boxes,
                    det.scores, t_iou)
    # A model with depth writes it on every detection; an empty table of a depth model still scores 0.
    if has_depth is None:
        has_depth = det.has_depth or len(det) == 0
    depth = det.depth_m if has_depth else None
    grid = fitness_grid(gt.labels, gt.range_m, det.labels, det.scores, depth, matches, t_iou, n_cls, t_c)

    summary: dict[str, Any] = {
        "split": gt.split,
        "interpolation": interpolation,
        "counts": {"frames": len(gt.keys), "objects": int(len(gt.labels)),
                   "objects_with_range": int(np.isfinite(gt.range_m).sum()), "detections": len(det)},
    }
    if with_map:
        summary.update({k: _round(v) for k, v in coco_map(gt, det).items()})
    best = grid.best
    true_m = pred_m = np.zeros(0)
    if best is not None:
        k, t = best
        true_m, pred_m = depth_pairs(gt.range_m, det.depth_m, det.scores, matches[:, t], grid.t_c[k])
    summary.update({
        "fitness": _round(grid.fitness),
        "t_c": None if best is None else _round(grid.t_c[best[0]], 2),
        "t_iou": None if best is None else _round(grid.t_iou[best[1]], 2),
        "mf1_od": None if best is None else _round(grid.mf1_od[best]),
        "mf1_de": None if best is None else _round(grid.mf1_de[best]),
        "male": _round(male(true_m, pred_m)) if best is not None else None,
        "male_pairs": int(len(true_m)),
        "male_per_bin": {label: {"male": _round(v["male"]), "n": v["n"]}
                         for label, v in male_per_bin(true_m, pred_m).items()} if best is not None else None,
        "confusion": {"labels": list(LABELS), "rows": "true bin", "columns": "predicted bin",
                      "matrix": confusion_matrix(true_m, pred_m).tolist()} if best is not None else None,
        "grid": {
            "t_c": [_round(v, 2) for v in grid.t_c],
            "t_iou": [_round(v, 2) for v in grid.t_iou],
            "f1_comb": [[_round(v) for v in row] for row in grid.f1_comb],
            "mf1_od": [[_round(v) for v in row] for row in grid.mf1_od],
            "mf1_de": [[_round(v) for v in row] for row in grid.mf1_de],
        },
    })
    return Evaluation(summary, grid, true_m, pred_m)


def evaluate(predictions: pa.Table, gt: GroundTruth, interpolation: str | None = None, **kwargs) -> dict[str, Any]:
    """mAP, mAP@.5, Fitness with its operating point (t_c, t_IoU, mF1_OD, mF1_DE) and grid, MALE (overall and
    per 100 m bin), depth-bin confusion. Fractions in [0, 1], distances in metres; None where undefined
    (a 2D-only model has no Fitness and no MALE)."""
    return run_evaluation(predictions, gt, interpolation, **kwargs).summary
