"""Curated tables -> the samples of each split: key, image path and the sample JSON of docs/CONTRACTS.md.

Reads ``data/curated/{frames,objects}.parquet`` and ``splits.csv``; images are found through the download
manifest (``data/raw/manifest.parquet``: AOT key -> path relative to the manifest's folder) when it lists the
frame, else at ``<raw>/<part>/Images/<flight_id>/<img_name>``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import polars as pl

from pipeline.aot.layout import parse_image_key, sample_key, validate_flight_id, validate_part
from pipeline.core.errors import AOTFormatError

SPLITS = ("train", "val", "test")
FRAME_COLUMNS = ("part", "flight_id", "frame", "time_ns", "img_name", "width", "height")
OBJECT_COLUMNS = ("part", "flight_id", "frame", "object_id", "class", "x", "y", "w", "h", "range_m", "planned",
                  "is_above_horizon")
SPLIT_COLUMNS = ("part", "flight_id", "split")
FRAME_KEY = ["part", "flight_id", "frame"]


@dataclass(frozen=True)
class SampleRecord:
    """One frame to shard: ``meta`` is the sample JSON (key, frame fields, objects)."""

    key: str
    image_path: Path
    meta: dict[str, Any]

    @cached_property
    def json_bytes(self) -> bytes:
        return sample_json_bytes(self.meta)


def sample_json_bytes(meta: dict[str, Any]) -> bytes:
    """Compact, ASCII, NaN-free JSON in the contract's key order: equal samples give equal bytes."""
    return json.dumps(meta, separators=(",", ":"), ensure_ascii=True, allow_nan=False).encode("ascii")


def _require(df: pl.DataFrame, columns: tuple[str, ...], file: str) -> pl.DataFrame:
    missing = [c for c in columns if c not in df.columns]
    if missing:
        raise AOTFormatError(f"missing column(s) {', '.join(missing)}", file=file)
    return df.select(columns)


def read_curated(curated_dir: str | Path) -> tuple[pl.DataFrame, pl.DataFrame, pl.DataFrame]:
    """``(frames, objects, splits)`` of the curated folder, with the contract's columns checked."""
    d = Path(curated_dir)
    frames = _require(pl.read_parquet(d / "frames.parquet"), FRAME_COLUMNS, str(d / "frames.parquet"))
    objects = _require(pl.read_parquet(d / "objects.parquet"), OBJECT_COLUMNS, str(d / "objects.parquet"))
    splits = _require(pl.read_csv(d / "splits.csv", schema_overrides={"part": pl.String, "flight_id": pl.String,
                                                                       "split": pl.String}),
                      SPLIT_COLUMNS, str(d / "splits.csv"))
    return frames, objects, splits


def read_raw_paths(raw_dir: str | Path) -> dict[str, str]:
    """AOT image key -> local path relative to ``raw_dir``, from the download manifest if there is one."""
    manifest = Path(raw_dir) / "manifest.parquet"
    if not manifest.exists():
        return {}
    table = pl.read_parquet(manifest, columns=["key", "path"])
    return {k: p for k, p in zip(table["key"].to_list(), table["path"].to_list()) if p is not None}


def _check_splits(splits: pl.DataFrame, file: str) -> None:
    bad = splits.filter(~pl.col("split").is_in(SPLITS))
    if bad.height:
        row = bad.row(0, named=True)
        raise AOTFormatError(f"split {row['split']!r} is not one of {', '.join(SPLITS)}", file=file,
                             record=f"{row['part']}/{row['flight_id']}")
    dup = splits.filter(pl.struct("part", "flight_id").is_duplicated())
    if dup.height:
        row = dup.row(0, named=True)
        raise AOTFormatError("flight listed twice", file=file, record=f"{row['part']}/{row['flight_id']}")


def build_split_records(
    frames: pl.DataFrame,
    objects: pl.DataFrame,
    splits: pl.DataFrame,
    raw_dir: str | Path,
    raw_paths: dict[str, str] | None = None,
) -> dict[str, list[SampleRecord]]:
    """Samples of every split, sorted by (part, flight_id, frame); objects of a frame sorted by object_id."""
    raw_dir = Path(raw_dir)
    raw_paths = raw_paths or {}
    _check_splits(splits, "splits.csv")
    frames = frames.join(splits, on=["part", "flight_id"], how="left").sort(FRAME_KEY)
    orphan = frames.filter(pl.col("split").is_null())
    if orphan.height:
        row = orphan.row(0, named=True)
        raise AOTFormatError("flight of a curated frame has no split", file="splits.csv",
                             record=f"{row['part']}/{row['flight_id']}")
    dup = frames.filter(pl.struct(FRAME_KEY).is_duplicated())
    if dup.height:
        row = dup.row(0, named=True)
        raise AOTFormatError("frame listed twice", file="frames.parquet",
                             record=f"{row['part']}/{row['flight_id']}/{row['frame']}")
    unknown = objects.join(frames.select(FRAME_KEY), on=FRAME_KEY, how="anti")
    if unknown.height:
        row = unknown.row(0, named=True)
        raise AOTFormatError("object of a frame that is not in frames.parquet", file="objects.parquet",
                             record=f"{row['part']}/{row['flight_id']}/{row['frame']}/{row['object_id']}")

    by_frame: dict[tuple[str, str, int], list[dict[str, Any]]] = {}
    for o in objects.sort(FRAME_KEY + ["object_id"]).iter_rows(named=True):
        by_frame.setdefault((o["part"], o["flight_id"], o["frame"]), []).append({
            "object_id": o["object_id"],
            "class": o["class"],
            "x": float(o["x"]), "y": float(o["y"]), "w": float(o["w"]), "h": float(o["h"]),
            "range_m": None if o["range_m"] is None else float(o["range_m"]),
            "planned": bool(o["planned"]),
            "is_above_horizon": int(o["is_above_horizon"]),
        })

    out: dict[str, list[SampleRecord]] = {s: [] for s in SPLITS}
    for f in frames.iter_rows(named=True):
        part, flight_id, frame = f["part"], f["flight_id"], int(f["frame"])
        record = f"{part}/{flight_id}/{frame}"
        validate_part(part, file="frames.parquet", record=record)
        validate_flight_id(flight_id, file="frames.parquet", record=record)
        aot_key = f"{part}/Images/{flight_id}/{f['img_name']}"
        parse_image_key(aot_key, file="frames.parquet")  # no path is built from an unchecked name
        key = sample_key(part, flight_id, frame)
        meta = {
            "key": key, "part": part, "flight_id": flight_id, "frame": frame, "time_ns": int(f["time_ns"]),
            "img_name": f["img_name"], "width": int(f["width"]), "height": int(f["height"]),
            "objects": by_frame.get((part, flight_id, frame), []),
        }
        out[f["split"]].append(SampleRecord(key, raw_dir / raw_paths.get(aot_key, aot_key), meta))
    return out
