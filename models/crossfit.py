"""Cross-fitting: out-of-sample detections for the train split, so that the suspects queue's model checks can
judge train labels too (cleanlab's label-quality scores assume predictions from a model that did not see the
label; the train split's own detector has seen every one of them).

The train flights (by flight id, every part of one id in the same fold, as the split keeps them) are dealt into
``folds`` folds by a hash of (seed, flight id). For each fold a detector is trained from scratch on the other
folds' train flights -- the variant's own schedule, on shards written for that fold from the curated tables -- and
predicts the fold's frames. The folds' predictions together are ``<out>/<variant>/seed<S>/train.parquet``: every
train frame scored by a detector that never saw it. Costs one full training of the variant per fold at
(folds - 1) / folds of the data each, plus predicting the train split once (docs/REVIEW.md gives the measured
cost); params ``suspects.crossfit_folds`` 0 (the default) runs none.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any

import polars as pl
import pyarrow as pa

from pipeline.core.atomic import write_text_atomic

SUMMARY = "crossfit.json"


def fold_of(flight_ids: list[str], folds: int, seed: int) -> dict[str, int]:
    """flight id -> fold: sorted by md5(seed/flight id), then dealt round robin (fold sizes differ by one at most;
    the same ids and seed give the same folds)."""
    order = sorted(set(flight_ids), key=lambda f: (hashlib.md5(f"{seed}/{f}".encode()).hexdigest(), f))
    return {f: i % folds for i, f in enumerate(order)}


def write_fold_curated(curated: Path, dest: Path, folds: dict[str, int], fold: int) -> dict[str, int]:
    """The fold's curated folder: the train flights' frames and objects, the other folds' flights as ``train``
    and this fold's as ``test`` (the split it is predicted on). Returns its counts."""
    frames = pl.read_parquet(curated / "frames.parquet")
    objects = pl.read_parquet(curated / "objects.parquet")
    splits = pl.read_csv(curated / "splits.csv", schema_overrides={"part": pl.String, "flight_id": pl.String,
                                                                    "split": pl.String})
    train = splits.filter(pl.col("split") == "train").with_columns(
        pl.col("flight_id").replace_strict(folds, return_dtype=pl.Int64).alias("fold"))
    fold_splits = train.select("part", "flight_id", pl.when(pl.col("fold") == fold).then(pl.lit("test"))
                               .otherwise(pl.lit("train")).alias("split")).sort("part", "flight_id")
    keep = fold_splits.select("part", "flight_id")
    dest.mkdir(parents=True, exist_ok=True)
    frames.join(keep, on=["part", "flight_id"], how="semi").write_parquet(dest / "frames.parquet")
    objects.join(keep, on=["part", "flight_id"], how="semi").write_parquet(dest / "objects.parquet")
    fold_splits.write_csv(dest / "splits.csv")
    return {s: int((fold_splits["split"] == s).sum()) for s in ("train", "test")}


def crossfit(variant_name: str, params: str | Path, *, seed: int, folds: int, curated: str | Path,
             raw: str | Path, out: str | Path, work: str | Path | None = None, progress: bool = True) -> dict[str, Any]:
    """Trains ``folds`` detectors of ``variant_name`` (params ``variants``, trained with ``seed``) and writes the
    train split's out-of-sample predictions (see the module doc); returns the summary written beside them
    (``crossfit.json``: folds, flights, frames and detections per fold; seconds are returned, not written)."""
    from models.predict import predict_checkpoint, predict_settings
    from models.train import train_variant
    from pipeline.core.errors import AOTFormatError
    from pipeline.core.params import section
    from pipeline.core.variants import get_variant
    from pipeline.predictions import read_predictions, write_predictions
    from pipeline.shards.writer import ShardOptions, shard_dataset

    curated, raw, out = Path(curated), Path(raw), Path(out)
    variant = get_variant(variant_name, params, seed=seed)
    if variant.init:
        raise AOTFormatError(f"variant {variant_name!r} starts from {variant.init}, which saw every train flight: "
                             "cross-fitting trains from scratch (choose a variant without init)", file=str(params))
    if folds < 2:
        raise AOTFormatError(f"crossfit_folds {folds}: need at least 2 folds", file=str(params))
    splits = pl.read_csv(curated / "splits.csv", schema_overrides={"part": pl.String, "flight_id": pl.String,
                                                                    "split": pl.String})
    train_ids = sorted(set(splits.filter(pl.col("split") == "train")["flight_id"].to_list()))
    if len(train_ids) < folds:
        raise AOTFormatError(f"{len(train_ids)} train flight ids for {folds} folds", file=str(curated / "splits.csv"))
    assign = fold_of(train_ids, folds, seed)
    shard_opts = ShardOptions.from_params(section("shard", params))
    predict_cfg, _ = predict_settings(params, variant)
    target = out / variant_name / f"seed{seed}"
    if target.exists():
        shutil.rmtree(target)
    target.mkdir(parents=True)
    summary: dict[str, Any] = {"variant": variant_name, "seed": seed, "folds": []}
    seconds = []
    tables = []
    with tempfile.TemporaryDirectory(prefix="crossfit-", dir=work) as tmp:
        for k in range(folds):
            start = time.perf_counter()
            folder = Path(tmp) / f"fold{k}"
            counts = write_fold_curated(curated, folder / "curated", assign, k)
            manifests = shard_dataset(folder / "curated", raw, folder / "shards", shard_opts, progress=progress)
            train_variant(variant, folder / "shards" / "train", folder / "checkpoint", resume=False,
                          progress=progress, seed=seed)
            predict_checkpoint(variant, folder / "checkpoint" / "last.pt", folder / "shards", folder / "predictions",
                               predict_cfg, ["test"], f"crossfit fold {k}")
            table = read_predictions(folder / "predictions" / "test.parquet")
            tables.append(table)
            seconds.append(time.perf_counter() - start)
            summary["folds"].append({"fold": k, "train_flights": counts["train"], "scored_flights": counts["test"],
                                     "train_frames": manifests["train"]["samples"],
                                     "scored_frames": manifests["test"]["samples"], "detections": table.num_rows})
    merged = pa.concat_tables(tables)
    order = pl.from_arrow(merged).with_row_index("_i").sort("key", "score", "_i", descending=[False, True, False])
    write_predictions(target / "train.parquet", merged.take(pa.array(order["_i"].to_numpy())))
    write_text_atomic(out / SUMMARY, json.dumps(summary, indent=2, sort_keys=True) + "\n")
    return {**summary, "seconds": [round(s, 1) for s in seconds]}


def no_crossfit(out: str | Path) -> None:
    """``suspects.crossfit_folds: 0``: the stage's folder holds only its summary (the train split gets no model
    rows); an earlier run's predictions are removed."""
    out = Path(out)
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    write_text_atomic(out / SUMMARY, json.dumps({"folds": []}, indent=2, sort_keys=True) + "\n")
