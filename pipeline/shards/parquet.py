"""Parquet shards: one row per frame, the objects nested as ``list<struct>``, fixed row groups.

``<split>-00000-of-0000N.parquet``, one per tar shard with the same samples in the same order, so a row of
Parquet shard i is a sample of tar shard i. With ``embed_images`` the PNG bytes go in an ``image`` column and
the Parquet shards stand alone; by default they hold labels only and stay small.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from pipeline.core.atomic import write_bytes_atomic

OBJECT_TYPE = pa.struct([
    ("object_id", pa.string()),
    ("class", pa.string()),
    ("x", pa.float64()),
    ("y", pa.float64()),
    ("w", pa.float64()),
    ("h", pa.float64()),
    ("range_m", pa.float64()),
    ("planned", pa.bool_()),
    ("is_above_horizon", pa.int8()),
])
SCHEMA = pa.schema([
    ("key", pa.string()),
    ("part", pa.string()),
    ("flight_id", pa.string()),
    ("frame", pa.int64()),
    ("time_ns", pa.int64()),
    ("img_name", pa.string()),
    ("width", pa.int32()),
    ("height", pa.int32()),
    ("objects", pa.list_(OBJECT_TYPE)),
])
IMAGE_FIELD = pa.field("image", pa.binary())


def parquet_name(split: str, index: int, count: int) -> str:
    return f"{split}-{index:05d}-of-{count:05d}.parquet"


def schema(embed_images: bool) -> pa.Schema:
    return SCHEMA.append(IMAGE_FIELD) if embed_images else SCHEMA


def write_parquet_shard(
    path: str | Path,
    metas: Sequence[dict[str, Any]],
    *,
    row_group_size: int,
    images: Sequence[bytes] | None = None,
) -> None:
    """Writes the sample JSONs (and the PNG bytes when given) as one Parquet file with fixed row groups."""
    rows = [{name: m[name] for name in SCHEMA.names} for m in metas]
    if images is not None:
        for row, data in zip(rows, images, strict=True):
            row["image"] = data
    table = pa.Table.from_pylist(rows, schema=schema(images is not None))
    pq.write_table(table, path, row_group_size=row_group_size, compression="zstd")


def write_parquet_shard_hashed(path: str | Path, metas: Sequence[dict[str, Any]], *, row_group_size: int,
                               images: Sequence[bytes] | None = None) -> tuple[int, str]:
    """:func:`write_parquet_shard` into memory, hashed there, then written once: ``(bytes, sha256 hex)`` with no
    read-back of the file."""
    sink = pa.BufferOutputStream()
    write_parquet_shard(sink, metas, row_group_size=row_group_size, images=images)
    data = sink.getvalue()
    digest = hashlib.sha256(data).hexdigest()
    write_bytes_atomic(path, memoryview(data))
    return data.size, digest
