"""The suspects queue's file, ``results/review/suspects.parquet``: its schema (docs/CONTRACTS.md) and its reader,
shared by the stage that writes it (pipeline.review.suspects), the review page and ``aotdepth audit --suspects``."""

from __future__ import annotations

from pathlib import Path

import polars as pl
import pyarrow as pa

from pipeline.core.errors import AOTFormatError

# One row per suspect label (an object-frame, or a whole track where frame is null). ``check`` is the check of the
# highest score, ``checks`` every check that found the label (best first; a whole-track or stretch row also names
# the per-frame rows it took in); ``decisions`` the rows it suggests for review/decisions.csv, one per frame it would
# change (frame null: the whole track), and (suggested_action, suggested_value) the first of them.
DECISION = pa.struct([("frame", pa.int64()), ("action", pa.string()), ("value", pa.string())])
SUSPECTS = pa.schema([
    ("rank", pa.int64()), ("part", pa.string()), ("flight_id", pa.string()), ("frame", pa.int64()),
    ("object_id", pa.string()), ("class", pa.string()), ("split", pa.string()), ("source", pa.string()),
    ("check", pa.string()), ("checks", pa.string()), ("score", pa.float64()), ("evidence", pa.string()),
    ("suggested_action", pa.string()), ("suggested_value", pa.string()), ("decisions", pa.list_(DECISION)),
])


def read_queue(path: str | Path) -> pl.DataFrame:
    """The queue's columns, by rank; a missing file or column is one error naming the file."""
    path = Path(path)
    if not path.is_file():
        raise AOTFormatError("not found (run `dvc repro suspects` first)", file=str(path))
    df = pl.read_parquet(path)
    missing = [c for c in SUSPECTS.names if c not in df.columns]
    if missing:
        raise AOTFormatError(f"not a suspects queue: column(s) {', '.join(missing)} missing", file=str(path))
    return df.select(SUSPECTS.names).sort("rank")
