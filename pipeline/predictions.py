"""The predictions table: the contract between any detector and the evaluation (docs/CONTRACTS.md).

One row per detection; boxes in frame pixels (left, top, width, height). Any detector that writes this table can
be evaluated and tabulated.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from pipeline.core.atomic import atomic_path
from pipeline.aot.classes import CLASSES
from pipeline.core.errors import AOTFormatError

SCHEMA = pa.schema([
    ("key", pa.string()),
    ("x", pa.float64()),
    ("y", pa.float64()),
    ("w", pa.float64()),
    ("h", pa.float64()),
    ("score", pa.float64()),
    ("class", pa.string()),
    ("depth_m", pa.float64()),
    ("depth_probs", pa.list_(pa.float64())),
])


def to_table(rows: Iterable[Mapping[str, Any]]) -> pa.Table:
    """Rows -> table sorted by key, then score descending (ties by box), so equal inputs give equal bytes."""
    rows = sorted(rows, key=lambda r: (r["key"], -r["score"], r["x"], r["y"], r["w"], r["h"], r["class"]))
    return pa.Table.from_pylist([{k: r.get(k) for k in SCHEMA.names} for r in rows], schema=SCHEMA)


def write_predictions(path: str | Path, table: pa.Table) -> None:
    validate(table, file=str(path))
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp, row_group_size=65536, compression="zstd")


def read_predictions(path: str | Path) -> pa.Table:
    table = pq.read_table(path)
    missing = [n for n in SCHEMA.names if n not in table.column_names]
    if missing:
        raise AOTFormatError(f"missing column(s) {', '.join(missing)}", file=str(path))
    table = table.select(SCHEMA.names).cast(SCHEMA)
    validate(table, file=str(path))
    return table


def validate(table: pa.Table, *, file: str = "<predictions>") -> None:
    """Boxes finite with positive size, scores in [0, 1], classes known."""
    cols = {n: table.column(n).to_numpy(zero_copy_only=False) for n in ("x", "y", "w", "h", "score")}
    bad = ~(np.isfinite(cols["x"]) & np.isfinite(cols["y"]) & (cols["w"] > 0) & (cols["h"] > 0))
    bad |= ~((cols["score"] >= 0) & (cols["score"] <= 1))
    classes = table.column("class").to_pylist()
    bad |= np.array([c not in CLASSES for c in classes], dtype=bool)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        row = table.slice(i, 1).to_pylist()[0]
        raise AOTFormatError(
            f"invalid detection (box must be finite with w, h > 0, score in [0, 1], class one of {CLASSES}): {row}",
            file=file, record=f"row {i}",
        )
