"""The curation tables (docs/CONTRACTS.md) as Arrow schemas, and one deterministic Parquet writer for all of them.

Same rows -> same bytes: fixed row-group size (independent of how the rows arrived), fixed compression, no
pandas metadata, no timestamps.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from pipeline.core.atomic import abandon, temporary_path, write_text_atomic

ROW_GROUP_ROWS = 65536

FRAMES = pa.schema([
    ("part", pa.string()), ("flight_id", pa.string()), ("frame", pa.int64()), ("time_ns", pa.int64()),
    ("img_name", pa.string()), ("width", pa.int32()), ("height", pa.int32()), ("n_objects", pa.int32()),
])
OBJECTS = pa.schema([
    ("part", pa.string()), ("flight_id", pa.string()), ("frame", pa.int64()), ("time_ns", pa.int64()),
    ("object_id", pa.string()), ("class", pa.string()),
    ("x", pa.float64()), ("y", pa.float64()), ("w", pa.float64()), ("h", pa.float64()),
    ("range_m", pa.float64()), ("planned", pa.bool_()), ("is_above_horizon", pa.int8()),
])
# Curated objects: ``range_m_raw`` (the label's range before any fix) and ``placeholder_box`` (the box has one of
# AOT's fixed placeholder sizes; pipeline.curation.rules).
CURATED_OBJECTS = OBJECTS.append(pa.field("range_m_raw", pa.float64())).append(pa.field("placeholder_box", pa.bool_()))
REJECTS = pa.schema([
    ("part", pa.string()), ("flight_id", pa.string()), ("entity_index", pa.int64()), ("frame", pa.int64()),
    ("object_id", pa.string()), ("reason", pa.string()), ("record", pa.string()),
])
# The full range track (pipeline.curation.ranges): every ranged label of the flights in scope, the frames that the
# partial-set selection leaves out included, so that track rules (glitch runs) see the whole track.
RANGES = pa.schema([
    ("part", pa.string()), ("flight_id", pa.string()), ("object_id", pa.string()), ("frame", pa.int64()),
    ("time_ns", pa.int64()), ("range_m", pa.float64()),
])
# One row per rule hit or reviewer's decision (pipeline.curation.rules, pipeline.curation.decisions); ``reviewer``,
# ``reason`` and ``decision_line`` (the line of review/decisions.csv) are null on rule rows.
LABEL_FIXES = pa.schema([
    ("part", pa.string()), ("flight_id", pa.string()), ("frame", pa.int64()), ("object_id", pa.string()),
    ("class", pa.string()), ("rule", pa.string()), ("action", pa.string()), ("field", pa.string()),
    ("before", pa.string()), ("after", pa.string()),
    ("reviewer", pa.string()), ("reason", pa.string()), ("decision_line", pa.int64()),
])
DICTIONARY_COLUMNS = {"part", "flight_id", "object_id", "class", "split", "rule", "action", "field", "reason"}
FRAME_KEY = ["part", "flight_id", "frame"]


def conform(table: pa.Table, schema: pa.Schema) -> pa.Table:
    """The table's columns in the schema's order and types (polars gives large strings, for one)."""
    return pa.Table.from_arrays([table.column(n).cast(f.type) for n, f in zip(schema.names, schema)], schema=schema)


class ParquetSink:
    """Appends tables to one Parquet file in row groups of exactly ``row_group_rows`` (the last one shorter), under
    its temporary name until ``close`` renames it into place (pipeline.core.atomic); a failure removes it."""

    def __init__(self, path: str | Path, schema: pa.Schema, row_group_rows: int = ROW_GROUP_ROWS):
        self.path, self.schema, self.row_group_rows = Path(path), schema, row_group_rows
        self.path.parent.mkdir(parents=True, exist_ok=True)
        # Dictionaries only where values repeat (keys, classes); unique strings such as img_name would only pay.
        dictionary = [n for n in schema.names if n in DICTIONARY_COLUMNS]
        self.writer = pq.ParquetWriter(temporary_path(self.path), schema, compression="zstd", store_schema=False,
                                       use_dictionary=dictionary)
        self.pending: list[pa.Table] = []
        self.pending_rows = 0
        self.rows = 0

    def write(self, table: pa.Table) -> None:
        if not table.num_rows:
            return
        self.pending.append(conform(table, self.schema))
        self.pending_rows += table.num_rows
        if self.pending_rows >= self.row_group_rows:
            self._guarded(self._flush, final=False)

    def _flush(self, *, final: bool) -> None:
        table = pa.concat_tables(self.pending) if self.pending else self.schema.empty_table()
        n = table.num_rows if final else table.num_rows - table.num_rows % self.row_group_rows
        for start in range(0, n, self.row_group_rows):
            self.writer.write_table(table.slice(start, min(self.row_group_rows, n - start)))
        rest = table.slice(n)
        self.pending, self.pending_rows = ([rest] if rest.num_rows else []), rest.num_rows
        self.rows += n

    def close(self) -> None:
        self._guarded(self._flush, final=True)
        self._guarded(self.writer.close)
        os.replace(temporary_path(self.path), self.path)

    def _guarded(self, step, **kwargs) -> None:
        try:
            step(**kwargs)
        except BaseException as exc:
            self.abort(exc)

    def abort(self, exc: BaseException) -> None:
        """Drops the partial file and raises ``exc`` (a full disk as one line naming the file)."""
        try:
            self.writer.close()
        except Exception:   # already failing: the first error is the one to report
            pass
        error = abandon(self.path, exc)
        if error is exc:
            raise exc
        raise error from None

    def __enter__(self) -> ParquetSink:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc is None:
            self.close()
        else:
            self.abort(exc)


def write_table(path: str | Path, table: pa.Table, schema: pa.Schema) -> None:
    with ParquetSink(path, schema) as sink:
        sink.write(table)


def read_table(path: str | Path, schema: pa.Schema) -> pa.Table:
    return conform(pq.read_table(path), schema)


def write_metrics(path: str | Path, metrics: Mapping[str, Any]) -> None:
    """A stage's counts as a small, stable JSON (DVC metrics)."""
    write_text_atomic(path, json.dumps(metrics, indent=2, sort_keys=True) + "\n")
