"""One evaluation: predictions + a split's ground truth -> mAP, Fitness (with its grid), MALE, confusion."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pyarrow as pa

from pipeline.aot.classes import CLASSES
from pipeline.depthbins import LABELS
from pipeline.core.errors import AOTFormatError
from pipeline.metrics.ap import ap_inputs, average_precision, mean_ap
from pipeline.metrics.bootstrap import Bootstrap, run_bootstrap
from pipeline.metrics.coco import coco_map
from pipeline.metrics.detections import Detections, detections_from_table
from pipeline.metrics.fitness import TC_GRID, FitnessGrid, fitness_grid
from pipeline.metrics.groundtruth import GroundTruth
from pipeline.metrics.entropy import mean_entropy
from pipeline.metrics.male import (confusion_matrix, depth_pairs, male, male_per_bin, matched_with_range,
                                  recall_per_bin)
from pipeline.metrics.matching import CENTRE_THRESHOLDS, IOU_THRESHOLDS, centre_similarity, match

MATCHINGS = ("iou", "centre")


@dataclass(frozen=True)
class Evaluation:
    summary: dict[str, Any]          # what ``evaluate`` returns (JSON-ready)
    grid: FitnessGrid
    true_m: np.ndarray               # matched (true range, predicted depth) at the Fitness operating point
    pred_m: np.ndarray
    bootstrap: Bootstrap | None = None
    centre_radius: tuple[float, float] | None = None   # centre matching's (radius_px, radius_factor); None: IoU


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
    matching: str = "iou",
    centre_radius: tuple[float, float] = (8.0, 0.5),
    bootstrap: tuple[int, int] | None = None,
    constant_m: float | None = None,
) -> Evaluation:
    """``has_depth``: whether the model estimates depth (None: read it from the table; an empty table is then an
    error, since nothing says whether it is a 2D-only model). ``matching``: "iou" (the paper's, over ``t_iou``) or
    "centre" (``centre_radius`` = (pixels, multiple of the truth's larger side); one criterion, no t_IoU axis).
    ``bootstrap``: (samples, seed) for the flight bootstrap; ``constant_m``: the constant-range predictor scored
    in it on the same detections."""
    det = detections_from_table(predictions, gt, file=file)
    if interpolation is not None:
        det = interpolate_depth(det, interpolation, file=file)
    if matching not in MATCHINGS:
        raise AOTFormatError(f"unknown matching {matching!r} (known: {', '.join(MATCHINGS)})", file=file)
    if has_depth is None:
        if len(det) == 0:
            raise AOTFormatError("no detections: whether the model estimates depth cannot be read from the table "
                                 "(name its variant so that the registry says)", file=file)
        has_depth = det.has_depth
    n_cls = len(CLASSES)
    gt_group, det_group = gt.obj_frame * n_cls + gt.labels, det.frame * n_cls + det.labels
    if matching == "centre":
        t_iou = CENTRE_THRESHOLDS
        matches = match(gt_group, gt.boxes, det_group, det.boxes, det.scores, t_iou,
                        similarity=centre_similarity(*centre_radius))
    else:
        matches = match(gt_group, gt.boxes, det_group, det.boxes, det.scores, t_iou)
    depth = det.depth_m if has_depth else None
    grid = fitness_grid(gt.labels, gt.range_m, det.labels, det.scores, depth, matches, t_iou, n_cls, t_c)

    summary: dict[str, Any] = {
        "split": gt.split,
        "interpolation": interpolation,
        "counts": {"frames": len(gt.keys), "objects": int(len(gt.labels)),
                   "objects_with_range": int(np.isfinite(gt.range_m).sum()), "detections": len(det)},
    }
    summary["matching"] = matching
    if with_map:
        summary.update({k: _round(v) for k, v in coco_map(gt, det).items()})
    coco_matches = matches if matching == "iou" and np.array_equal(t_iou, IOU_THRESHOLDS) else None
    if matching == "centre":
        # AP with the centre criterion in place of IoU (COCO's accumulation otherwise)
        centre_ap = average_precision(ap_inputs(gt.labels, gt.obj_frame, det.labels, det.frame, det.scores,
                                                matches, n_cls), np.ones(len(gt.keys)))
        summary["ap_centre"] = _round(mean_ap(centre_ap, np.array([0.5]))["map"])
    best = grid.best
    true_m = pred_m = np.zeros(0)
    entropy = mean_entropy(np.zeros((0, 0)))
    if best is not None:
        k, t = best
        true_m, pred_m = depth_pairs(gt.range_m, det.depth_m, det.scores, matches[:, t], grid.t_c[k])
        if det.depth_probs is not None:
            # the bin models' peakedness on MALE's detections (matched, with a range, at the operating point)
            rows = matched_with_range(gt.range_m, det.depth_m, det.scores, matches[:, t], grid.t_c[k])
            entropy = mean_entropy(det.depth_probs[rows])
    # recall per true-range bin at the operating point (a 2D-only model: the best mF1_OD's)
    k, t = best if best is not None else np.unravel_index(int(np.argmax(grid.mf1_od)), grid.mf1_od.shape)
    recall = recall_per_bin(gt.range_m, det.scores, matches[:, t], grid.t_c[k])
    summary.update({
        "recall_per_bin": {label: {"recall": _round(v["recall"]), "n": v["n"]} for label, v in recall.items()},
        "fitness": _round(grid.fitness),
        "t_c": None if best is None else _round(grid.t_c[best[0]], 2),
        "t_iou": None if best is None or matching == "centre" else _round(grid.t_iou[best[1]], 2),
        "mf1_od": None if best is None else _round(grid.mf1_od[best]),
        "mf1_de": None if best is None else _round(grid.mf1_de[best]),
        "male": _round(male(true_m, pred_m)) if best is not None else None,
        "male_pairs": int(len(true_m)),
        "bin_entropy": _round(entropy["nats"]),
        "bin_entropy_fraction": _round(entropy["fraction"]),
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
    boot = None
    if bootstrap is not None:
        ap = None
        if with_map:
            if coco_matches is None:
                coco_matches = match(gt_group, gt.boxes, det_group, det.boxes, det.scores, IOU_THRESHOLDS)
            ap = ap_inputs(gt.labels, gt.obj_frame, det.labels, det.frame, det.scores, coco_matches, n_cls)
        boot = run_bootstrap(gt_labels=gt.labels, gt_range=gt.range_m, gt_frame=gt.obj_frame, keys=gt.keys,
                             det_labels=det.labels, det_scores=det.scores, det_depth=depth, det_frame=det.frame,
                             det_match=matches, t_c=grid.t_c, num_classes=n_cls, samples=bootstrap[0],
                             seed=bootstrap[1], constant_m=constant_m, ap=ap, ap_thresholds=IOU_THRESHOLDS)
        summary["bootstrap"] = {"samples": bootstrap[0], "seed": bootstrap[1], "flights": len(boot.flights),
                                "level": 0.95, "intervals": boot.intervals()}
    return Evaluation(summary, grid, true_m, pred_m, boot,
                      tuple(centre_radius) if matching == "centre" else None)


def evaluate(predictions: pa.Table, gt: GroundTruth, interpolation: str | None = None, **kwargs) -> dict[str, Any]:
    """mAP, mAP@.5, Fitness with its operating point (t_c, t_IoU, mF1_OD, mF1_DE) and grid, MALE (overall and
    per 100 m bin), depth-bin confusion, the bin models' mean entropy of depth_probs (nats and / ln K, on MALE's
    detections; None for regression). Fractions in [0, 1], distances in metres; None where undefined
    (a 2D-only model has no Fitness and no MALE)."""
    return run_evaluation(predictions, gt, interpolation, **kwargs).summary
