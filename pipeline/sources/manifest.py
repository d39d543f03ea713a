"""The download manifest: one row per file of the raw tree. DVC tracks this table, never the image folders."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from pipeline.core.atomic import atomic_path


SCHEMA = pa.schema([
    ("key", pa.string()),
    ("size", pa.int64()),
    ("etag", pa.string()),
    ("md5", pa.string()),
    ("path", pa.string()),
    ("verified", pa.bool_()),
])
MANIFEST_NAME = "manifest.parquet"




def write_manifest(path: str | Path, rows: Iterable[Mapping[str, Any]]) -> pa.Table:
    """Writes rows sorted by key (deterministic bytes); returns the table."""
    rows = sorted(rows, key=lambda r: r["key"])
    table = pa.Table.from_pylist([{k: r.get(k) for k in SCHEMA.names} for r in rows], schema=SCHEMA)
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp, row_group_size=65536, compression="zstd")
    return table


def read_manifest(path: str | Path) -> pa.Table:
    return pq.read_table(path, schema=SCHEMA)
