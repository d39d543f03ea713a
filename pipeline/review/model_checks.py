"""The model-assisted checks of the suspects queue: labels that the trained models contradict.

Only frames the models did not train on count: the predictions of the val and test splits
(``results/predictions/<variant>/{val,test}.parquet``, pipeline.predictions), and only labels of flights that
splits.csv puts in val or test. A prediction of a frame outside those is an error (stale predictions).

- ``detector_disagrees``: cleanlab's ObjectLab per-box label quality (``cleanlab.object_detection.rank``:
  ``compute_swap_box_scores`` -- a confident detection of another class on the label -- and
  ``compute_badloc_box_scores`` -- the same-class detections sit elsewhere), on one detector's predictions. These
  are the per-box scores that cleanlab's image score (``get_label_quality_scores``) pools; the queue needs them
  per label. A label whose quality q <= ``detector_max_quality`` is suspect with ratio = threshold / q.
- ``depth_disagrees``: every depth variant's estimate for the label (the detection of highest IoU >=
  ``depth_match_iou`` with score >= ``depth_min_score``); suspect when at least ``depth_min_variants`` variants
  matched and even the closest estimate is ``depth_min_factor`` or more off; ratio = |log(range / closest)| /
  log(depth_min_factor).
Placeholder boxes (AOT's fixed 6 x 6 / 16 x 16 px: IoU against them is a weak test) are given to cleanlab as
context but get no detector_disagrees row.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import polars as pl

from pipeline.aot.classes import CLASS_INDEX, CLASSES
from pipeline.core.errors import AOTFormatError
from pipeline.metrics.matching import pair_iou
from pipeline.predictions import read_predictions
from pipeline.review.physics import CHECK_COLUMNS, CHECK_SCHEMA, Labels, frame_key

HELD_OUT_SPLITS = ("val", "test")    # the frames the models did not train on


@dataclass(frozen=True)
class ModelOptions:
    """The model-assisted thresholds (params.yaml ``suspects``)."""
    detector_variant: str = "2d_only"
    seed: int = 0                     # whose predictions (results/predictions/<variant>/seed<seed>/) are read
    detector_max_quality: float = 0.25
    detector_swap_min_score: float = 0.95
    detector_box_min_score: float = 0.5
    depth_match_iou: float = 0.5
    depth_min_score: float = 0.3
    depth_min_factor: float = 2.0
    depth_min_variants: int = 1


def read_variant_predictions(root: str | Path, variant: str, seed: int = 0) -> pl.DataFrame:
    """The val and test predictions of one variant's training ``seed`` (``<root>/<variant>/seed<seed>/``, a
    ``split`` column added); the folder must exist and hold at least one of them (``train.parquet``, if any, is
    never read: the model trained on it)."""
    folder = Path(root) / variant / f"seed{seed}"
    if not folder.is_dir():
        stage = f"detector@{seed} features@{seed}" if variant == "2d_only" else f"train@{variant}"
        raise AOTFormatError(f"predictions of variant {variant!r}, seed {seed} not found (run `dvc repro {stage}`)",
                             file=str(folder))
    parts = []
    for split in HELD_OUT_SPLITS:
        path = folder / f"{split}.parquet"
        if path.is_file():
            parts.append(pl.from_arrow(read_predictions(path)).with_columns(pl.lit(split).alias("split"),
                                                                             pl.lit(str(path)).alias("file")))
    if not parts:
        raise AOTFormatError(f"no val.parquet or test.parquet (predict.splits must name val or test)",
                             file=str(folder))
    return pl.concat(parts)


def held_out_labels(labels: Labels) -> pl.DataFrame:
    """The prepared objects (pipeline.review.physics.prepare_objects) of val/test flights, with their names and
    sample key."""
    held_out = labels.tracks.filter(pl.col("split").is_in(HELD_OUT_SPLITS))
    return (labels.objects.join(held_out, on="track").with_columns(frame_key().alias("key"),
                                                                    pl.col("class").cast(pl.String)))


def check_prediction_keys(preds: pl.DataFrame, labels_frames: pl.DataFrame) -> None:
    """Every predicted frame must be a curated frame of the prediction file's split."""
    bad = preds.select("key", "split", "file").unique(maintain_order=True).join(
        labels_frames, on=["key", "split"], how="anti")
    if bad.height:
        row = bad.row(0, named=True)
        raise AOTFormatError(f"frame {row['key']} is not a curated {row['split']} frame (stale predictions? "
                             f"{bad.height} such frames)", file=row["file"], record=row["key"])


def _pairs(labels: pl.DataFrame, preds: pl.DataFrame) -> pl.DataFrame:
    """Every (label, detection) pair of one frame, with their IoU."""
    pairs = labels.join(preds.select("key", pl.col("x").alias("px"), pl.col("y").alias("py"),
                                     pl.col("w").alias("pw"), pl.col("h").alias("ph"), "score",
                                     pl.col("class").alias("pclass"), "depth_m", "det"), on="key")
    iou = pair_iou(pairs.select("x", "y", "w", "h").to_numpy(), pairs.select("px", "py", "pw", "ph").to_numpy())
    return pairs.with_columns(pl.Series("iou", iou))


def _num(expr: pl.Expr | str, decimals: int = 2) -> pl.Expr:
    """A number for the evidence text ("--" where there is none)."""
    expr = pl.col(expr) if isinstance(expr, str) else expr
    return expr.round(decimals).cast(pl.String).fill_null("--")


def _xyxy(df: pl.DataFrame, x: str, y: str, w: str, h: str) -> np.ndarray:
    a = df.select(x, y, w, h).to_numpy().astype(np.float64)
    return np.column_stack([a[:, 0], a[:, 1], a[:, 0] + a[:, 2], a[:, 1] + a[:, 3]]) if len(a) else a.reshape(0, 4)


def detector_disagrees(prepared: Labels, preds: pl.DataFrame, opts: ModelOptions) -> pl.DataFrame:
    """cleanlab's swap and bad-location box scores of the held-out labels against ``preds`` (one detector)."""
    from cleanlab.object_detection.rank import compute_badloc_box_scores, compute_swap_box_scores

    labels = held_out_labels(prepared)
    check_prediction_keys(preds, labels.select("key", "split").unique())
    preds = preds.filter(pl.col("key").is_in(labels["key"].unique().implode()))
    keys = labels["key"].unique().sort()
    if not keys.len():
        return pl.DataFrame(schema=CHECK_SCHEMA)
    labels = labels.sort("key", "object_id")
    preds = preds.sort("key", pl.col("score"), "x", "y", "w", "h", descending=[False, True, False, False, False,
                                                                               False]).with_row_index("det")
    lab_by_key = labels.partition_by("key", as_dict=True, maintain_order=True)
    pred_by_key = preds.partition_by("key", as_dict=True, maintain_order=True)
    cl_labels, cl_preds = [], []
    empty = np.zeros((0, 5))
    for key in keys:
        lab = lab_by_key[(key,)]
        cl_labels.append({"bboxes": _xyxy(lab, "x", "y", "w", "h"), "image_name": key,
                          "labels": np.array([CLASS_INDEX[c] for c in lab["class"]], dtype=np.int64)})
        pr = pred_by_key.get((key,))
        per_class = [empty] * len(CLASSES)
        if pr is not None:
            boxes, scores = _xyxy(pr, "x", "y", "w", "h"), pr["score"].to_numpy()
            cls = np.array([CLASS_INDEX[c] for c in pr["class"]])
            per_class = [np.column_stack([boxes[cls == k], scores[cls == k]]) if (cls == k).any() else empty
                         for k in range(len(CLASSES))]
        cl_preds.append(per_class)
    swap = np.concatenate(compute_swap_box_scores(labels=cl_labels, predictions=cl_preds,
                                                  high_probability_threshold=opts.detector_swap_min_score))
    badloc = np.concatenate(compute_badloc_box_scores(labels=cl_labels, predictions=cl_preds,
                                                      low_probability_threshold=opts.detector_box_min_score))
    # cleanlab's per-image lists follow `keys`; the labels are sorted by key, so the concatenation is row-aligned.
    labels = labels.with_row_index("lab").with_columns(pl.Series("q_swap", swap), pl.Series("q_badloc", badloc))
    thr = opts.detector_max_quality
    flagged = labels.filter(~pl.col("placeholder_box")
                            & ((pl.col("q_swap") <= thr) | (pl.col("q_badloc") <= thr)))
    if not flagged.height:
        return pl.DataFrame(schema=CHECK_SCHEMA)
    pairs = _pairs(flagged, preds)
    other = (pairs.filter((pl.col("pclass") != pl.col("class")) & (pl.col("score") > opts.detector_swap_min_score))
             .sort("lab", "iou", "det", descending=[False, True, False]).group_by("lab", maintain_order=True)
             .first().select("lab", pl.col("pclass").alias("swap_class"), pl.col("score").alias("swap_score"),
                             pl.col("iou").alias("swap_iou")))
    same = (pairs.filter((pl.col("pclass") == pl.col("class")) & (pl.col("score") > opts.detector_box_min_score))
            .sort("lab", "iou", "det", descending=[False, True, False]).group_by("lab", maintain_order=True)
            .first().select("lab", pl.col("px").alias("bx"), pl.col("py").alias("by"), pl.col("pw").alias("bw"),
                            pl.col("ph").alias("bh"), pl.col("score").alias("box_score"),
                            pl.col("iou").alias("box_iou")))
    df = flagged.join(other, on="lab", how="left").join(same, on="lab", how="left")
    is_swap = pl.col("q_swap") <= pl.col("q_badloc")
    q = pl.min_horizontal("q_swap", "q_badloc")
    box = pl.concat_str([pl.col(c).round(2).cast(pl.String) for c in ("bx", "by", "bw", "bh")], separator=" ")
    evidence = pl.when(is_swap).then(pl.format(
        "{}: a {} detection (score {}, IoU {}) sits on this {} label: cleanlab swap quality {} (bad-location {})",
        pl.lit(opts.detector_variant), pl.col("swap_class").fill_null("--"), _num("swap_score"), _num("swap_iou"), "class", _num("q_swap", 3),
        _num("q_badloc", 3))).otherwise(pl.format(
            "{}: the {} detections miss this box (best IoU {}, score {}): cleanlab bad-location quality {} "
            "(swap {})", pl.lit(opts.detector_variant), "class", _num("box_iou"), _num("box_score"),
            _num("q_badloc", 3), _num("q_swap", 3)))
    df = df.with_columns(
        (thr / pl.max_horizontal(q, pl.lit(1e-12))).alias("ratio"), evidence.alias("evidence"),
        pl.when(is_swap).then(pl.lit("set_class")).otherwise(pl.lit("set_box")).alias("suggested_action"),
        pl.when(is_swap).then(pl.col("swap_class")).otherwise(box).alias("suggested_value"),
        pl.lit("model").alias("source"), pl.lit("detector_disagrees").alias("check"))
    return df.select(CHECK_COLUMNS).cast(CHECK_SCHEMA)


def depth_disagrees(prepared: Labels, depth_preds: dict[str, pl.DataFrame], opts: ModelOptions) -> pl.DataFrame:
    """Labels whose range is far from every depth variant's estimate (matched by IoU)."""
    labels = held_out_labels(prepared).filter(pl.col("range_m").is_not_null() & (pl.col("range_m") > 0))
    frames = held_out_labels(prepared).select("key", "split").unique()
    estimates = []
    for variant in sorted(depth_preds):
        preds = depth_preds[variant]
        check_prediction_keys(preds, frames)
        preds = (preds.filter((pl.col("score") >= opts.depth_min_score) & pl.col("depth_m").is_not_null()
                              & (pl.col("depth_m") > 0))
                 .sort("key", "score", "x", "y", "w", "h", descending=[False, True, False, False, False, False])
                 .with_row_index("det"))
        pairs = _pairs(labels.select("key", "object_id", "x", "y", "w", "h"), preds)
        best = (pairs.filter(pl.col("iou") >= opts.depth_match_iou)
                .sort("key", "object_id", "iou", "det", descending=[False, False, True, False])
                .group_by("key", "object_id", maintain_order=True).first()
                .select("key", "object_id", "depth_m", pl.lit(variant).alias("variant")))
        estimates.append(best)
    if not estimates:
        return pl.DataFrame(schema=CHECK_SCHEMA)
    est = (pl.concat(estimates).join(labels.select("key", "object_id", "range_m"), on=["key", "object_id"])
           .with_columns((pl.col("range_m") / pl.col("depth_m")).log().abs().alias("dev")))
    per_label = (est.sort("key", "object_id", "dev", "variant")
                 .group_by("key", "object_id", maintain_order=True)
                 .agg(pl.len().alias("n"), pl.col("dev").first().alias("dev"),
                      pl.col("variant").first().alias("closest"), pl.col("depth_m").first().alias("closest_m"),
                      pl.col("depth_m").min().alias("lo"), pl.col("depth_m").max().alias("hi"),
                      pl.col("depth_m").median().alias("median_m"))
                 .with_columns((pl.col("dev") / math.log(opts.depth_min_factor)).alias("ratio"))
                 .filter((pl.col("n") >= opts.depth_min_variants) & (pl.col("ratio") >= 1)))
    df = labels.join(per_label, on=["key", "object_id"])
    return df.with_columns(
        pl.format("label range {} m; {} of {} depth variants match it (IoU >= {}): estimates {}-{} m, median {} m; "
                  "closest {} m ({}, {}x off)", _num("range_m", 1), "n", pl.lit(len(depth_preds)),
                  pl.lit(opts.depth_match_iou), _num("lo", 1), _num("hi", 1), _num("median_m", 1),
                  _num("closest_m", 1), "closest", _num(pl.col("dev").exp())).alias("evidence"),
        pl.lit("set_range").alias("suggested_action"), pl.col("median_m").round(1).cast(pl.String).alias("suggested_value"),
        pl.lit("model").alias("source"), pl.lit("depth_disagrees").alias("check")).select(CHECK_COLUMNS).cast(CHECK_SCHEMA)

