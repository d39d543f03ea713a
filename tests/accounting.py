"""Every record of the curation accounted for, stage by stage, from the files the stages wrote under ``root``.

Used by the fast stage-main tests and by the end-to-end run on the smoke profile.
"""

from __future__ import annotations

import json
from pathlib import Path

import polars as pl


def _json(path: Path) -> dict:
    return json.loads(path.read_text(encoding="utf-8"))


def check_curation_accounting(root: str | Path, *, sharded: bool = True) -> dict[str, int]:
    """Asserts in = out + rejects + ... for ingest, fix_labels, subsample, split (and shard); returns key counts."""
    root = Path(root)
    interim, curated = root / "data/interim", root / "data/curated"
    ing = _json(interim / "ingest_metrics.json")
    assert ing["records_in"] == ing["records_out"] + ing["rejects"] + ing["not_selected"] + ing["not_downloaded"]
    assert ing["records_out"] == ing["objects"] + ing["frame_records"]
    frames = pl.read_parquet(interim / "frames.parquet")
    objects = pl.read_parquet(interim / "objects.parquet")
    rejects = pl.read_parquet(interim / "rejects.parquet")
    assert (frames.height, objects.height, rejects.height) == (ing["frames"], ing["objects"], ing["rejects"])
    assert int(frames["n_objects"].sum() or 0) == objects.height

    fix = _json(curated / "fix_labels_metrics.json")
    fixed = pl.read_parquet(interim / "objects_fixed.parquet")
    audit = pl.read_parquet(curated / "label_fixes.parquet")
    assert fixed.height == fix["objects"] == objects.height  # a rule changes values, never drops a record
    assert audit.height == fix["audit_rows"] == fix["fixed"] + fix["flagged"] == sum(fix["by_rule"].values())
    changed = fixed.filter(pl.col("range_m").is_null() & pl.col("range_m_raw").is_not_null())
    fixed_rows = audit.filter((pl.col("action") == "fixed") & (pl.col("field") == "range_m"))
    key = ["part", "flight_id", "frame", "object_id"]
    assert changed.select(key).unique().sort(key).equals(fixed_rows.select(key).unique().sort(key)), \
        "every removed range has its audit row, and only those"

    sub = _json(curated / "subsample_metrics.json")
    kept_frames, kept_objects = pl.read_parquet(curated / "frames.parquet"), pl.read_parquet(curated / "objects.parquet")
    assert (sub["frames_in"], sub["objects_in"]) == (frames.height, fixed.height)
    assert (sub["frames_kept"], sub["objects_kept"]) == (kept_frames.height, kept_objects.height)
    assert sub["frames_in"] == sub["frames_kept"] + sub["frames_dropped"]
    assert sub["objects_in"] == sub["objects_kept"] + sub["objects_dropped"]

    splits = pl.read_csv(curated / "splits.csv", schema_overrides={"part": pl.String, "flight_id": pl.String})
    flights = kept_frames.select("part", "flight_id").unique()
    assert flights.join(splits, on=["part", "flight_id"], how="anti").height == 0, "a curated flight has no split"
    assert splits.group_by("flight_id").agg(pl.col("split").n_unique())["split"].max() in (None, 1)
    counts = {"curated_frames": kept_frames.height, "curated_objects": kept_objects.height}
    if sharded:
        shard = _json(root / "results/metrics/shard.json")["total"]
        assert shard["samples"] + shard["quarantined"] == kept_frames.height
        counts.update(samples=shard["samples"], quarantined=shard["quarantined"])
    return counts
