"""The model-assisted checks of the suspects queue: labels that the trained models contradict.

Only frames the models did not train on count: the predictions of the val and test splits
(``results/predictions/<variant>/seed<S>/{val,test}.parquet``, pipeline.predictions) and, where the crossfit stage
ran, the train split's out-of-sample predictions (``<crossfit>/<variant>/seed<S>/train.parquet``: each train
flight scored by a detector trained on the other folds, models/crossfit.py); only labels of flights that
splits.csv puts in a split so predicted count. A predicted frame that is not a curated frame of its split is an
error (stale predictions); a curated frame without any detection is fine (nothing was found there).

- ``detector_disagrees``: cleanlab's ObjectLab per-box label quality (``cleanlab.object_detection.rank``:
  ``compute_swap_box_scores`` -- a confident detection of another class on the label -- and
  ``compute_badloc_box_scores`` -- the same-class detections sit elsewhere), on one detector's predictions. These
  are the per-box scores that cleanlab's image score (``get_label_quality_scores``) pools; the queue needs them
  per label. A label whose quality q <= ``detector_max_quality`` is suspect with ratio = threshold / q; a box
  only where the detector fits the track's labels just before and after it (a detector that misses an object
  there says nothing about this box).
- ``depth_disagrees``: every depth variant's estimate for the label (the detection of highest IoU >=
  ``depth_match_iou`` with score >= ``depth_min_score``); suspect when at least ``depth_min_variants`` variants
  matched and even the closest estimate is ``depth_min_factor`` or more off; ratio = |log(range / closest)| /
  log(depth_min_factor).
- ``track_class``: a whole track's class against the detector's votes over its frames (each label's best
  matching detection, weighted by its score): one row per track when another class wins.
- ``detector_overlooked``: a confident detection where a track has no label on a curated frame between two of its
  own (tracks.gap_frames), matching no label of that frame: the object was overlooked.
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
from pipeline.review.physics import CHECK_SCHEMA, Labels, finish_rows, frame_key
from pipeline.review.tracks import TrackOptions, gap_frames

HELD_OUT_SPLITS = ("val", "test")    # the frames the models did not train on
CROSSFIT_SPLIT = "train"             # scored out of sample by the crossfit stage's fold detectors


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
    vote_min_score: float = 0.3       # track_class: a label's detection (IoU >= vote_min_iou) votes with its score
    vote_min_iou: float = 0.3
    track_class_min_share: float = 0.6   # ... another class wins with this share of the votes
    track_class_min_frames: int = 3      # ... over at least this many voting frames
    overlooked_min_score: float = 0.3    # detector_overlooked: a detection this confident in a track's gap
    overlooked_min_iou: float = 0.2      # ... on the interpolated box (or its centre within the box's side)


def read_variant_predictions(root: str | Path, variant: str, seed: int = 0,
                             crossfit: str | Path | None = None) -> pl.DataFrame:
    """The val and test predictions of one variant's training ``seed`` (``<root>/<variant>/seed<seed>/``, a
    ``split`` column added); the folder must exist and hold at least one of them (``train.parquet``, if any, is
    never read: the model trained on it). With ``crossfit``, also the train split's out-of-sample predictions
    ``<crossfit>/<variant>/seed<seed>/train.parquet`` where that file exists."""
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
        raise AOTFormatError("no val.parquet or test.parquet (predict.splits must name val or test)",
                             file=str(folder))
    oof = None if crossfit is None else Path(crossfit) / variant / f"seed{seed}" / f"{CROSSFIT_SPLIT}.parquet"
    if oof is not None and oof.is_file():
        parts.append(pl.from_arrow(read_predictions(oof)).with_columns(pl.lit(CROSSFIT_SPLIT).alias("split"),
                                                                        pl.lit(str(oof)).alias("file")))
    return pl.concat(parts)


def held_out_labels(labels: Labels, splits=HELD_OUT_SPLITS) -> pl.DataFrame:
    """The prepared objects (pipeline.review.physics.prepare_objects) of the flights of ``splits`` (those the
    predictions score out of sample), with their names and sample key."""
    held_out = labels.tracks.filter(pl.col("split").is_in(list(splits)))
    return (labels.objects.join(held_out, on="track").with_columns(frame_key().alias("key"),
                                                                    pl.col("class").cast(pl.String)))


def predicted_splits(preds: pl.DataFrame) -> list[str]:
    return sorted(preds["split"].unique().to_list())


def curated_frames(labels: Labels) -> pl.DataFrame:
    """(key, split) of every curated frame, empty ones included (the labelled frames where no frames table was
    given)."""
    if labels.frames is not None:
        return labels.frames.select("key", "split")
    return held_out_labels(labels, ("train", *HELD_OUT_SPLITS)).select("key", "split").unique()


def check_prediction_keys(preds: pl.DataFrame, frames: Labels | pl.DataFrame) -> None:
    """Every predicted frame must be a curated frame of the prediction file's split (empty frames included: a
    frame whose only label a reviewer dropped is still a curated frame)."""
    frames = curated_frames(frames) if isinstance(frames, Labels) else frames
    bad = preds.select("key", "split", "file").unique(maintain_order=True).join(
        frames, on=["key", "split"], how="anti")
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


def cleanlab_lists(labels: pl.DataFrame, preds: pl.DataFrame, keys) -> tuple[list[dict], list[list[np.ndarray]]]:
    """cleanlab's ObjectLab inputs, one entry per image of ``keys`` (in that order): its labels (``bboxes`` x1 y1
    x2 y2, ``labels`` class indices; none for an empty frame) and per class an (n, 5) array of detections (box,
    score). ``labels`` and ``preds`` sorted by key, so each image's boxes keep their table order."""
    lab_by_key = labels.partition_by("key", as_dict=True, maintain_order=True) if labels.height else {}
    pred_by_key = preds.partition_by("key", as_dict=True, maintain_order=True) if preds.height else {}
    cl_labels, cl_preds = [], []
    empty = np.zeros((0, 5))
    for key in keys:
        lab = lab_by_key.get((key,))
        if lab is None:
            cl_labels.append({"bboxes": np.zeros((0, 4)), "image_name": key, "labels": np.zeros(0, dtype=np.int64)})
        else:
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
    return cl_labels, cl_preds


def detector_disagrees(prepared: Labels, preds: pl.DataFrame, opts: ModelOptions) -> pl.DataFrame:
    """cleanlab's swap and bad-location box scores of the held-out labels against ``preds`` (one detector)."""
    from cleanlab.object_detection.rank import compute_badloc_box_scores, compute_swap_box_scores

    check_prediction_keys(preds, prepared)
    labels = held_out_labels(prepared, predicted_splits(preds))
    preds = preds.filter(pl.col("key").is_in(labels["key"].unique().implode()))
    keys = labels["key"].unique().sort()
    if not keys.len():
        return pl.DataFrame(schema=CHECK_SCHEMA)
    labels = labels.sort("key", "object_id")
    preds = preds.sort("key", pl.col("score"), "x", "y", "w", "h", descending=[False, True, False, False, False,
                                                                               False]).with_row_index("det")
    cl_labels, cl_preds = cleanlab_lists(labels, preds, keys)
    swap = np.concatenate(compute_swap_box_scores(labels=cl_labels, predictions=cl_preds,
                                                  high_probability_threshold=opts.detector_swap_min_score))
    badloc = np.concatenate(compute_badloc_box_scores(labels=cl_labels, predictions=cl_preds,
                                                      low_probability_threshold=opts.detector_box_min_score))
    # cleanlab's per-image lists follow `keys`; the labels are sorted by key, so the concatenation is row-aligned.
    labels = labels.with_row_index("lab").with_columns(pl.Series("q_swap", swap), pl.Series("q_badloc", badloc))
    thr = opts.detector_max_quality
    # A box is judged only where the detector sees its object: on the track's labels just before and after it (the
    # labels are in frame order within a track) a same-class detection fits (bad-location quality >= 0.5). A
    # detector that misses an object there (a large one, cut by its training windows) says nothing of this box.
    fits = lambda q: (q >= 0.5) | q.is_null()                      # noqa: E731
    prev, nxt = pl.col("q_badloc").shift(1).over("track"), pl.col("q_badloc").shift(-1).over("track")
    labels = labels.with_columns((fits(prev) & fits(nxt)).alias("seen"))
    flagged = labels.filter(~pl.col("placeholder_box")
                            & ((pl.col("q_swap") <= thr) | ((pl.col("q_badloc") <= thr) & pl.col("seen"))))
    if not flagged.height:
        return pl.DataFrame(schema=CHECK_SCHEMA)
    pairs = _pairs(flagged, preds)
    other = (pairs.filter((pl.col("pclass") != pl.col("class")) & (pl.col("score") > opts.detector_swap_min_score))
             .sort("lab", "iou", "det", descending=[False, True, False]).group_by("lab", maintain_order=True)
             .first().select("lab", pl.col("pclass").alias("swap_class"), pl.col("score").alias("swap_score"),
                             pl.col("iou").alias("swap_iou")))
    # the fix is the same-class detection that overlaps the label most, else the nearest within 3 box sides
    dist = ((pl.col("px") + pl.col("pw") / 2 - pl.col("x") - pl.col("w") / 2) ** 2
            + (pl.col("py") + pl.col("ph") / 2 - pl.col("y") - pl.col("h") / 2) ** 2).sqrt()
    same = (pairs.filter((pl.col("pclass") == pl.col("class")) & (pl.col("score") > opts.detector_box_min_score))
            .with_columns(dist.alias("dist"))
            .filter((pl.col("iou") > 0) | (pl.col("dist") <= 3 * pl.max_horizontal("w", "h")))
            .sort("lab", "iou", "dist", "det", descending=[False, True, False, False])
            .group_by("lab", maintain_order=True)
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
    action = (pl.when(is_swap & pl.col("swap_class").is_not_null()).then(pl.lit("set_class"))
              .when(~is_swap & pl.col("bx").is_not_null()).then(pl.lit("set_box")).otherwise(pl.lit("drop_object")))
    df = df.with_columns(
        (thr / pl.max_horizontal(q, pl.lit(1e-12))).alias("ratio"), evidence.alias("evidence"),
        action.alias("suggested_action"),
        pl.when(is_swap).then(pl.col("swap_class")).otherwise(box).alias("suggested_value"))
    return finish_rows(df, "detector_disagrees", "model")


def depth_disagrees(prepared: Labels, depth_preds: dict[str, pl.DataFrame], opts: ModelOptions) -> pl.DataFrame:
    """Labels whose range is far from every depth variant's estimate (matched by IoU)."""
    splits = sorted({s for p in depth_preds.values() for s in predicted_splits(p)})
    labels = held_out_labels(prepared, splits).filter(pl.col("range_m").is_not_null() & (pl.col("range_m") > 0))
    estimates = []
    for variant in sorted(depth_preds):
        preds = depth_preds[variant]
        check_prediction_keys(preds, prepared)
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
    return finish_rows(df.with_columns(
        pl.format("label range {} m; {} of {} depth variants match it (IoU >= {}): estimates {}-{} m, median {} m; "
                  "closest {} m ({}, {}x off)", _num("range_m", 1), "n", pl.lit(len(depth_preds)),
                  pl.lit(opts.depth_match_iou), _num("lo", 1), _num("hi", 1), _num("median_m", 1),
                  _num("closest_m", 1), "closest", _num(pl.col("dev").exp())).alias("evidence"),
        pl.lit("set_range").alias("suggested_action"),
        pl.col("median_m").round(1).cast(pl.String).alias("suggested_value")), "depth_disagrees", "model")



def _best_detection(labels: pl.DataFrame, preds: pl.DataFrame, min_score: float, min_iou: float) -> pl.DataFrame:
    """Each label's best detection: the most confident one with score >= ``min_score`` whose IoU with the label
    is >= ``min_iou`` or whose centre lies inside the label's box (small boxes: IoU is a weak test there)."""
    preds = preds.filter(pl.col("score") >= min_score).sort(
        "key", "score", "x", "y", "w", "h", descending=[False, True, False, False, False, False]).with_row_index("det")
    pairs = _pairs(labels, preds)
    pcx, pcy = pl.col("px") + pl.col("pw") / 2, pl.col("py") + pl.col("ph") / 2
    inside = ((pcx - pl.col("x")).is_between(0, pl.col("w")) & (pcy - pl.col("y")).is_between(0, pl.col("h")))
    return (pairs.filter((pl.col("iou") >= min_iou) | inside)
            .sort("track", "frame", "score", "det", descending=[False, False, True, False])
            .group_by("track", "frame", maintain_order=True).first())


HABIT_ODDS = 4.0    # track_class: a track's odds of the other class at least this many times the detector's habit
HABIT_MIN_TRACKS = 3    # ... learnt from at least this many other tracks of its class


def _odds(p: pl.Expr) -> pl.Expr:
    return p / (1 - p)


def track_class(prepared: Labels, preds: pl.DataFrame, opts: ModelOptions) -> pl.DataFrame:
    """A whole track's class against the detector's votes (see the module doc): one row per track, frame null.

    Each held-out label's best detection (score >= ``vote_min_score``) votes for its class with its score. When
    another class than the track's wins over >= ``track_class_min_frames`` voting frames, with odds of votes /
    (votes for the track's class + 5 % of all votes) past the odds of ``track_class_min_share``, and with odds of
    the track's frames so called (smoothed: (k + 0.5) / (n + 1)) at least HABIT_ODDS x the odds on which the
    detector calls the other tracks of that class so (its habit: a detector that calls most flocks helicopters says
    little of one flock), the ratio is the smaller of those two excesses; the fix is set_class for the track."""
    check_prediction_keys(preds, prepared)
    labels = held_out_labels(prepared, predicted_splits(preds))
    if not labels.height:
        return pl.DataFrame(schema=CHECK_SCHEMA)
    best = _best_detection(labels.select("track", "frame", "key", "class", "x", "y", "w", "h"), preds,
                           opts.vote_min_score, opts.vote_min_iou)
    track_cls = (labels.group_by("track", "class").agg(pl.len().alias("n")).sort("track", "n", "class",
                                                                               descending=[False, True, False])
                 .group_by("track", maintain_order=True).first().select("track", pl.col("class").alias("label")))
    # the split names the detector that scored the track (val/test: the full one; train: its fold's)
    track_cls = track_cls.join(labels.select("track", "split").unique("track"), on="track")
    votes = (best.group_by("track", "pclass").agg(pl.col("score").sum().alias("v"), pl.len().alias("frames"))
             .join(track_cls, on="track"))
    total = votes.group_by("track").agg(pl.col("v").sum().alias("total"), pl.col("frames").sum().alias("voting"))
    own = votes.filter(pl.col("pclass") == pl.col("label")).select("track", pl.col("v").alias("own"))
    top = (votes.filter(pl.col("pclass") != pl.col("label")).sort("track", "v", "pclass", descending=[False, True, False])
           .group_by("track", maintain_order=True).first())
    threshold = opts.track_class_min_share / (1 - opts.track_class_min_share) if opts.track_class_min_share < 1 \
        else math.inf
    # The detector's own habit, from every other track it scored: how often it calls labels of this class that
    # other class (this track left out). A detector that calls most flocks helicopters says little of one flock.
    habit = votes.group_by("split", "label", "pclass").agg(pl.col("frames").sum().alias("all_c"))
    per_label = votes.group_by("split", "label").agg(pl.col("frames").sum().alias("all_l"),
                                                      pl.col("track").n_unique().alias("tracks_l"))
    df = (top.join(total, on="track").join(own, on="track", how="left").with_columns(pl.col("own").fill_null(0.0))
          .join(habit, on=["split", "label", "pclass"]).join(per_label, on=["split", "label"])
          .with_columns(((pl.col("all_c") - pl.col("frames")) / (pl.col("all_l") - pl.col("voting")))
                        .fill_nan(0.0).fill_null(0.0).alias("usual"))
          .with_columns(((pl.col("frames") + 0.5) / (pl.col("voting") + 1)).alias("share"))
          .with_columns(pl.min_horizontal(
              pl.col("v") / (pl.col("own") + 0.05 * pl.col("total") + 1e-9) / threshold,
              _odds(pl.col("share")) / (HABIT_ODDS * _odds(pl.col("usual").clip(0.01, 0.99)))).alias("ratio"))
          .filter((pl.col("ratio") >= 1) & (pl.col("voting") >= opts.track_class_min_frames)
                  # a habit needs other tracks to be known: at least 3 of the class, scored by the same detector
                  & (pl.col("tracks_l") > HABIT_MIN_TRACKS)))
    if not df.height:
        return pl.DataFrame(schema=CHECK_SCHEMA)
    n_labels = labels.group_by("track").agg(pl.len().alias("n_labels"))
    df = df.join(n_labels, on="track").with_columns(pl.lit(None, pl.Int64).alias("frame"),
                                                    pl.col("label").alias("class"), pl.lit(None, pl.String).alias("rules"))
    return finish_rows(df.with_columns(
        pl.format("{}: its detections call this {} track {} on {} of {} labelled frames ({} of the {} score votes; "
                  "{} for {}); it calls other {} tracks {} on {} of their frames", pl.lit(opts.detector_variant),
                  "label", "pclass", "frames", "n_labels", _num("v"), _num("total"), _num("own"), "label", "label",
                  "pclass", _num(pl.col("usual") * 100, 0) + pl.lit(" %")).alias("evidence"),
        pl.lit("set_class").alias("suggested_action"), pl.col("pclass").alias("suggested_value")), "track_class",
        "model")


def detector_overlooked(prepared: Labels, preds: pl.DataFrame, opts: ModelOptions,
                        track_opts: TrackOptions = TrackOptions()) -> pl.DataFrame:
    """Confident detections in a track's gap (see the module doc): ratio = score / ``overlooked_min_score``. No
    decision adds a label, so there is no suggestion: the evidence gives the detection's box and class."""
    check_prediction_keys(preds, prepared)
    splits = predicted_splits(preds)
    gaps = gap_frames(prepared, track_opts)
    if not gaps.height:
        return pl.DataFrame(schema=CHECK_SCHEMA)
    held = prepared.tracks.filter(pl.col("split").is_in(splits)).select("track")
    gaps = gaps.join(held, on="track")
    dets = preds.filter((pl.col("score") >= opts.overlooked_min_score) & pl.col("key").is_in(gaps["key"].implode()))
    if not gaps.height or not dets.height:
        return pl.DataFrame(schema=CHECK_SCHEMA)
    dets = dets.sort("key", "score", "x", "y", "w", "h", descending=[False, True, False, False, False, False]
                     ).with_row_index("det")
    # detections that a label of their frame already explains are no overlooked object
    labels = held_out_labels(prepared, splits).select("key", "x", "y", "w", "h")
    taken = _pairs(labels, dets).filter(pl.col("iou") >= opts.overlooked_min_iou).select("det").unique()
    dets = dets.join(taken, on="det", how="anti")
    g = gaps.select("track", "frame", "key", "class", pl.col("gx").alias("x"), pl.col("gy").alias("y"),
                    pl.col("gw").alias("w"), pl.col("gh").alias("h"))
    pairs = _pairs(g, dets)
    dist = ((pl.col("px") + pl.col("pw") / 2 - pl.col("x") - pl.col("w") / 2) ** 2
            + (pl.col("py") + pl.col("ph") / 2 - pl.col("y") - pl.col("h") / 2) ** 2).sqrt()
    near = dist <= pl.max_horizontal("w", "h")
    best = (pairs.filter((pl.col("iou") >= opts.overlooked_min_iou) | near)
            .sort("track", "frame", "score", "det", descending=[False, False, True, False])
            .group_by("track", "frame", maintain_order=True).first())
    if not best.height:
        return pl.DataFrame(schema=CHECK_SCHEMA)
    box = pl.concat_str([pl.col(c).round(2).cast(pl.String) for c in ("px", "py", "pw", "ph")], separator=" ")
    return finish_rows(best.with_columns(
        (pl.col("score") / opts.overlooked_min_score).alias("ratio"), pl.lit(None, pl.String).alias("rules"),
        pl.format("{}: a {} detection (score {}) at {} where this track has no label (its box would be about there, "
                  "IoU {}): the object was overlooked", pl.lit(opts.detector_variant), "pclass", _num("score"), box,
                  _num("iou")).alias("evidence"),
        pl.lit(None, pl.String).alias("suggested_action"), pl.lit(None, pl.String).alias("suggested_value")),
        "detector_overlooked", "model")
