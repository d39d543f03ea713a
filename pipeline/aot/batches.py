"""AOT's ground-truth batches parsed as Arrow columns: what the partial-set selection (sources) and the columnar
ingest (curation) both read, below both of them.

Each batch of entities (a byte range that :mod:`pipeline.aot.stream` indexed) is parsed by Arrow's JSON reader
against an explicit schema, strict: a float where an integer belongs, a boolean or a string for a number, a
duplicated key all fail the batch, and the caller falls back to the exact per-record reader. A batch is read once
into a buffer already wrapped for the reader, and bare ``NaN`` tokens are overwritten in place by ``null``
(``" NaN"`` and ``"null"`` have the same length).
"""

from __future__ import annotations

import os

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.json as pj

from pipeline.aot.stream import EntityBatch, batch_body

ENTITY = pa.struct([
    ("time", pa.int64()),
    ("blob", pa.struct([("frame", pa.int64()), ("range_distance_m", pa.float64())])),
    ("id", pa.string()),
    ("bb", pa.list_(pa.float64())),
    ("labels", pa.struct([("is_above_horizon", pa.int64())])),
    ("flight_id", pa.string()),
    ("img_name", pa.string()),
])
_WRAPPED = pa.schema([("e", pa.list_(ENTITY))])
_PARSE = pj.ParseOptions(explicit_schema=_WRAPPED, unexpected_field_behavior="ignore", newlines_in_values=True)
_PREFIX, _SUFFIX = b'{"e": [', b"]}"
_WHITESPACE = np.zeros(256, bool)
_WHITESPACE[[9, 10, 13, 32]] = True
_N, _A, _COMMA = ord("N"), ord("a"), ord(",")


def batch_text(fd: int, ref: EntityBatch) -> bytes | bytearray | None:
    """One batch as ``{"e": [...]}`` with bare NaN as null, or None where the bytes cannot be valid JSON.

    The batch must have no 'N' inside a string (``ref.n_in_strings`` false), so every 'N' is part of a token.
    """
    n = ref.end - ref.start
    buf = bytearray(len(_PREFIX) + n + len(_SUFFIX))
    buf[:len(_PREFIX)] = _PREFIX
    if os.preadv(fd, [memoryview(buf)[len(_PREFIX):len(_PREFIX) + n]], ref.start) != n:
        return None
    buf[len(buf) - len(_SUFFIX):] = _SUFFIX
    a = np.frombuffer(buf, np.uint8)
    first = len(_PREFIX)
    while first < len(_PREFIX) + n and _WHITESPACE[buf[first]]:
        first += 1
    if first < len(_PREFIX) + n and buf[first] == _COMMA:  # a continuation batch starts with the separator
        buf[first] = 32
    n_pos = np.flatnonzero(a == _N)  # the suffix guarantees n_pos + 2 is inside the buffer
    if not len(n_pos):
        return buf
    nan = n_pos[(a[n_pos + 1] == _A) & (a[n_pos + 2] == _N)]
    if 2 * len(nan) != len(n_pos):
        return None  # an 'N' that belongs to no NaN token: not JSON
    if not _WHITESPACE[a[nan - 1]].all():  # compact JSON (":NaN"): no room for "null" in place
        return _PREFIX + batch_body(bytes(buf[len(_PREFIX):len(buf) - len(_SUFFIX)])).replace(b"NaN", b"null") + _SUFFIX
    for k, c in enumerate(b"null"):
        a[nan - 1 + k] = c
    return buf


def parse_batch(text: bytes | bytearray, options: pj.ParseOptions = _PARSE) -> pa.StructArray | None:
    """The entities of one wrapped batch as a struct array (every ``ENTITY`` field, or those of ``options``'
    schema), or None where Arrow's strict reader refuses them."""
    try:
        table = pj.read_json(pa.BufferReader(pa.py_buffer(text)),
                             read_options=pj.ReadOptions(block_size=len(text) + 1, use_threads=False),
                             parse_options=options)
    except (pa.ArrowInvalid, pa.ArrowNotImplementedError):
        return None
    return table.column("e").chunk(0).flatten() if table.num_rows == 1 else None


_FRAME_NAME = pa.schema([("e", pa.list_(pa.struct([("blob", pa.struct([("frame", pa.int64())])),
                                                     ("img_name", pa.string())])))])
_PARSE_FRAME_NAME = pj.ParseOptions(explicit_schema=_FRAME_NAME, unexpected_field_behavior="ignore",
                                    newlines_in_values=True)


def frames_and_names(fd: int, ref: EntityBatch) -> tuple[np.ndarray, np.ndarray, pa.Array] | None:
    """``blob.frame`` (values, valid mask) and ``img_name`` of every entity of one batch -- the partial-set
    selection's only fields -- or None where the batch needs Python's reader (anything Arrow refuses)."""
    text = None if ref.n_in_strings else batch_text(fd, ref)
    e = None if text is None else parse_batch(text, _PARSE_FRAME_NAME)
    if e is None:
        return None
    blob = e.field("blob")
    frame = pc.struct_field(blob, [0]) if len(e) else pa.array([], pa.int64())
    valid = valid_mask(frame)
    return np.where(valid, frame.fill_null(0).to_numpy(zero_copy_only=False), 0), valid, e.field("img_name")


def valid_mask(a: pa.Array) -> np.ndarray:
    """Which values are not null, as a bool array, straight from the validity bitmap (``to_numpy`` on a boolean
    array imports pandas: 0.2 s and ~50 MiB)."""
    bitmap = a.buffers()[0]
    if bitmap is None or not a.null_count:
        return np.full(len(a), not (a.null_count and bitmap is None), bool)
    bits = np.unpackbits(np.frombuffer(bitmap, np.uint8), count=a.offset + len(a), bitorder="little")
    return bits[a.offset:].view(bool)
