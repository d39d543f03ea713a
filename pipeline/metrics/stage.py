"""What the ``evaluate@<variant>`` stage computes and writes, as functions a test can call.

The metrics JSON is the small DVC metrics file (scalars only, so that ``dvc metrics show`` lists every variant's
Fitness, mAP and MALE); the full evaluation (grid, per-bin MALE, confusion) goes beside the plots.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.metrics.evaluate import Evaluation, run_evaluation
from pipeline.metrics.fitness import tc_grid
from pipeline.metrics.groundtruth import load_groundtruth
from pipeline.metrics.male import male
from pipeline.plots import write_plots
from pipeline.predictions import read_predictions

SCALARS = ("map", "map50", "fitness", "t_c", "t_iou", "mf1_od", "mf1_de", "male", "male_pairs")
INTERPOLATION_SCALARS = ("fitness", "male")   # the bins barely move: mAP unchanged, Fitness nearly so


@dataclass(frozen=True)
class VariantResult:
    variant: str
    metrics: dict[str, Any]
    evaluation: Evaluation


def grids(params: dict[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    """(t_c, t_IoU) from the ``evaluate`` params (defaults: the paper's 0.01 step and COCO's 10 thresholds)."""
    iou = params.get("iou_thresholds") or {}
    t_iou = np.linspace(float(iou.get("start", 0.5)), float(iou.get("stop", 0.95)), int(iou.get("num", 10)))
    return tc_grid(float(params.get("t_c_step", 0.01))), t_iou


def evaluate_variant(variant: str, params: dict[str, Any], *, curated: Path, predictions_dir: Path,
                     has_depth: bool | None = None) -> VariantResult:
    """``has_depth`` from the variant registry (a 2D-only model has no Fitness even with no detections)."""
    split = params.get("split", "test")
    t_c, t_iou = grids(params)
    path = predictions_dir / variant / f"{split}.parquet"
    gt = load_groundtruth(curated, split)
    table = read_predictions(path)
    main = run_evaluation(table, gt, t_c=t_c, t_iou=t_iou, file=str(path), has_depth=has_depth)
    metrics: dict[str, Any] = {"variant": variant, "split": split, **main.summary["counts"]}
    metrics.update({k: main.summary[k] for k in SCALARS})
    if main.summary["male"] is not None:
        # the bar every depth model must clear: one constant (the median training range) for every object
        constant = train_median_range(curated)
        metrics["constant_range_m"] = round(constant, 3)
        metrics["male_constant"] = round(float(male(main.true_m, np.full_like(main.true_m, constant))), 6)
    if variant in (params.get("interpolate_variants") or []):
        interp = {}
        for name in params.get("interpolations") or []:
            s = run_evaluation(table, gt, name, with_map=False, t_c=t_c, t_iou=t_iou, file=str(path)).summary
            interp[name] = {k: s[k] for k in INTERPOLATION_SCALARS}
        metrics["interpolation"] = interp
    return VariantResult(variant, metrics, main)


def train_median_range(curated: Path) -> float:
    """Median known range of the training split's objects: the constant predictor's answer."""
    ranges = load_groundtruth(curated, "train").range_m
    ranges = ranges[np.isfinite(ranges)]
    return float(np.median(ranges)) if len(ranges) else float("nan")


def write_outputs(result: VariantResult, metrics_dir: Path, plots_dir: Path) -> tuple[Path, list[Path]]:
    metrics_dir.mkdir(parents=True, exist_ok=True)
    metrics_path = metrics_dir / f"{result.variant}.json"
    metrics_path.write_text(json.dumps(result.metrics, indent=2) + "\n", encoding="utf-8")
    out = plots_dir / result.variant
    paths = write_plots(result.evaluation, out, result.variant)
    full = out / "evaluation.json"
    full.write_text(json.dumps({"variant": result.variant, **result.evaluation.summary}, indent=2) + "\n",
                    encoding="utf-8")
    return metrics_path, paths + [full]
