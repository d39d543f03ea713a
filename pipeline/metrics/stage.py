"""What the ``evaluate@<variant>`` stage computes and writes, as functions a test can call.

The stage scores every training seed of one variant in one process (``evaluate_seeds``: the ground truth and the
constant predictor, the same for every seed, are read once). One evaluation is one variant trained with one
training seed: its predictions are
``results/predictions/<variant>/seed<S>/<split>.parquet``. The metrics JSON is the small DVC metrics file
(``results/metrics/<variant>/seed<S>.json``: ``dvc metrics show`` lists every variant's and seed's Fitness, mAP,
MALE and their 95 % flight intervals); the full evaluation (grid, per-bin MALE and recall, confusion, every
interval) goes beside the plots (``results/plots/<variant>/seed<S>/``); every bootstrap resample's values go to
``results/bootstrap/<variant>/seed<S>.json`` for the tables stage, which combines seeds and flights
(``pipeline.metrics.hierarchical``). The draws are the same for every variant and seed (paired).

The frames evaluated are exactly the frames that were predicted: the split's curated frames less the ones the
shard stage quarantined (``data/shards/<split>/manifest.json``); their number must be the manifest's.

``aotdepth evaluate`` (``pipeline.metrics.cli``) runs the same functions (``load_inputs``, ``main_evaluation``,
``evaluation_json``, ``dumps``), so its ``--json`` is ``evaluation.json`` byte for byte.
"""

from __future__ import annotations

import json
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from pipeline.core.atomic import write_text_atomic
from pipeline.core.errors import AOTFormatError
from pipeline.metrics.by_class import class_breakdown
from pipeline.metrics.evaluate_config import EvaluateConfig
from pipeline.metrics.detections import detections_from_table
from pipeline.metrics.evaluate import MATCHINGS, Evaluation, run_evaluation
from pipeline.metrics.groundtruth import GroundTruth, load_groundtruth
from pipeline.metrics.predicted import predicted_groundtruth
from pipeline.metrics.male import male
from pipeline.metrics.plots import write_plots
from pipeline.predictions import read_predictions

# map(50)_class_agnostic: every truth and detection as one class (pipeline.metrics.by_class);
# bin_entropy(_fraction): mean entropy of depth_probs in nats (and / ln K) on MALE's detections, null without them
SCALARS = ("map", "map50", "map_class_agnostic", "map50_class_agnostic", "fitness", "t_c", "t_iou", "mf1_od",
           "mf1_de", "male", "male_pairs", "bin_entropy", "bin_entropy_fraction")
INTERVAL_SCALARS = ("fitness", "map", "male")          # metrics JSON: <name>_lo, <name>_hi
INTERPOLATION_SCALARS = ("fitness", "male")   # the bins barely move: mAP unchanged, Fitness nearly so
OTHER_MATCHING_SCALARS = ("fitness", "male", "male_pairs", "ap_centre", "map")


@dataclass(frozen=True)
class VariantResult:
    variant: str
    metrics: dict[str, Any]
    evaluation: Evaluation
    bootstrap: dict[str, Any] | None = None   # results/bootstrap/<variant>/seed<S>.json
    seed: int | None = None                   # the training seed (None: the seedless layout of ``aotdepth``)


@dataclass(frozen=True)
class SplitTruth:
    """What every seed of a variant is scored against: read once per stage run, shared by its seeds."""

    gt: GroundTruth              # the frames scored and their objects
    n_quarantined: int | None    # None: every curated frame of the split (no shard manifest read)
    constant_m: float | None     # the median training range (depth models only)


@dataclass(frozen=True)
class EvaluationInputs:
    """What one evaluation reads: the predictions, the ground truth of the frames scored, the constant predictor."""

    path: Path                   # the predictions Parquet
    table: pa.Table
    gt: GroundTruth
    n_quarantined: int | None    # None: every curated frame of the split (no shard manifest read)
    constant_m: float | None     # the median training range (depth models only)


def seed_dir(root: Path, variant: str, seed: int | None) -> Path:
    """``<root>/<variant>/seed<S>``: where one training seed's files of a variant live (seed None: ``<variant>``)."""
    return root / variant if seed is None else root / variant / f"seed{seed}"


def predictions_path(predictions_dir: Path, variant: str, split: str, seed: int | None = None) -> Path:
    """``<variant>/seed<S>/<split>.parquet``, or a detector's COCO results ``<split>.json`` there when only it
    exists (seed None: ``<variant>/<split>.parquet``)."""
    parquet = seed_dir(predictions_dir, variant, seed) / f"{split}.parquet"
    results = parquet.with_suffix(".json")
    return results if results.exists() and not parquet.exists() else parquet


def read_any_predictions(path: Path, *, curated: Path, split: str, coco_gt: Path | None = None) -> pa.Table:
    """The predictions table from Parquet, or from COCO results JSON (by suffix; ids as ``aotdepth export``:
    from ``coco_gt`` when given, else from the split's curated frames)."""
    if path.suffix.lower() == ".json":
        from pipeline.export.coco_results import read_results

        return read_results(path, curated=curated, split=split, coco_gt=coco_gt)
    if coco_gt is not None:
        raise AOTFormatError("--coco-gt applies to COCO results JSON only (a .json predictions file)",
                             file=str(path))
    return read_predictions(path)


def load_truth(cfg: EvaluateConfig, *, curated: Path, shards_dir: Path | None, has_depth: bool) -> SplitTruth:
    """``shards_dir``: the frames that were predicted (the split's shard manifest, quarantined frames left out);
    None: every curated frame of the split, so a quarantined frame's objects count as misses."""
    if shards_dir is None:
        gt, n_quarantined = load_groundtruth(curated, cfg.split), None
    else:
        gt, n_quarantined = predicted_groundtruth(curated, shards_dir, cfg.split)
    constant = train_median_range(curated) if has_depth else None
    return SplitTruth(gt, n_quarantined, constant)


def load_inputs(predictions: Path, cfg: EvaluateConfig, *, curated: Path, shards_dir: Path | None,
                has_depth: bool, coco_gt: Path | None = None, truth: SplitTruth | None = None) -> EvaluationInputs:
    """``predictions``: Parquet or COCO results JSON (``read_any_predictions``) scored against ``truth``
    (``load_truth`` of ``shards_dir`` when None)."""
    if truth is None:
        truth = load_truth(cfg, curated=curated, shards_dir=shards_dir, has_depth=has_depth)
    table = read_any_predictions(predictions, curated=curated, split=cfg.split, coco_gt=coco_gt)
    return EvaluationInputs(predictions, table, truth.gt, truth.n_quarantined, truth.constant_m)


def _common(inputs: EvaluationInputs, cfg: EvaluateConfig) -> dict[str, Any]:
    return dict(t_c=cfg.t_c(), t_iou=cfg.t_iou(), file=str(inputs.path),
                centre_radius=(cfg.centre.radius_px, cfg.centre.radius_factor))


def main_evaluation(inputs: EvaluationInputs, cfg: EvaluateConfig, *, has_depth: bool,
                    interpolation: str | None = None) -> Evaluation:
    """The evaluation ``evaluation.json`` holds (and ``aotdepth evaluate --json`` prints): params ``evaluate``'s
    grids, matching and flight bootstrap, the constant predictor scored in it; AP by class, the class-agnostic mAP
    and the class confusion (pipeline.metrics.by_class)."""
    evaluation = run_evaluation(inputs.table, inputs.gt, interpolation, has_depth=has_depth, matching=cfg.matching,
                                bootstrap=(cfg.bootstrap.samples, cfg.bootstrap.seed), constant_m=inputs.constant_m,
                                **_common(inputs, cfg))
    # what the class mean hides (report-side: training's validation does not compute it)
    evaluation.summary.update(class_breakdown(inputs.gt, detections_from_table(inputs.table, inputs.gt,
                                                                                file=str(inputs.path))))
    return evaluation


def evaluation_json(variant: str, evaluation: Evaluation) -> dict[str, Any]:
    """``results/plots/<variant>/evaluation.json``, byte for byte what ``aotdepth evaluate --json`` prints."""
    return {"variant": variant, **evaluation.summary}


def evaluate_seeds(variant: str, cfg: EvaluateConfig, seeds: Sequence[int], *, curated: Path,
                   predictions_dir: Path, shards_dir: Path, has_depth: bool) -> Iterator[VariantResult]:
    """``evaluate_variant`` of each seed in turn, against one ``load_truth``. Every seed's predictions file must
    exist before any is scored: a missing one fails the run at once, naming it."""
    paths = [predictions_path(predictions_dir, variant, cfg.split, s) for s in seeds]
    for seed, path in zip(seeds, paths):
        if not path.is_file():
            raise AOTFormatError(f"no predictions of variant {variant!r}, training seed {seed}", file=str(path))
    truth = load_truth(cfg, curated=curated, shards_dir=shards_dir, has_depth=has_depth)
    for seed in seeds:
        yield evaluate_variant(variant, cfg, curated=curated, predictions_dir=predictions_dir,
                               shards_dir=shards_dir, has_depth=has_depth, seed=seed, truth=truth)


def evaluate_variant(variant: str, cfg: EvaluateConfig, *, curated: Path, predictions_dir: Path, shards_dir: Path,
                     has_depth: bool, seed: int | None = None, truth: SplitTruth | None = None) -> VariantResult:
    """``has_depth`` from the variant registry (``is_2d_only``): a 2D-only model has no Fitness even when it
    found nothing. ``seed``: the training seed whose predictions are scored (recorded as ``training_seed``).
    ``truth``: ``load_truth``'s result when the caller scores several seeds (read here when None)."""
    inputs = load_inputs(predictions_path(predictions_dir, variant, cfg.split, seed), cfg, curated=curated,
                         shards_dir=shards_dir, has_depth=has_depth, truth=truth)
    gt, table, constant, common = inputs.gt, inputs.table, inputs.constant_m, _common(inputs, cfg)
    boot = (cfg.bootstrap.samples, cfg.bootstrap.seed)
    main = main_evaluation(inputs, cfg, has_depth=has_depth)
    metrics: dict[str, Any] = {"variant": variant, "training_seed": seed, "split": cfg.split,
                               **main.summary["counts"],
                               "frames_evaluated": len(gt.keys), "frames_quarantined": inputs.n_quarantined,
                               "matching": cfg.matching}
    metrics.update({k: main.summary.get(k) for k in SCALARS})
    intervals = main.summary["bootstrap"]["intervals"]
    for k in INTERVAL_SCALARS:
        ci = intervals.get(k) or {"lo": None, "hi": None}
        metrics[f"{k}_lo"], metrics[f"{k}_hi"] = ci["lo"], ci["hi"]
    metrics["bootstrap_samples"], metrics["bootstrap_flights"] = cfg.bootstrap.samples, len(main.bootstrap.flights)
    metrics["per_bin"] = per_bin(main.summary)
    metrics["map_by_class"] = main.summary.get("map_by_class")
    metrics["class_confusion"] = main.summary.get("class_confusion")
    if main.summary["male"] is not None and np.isfinite(constant):
        # the bar every depth model must clear: one constant (the median training range) for every object
        metrics["constant_range_m"] = round(constant, 3)
        metrics["male_constant"] = round(float(male(main.true_m, np.full_like(main.true_m, constant))), 6)
        metrics["fitness_constant"] = main.bootstrap.point.get("fitness_constant")
    # REPORT.md shows both matchings for every variant: the other one, without bootstrap
    other = next(m for m in MATCHINGS if m != cfg.matching)
    alt = run_evaluation(table, gt, has_depth=has_depth, matching=other, with_map=False, **common).summary
    alt["map"] = main.summary.get("map")    # COCO's mAP is IoU-based whatever the matching
    metrics["by_matching"] = {cfg.matching: {k: main.summary.get(k) for k in OTHER_MATCHING_SCALARS},
                              other: {k: alt.get(k) for k in OTHER_MATCHING_SCALARS}}
    boot_json = {"variant": variant, "training_seed": seed, "split": cfg.split, "matching": cfg.matching,
                 **main.bootstrap.to_json()}
    if has_depth and variant in cfg.interpolate_variants:
        interp, boot_json["interpolation"] = {}, {}
        for name in cfg.interpolations:
            ev = run_evaluation(table, gt, name, with_map=False, has_depth=True, matching=cfg.matching,
                                bootstrap=boot, **common)
            interp[name] = {k: ev.summary[k] for k in INTERPOLATION_SCALARS}
            ci = ev.summary["bootstrap"]["intervals"]["male"]
            interp[name].update({"male_lo": ci["lo"], "male_hi": ci["hi"]})
            boot_json["interpolation"][name] = {k: v for k, v in ev.bootstrap.to_json()["values"].items()
                                                if k in INTERPOLATION_SCALARS}
        metrics["interpolation"] = interp
    return VariantResult(variant, metrics, main, boot_json, seed)


def per_bin(summary: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """Per 100 m bin of the true range: MALE and detection recall with their intervals (the per-range figure)."""
    intervals = summary["bootstrap"]["intervals"]
    male_bins = summary.get("male_per_bin") or {}
    out = {}
    for label, r in summary["recall_per_bin"].items():
        m = male_bins.get(label) or {"male": None, "n": 0}
        mi = (intervals.get("male_per_bin") or {}).get(label) or {}
        ri = (intervals.get("recall_per_bin") or {}).get(label) or {}
        out[label] = {"male": m["male"], "male_lo": mi.get("lo"), "male_hi": mi.get("hi"), "pairs": m["n"],
                      "recall": r["recall"], "recall_lo": ri.get("lo"), "recall_hi": ri.get("hi"), "truths": r["n"]}
    return out


def train_median_range(curated: Path) -> float:
    """Median known range of the training split's objects: the constant predictor's answer."""
    ranges = load_groundtruth(curated, "train").range_m
    ranges = ranges[np.isfinite(ranges)]
    return float(np.median(ranges)) if len(ranges) else float("nan")


def dumps(data: Any) -> str:
    """The JSON text of every evaluate output (and of ``aotdepth evaluate --json``)."""
    return json.dumps(data, indent=2, allow_nan=False) + "\n"


def _dump(path: Path, data: Any) -> None:
    write_text_atomic(path, dumps(data))


def output_json(folder: Path, variant: str, seed: int | None) -> Path:
    """``<folder>/<variant>/seed<S>.json`` (seed None: ``<folder>/<variant>.json``): a metrics or bootstrap file."""
    return folder / f"{variant}.json" if seed is None else folder / variant / f"seed{seed}.json"


def write_outputs(result: VariantResult, metrics_dir: Path, plots_dir: Path,
                  bootstrap_dir: Path | None = None) -> tuple[Path, list[Path]]:
    """The stage's files under the folders dvc.yaml names, each in ``<variant>/seed<S>`` (``output_json``,
    ``seed_dir``). The plots' titles name the seed too: two seeds' PNGs must not look alike."""
    metrics_path = output_json(metrics_dir, result.variant, result.seed)
    _dump(metrics_path, result.metrics)
    out = seed_dir(plots_dir, result.variant, result.seed)
    title = result.variant if result.seed is None else f"{result.variant} (seed {result.seed})"
    paths = write_plots(result.evaluation, out, title)
    full = out / "evaluation.json"
    _dump(full, evaluation_json(result.variant, result.evaluation))
    paths.append(full)
    if bootstrap_dir is not None and result.bootstrap is not None:
        boot = output_json(bootstrap_dir, result.variant, result.seed)
        _dump(boot, result.bootstrap)
        paths.append(boot)
    return metrics_path, paths
