"""The full range track of every object: every ranged label of the flights in scope, partial-set selection or not.

Why: a rule that judges a whole track (the glitch run, pipeline.curation.rules) must see the whole track. The
partial-set selection keeps only the frames of valid encounters, and a glitch run's ~1 km ranges split the
encounters, so the selected frames alone can hold too few of a run's steps to show it. Ingest therefore writes
``data/interim/ranges.parquet`` beside the objects: one row per (object, frame) with a known range, frames outside
the partial set and without a downloaded image included; ``fix_labels`` detects the runs on it and applies the
verdict to the selected rows.

Rows are the records that passed the entity checks (pipeline.curation.validate), one per (frame, object): the first
in file order, as ingest keeps it; sorted by (part, flight_id, object_id, frame). Written per flight (streaming).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import polars as pl
import pyarrow as pa
import pyarrow.parquet as pq

from pipeline.curation.schemas import RANGES, conform
from pipeline.core.errors import AOTFormatError

KEYS = ("part", "flight_id", "object_id")


def track_ranges(part: str, flight_id: str, frame: np.ndarray, time_ns: np.ndarray, object_id: pa.Array,
                 range_m: np.ndarray, known: np.ndarray) -> pa.Table:
    """One flight's objects in file order (``known``: the range is a number) -> its rows of the ranges table.

    Both ingest paths call this with the same records, so they give the same rows."""
    df = pl.DataFrame({"object_id": pl.from_arrow(pa.array(object_id).cast(pa.string())),
                       "frame": pl.Series(frame, dtype=pl.Int64), "time_ns": pl.Series(time_ns, dtype=pl.Int64),
                       "range_m": pl.Series(range_m, dtype=pl.Float64), "known": pl.Series(known, dtype=pl.Boolean)})
    rows = (df.unique(subset=["object_id", "frame"], keep="first", maintain_order=True)  # ingest keeps the first
            .filter(pl.col("known")).sort(["object_id", "frame"])
            .select(pl.lit(part, pl.String).alias("part"), pl.lit(flight_id, pl.String).alias("flight_id"),
                    "object_id", "frame", "time_ns", "range_m"))
    return conform(rows.to_arrow(), RANGES)


def track_ranges_of_records(part: str, flight_id: str, records: list[tuple]) -> pa.Table:
    """:func:`track_ranges` of the exact path's checked records ``(frame, time, object_id | None, ..., range, ..)``."""
    objs = [r for r in records if r[2] is not None]
    rng = [r[8] for r in objs]
    return track_ranges(part, flight_id, np.array([r[0] for r in objs], np.int64),
                        np.array([r[1] for r in objs], np.int64), pa.array([r[2] for r in objs], pa.string()),
                        np.array([0.0 if v is None else v for v in rng], np.float64),
                        np.array([v is not None for v in rng], bool))


def read_ranges(path: str | Path) -> pl.DataFrame:
    """The ranges table with its three key columns kept dictionary-encoded (polars Categorical).

    At AOT's full size it holds about 3.5 M rows whose keys repeat a few thousand strings: as plain strings they
    and the sorts and windows over them were the fix_labels stage's memory peak (2.4 GiB against 1.6 without the
    table); as codes they cost 4 bytes a row."""
    try:
        table = pq.read_table(path, read_dictionary=list(KEYS))
    except FileNotFoundError:
        raise AOTFormatError("not found (run the ingest stage first)", file=str(path)) from None
    missing = [f.name for f in RANGES if f.name not in table.column_names]
    if missing:
        raise AOTFormatError(f"not a ranges table: column(s) {', '.join(missing)} missing", file=str(path))
    for f in RANGES:
        kind = table.schema.field(f.name).type
        value = kind.value_type if pa.types.is_dictionary(kind) else kind
        if value != f.type and not (pa.types.is_large_string(value) and f.type == pa.string()):
            raise AOTFormatError(f"column {f.name}: {value}, expected {f.type}", file=str(path))
    return pl.from_arrow(table.select(RANGES.names))
