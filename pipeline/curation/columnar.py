"""The fast path of ingest: a whole flight parsed and checked as columns, with no Python work per label.

Each batch of entities is parsed by Arrow's JSON reader against an explicit schema (strict: a float where an
integer belongs, a string for a number, a duplicated key all fail the batch), then every rule of
:mod:`pipeline.curation.validate` is checked with vectorised operations. The path is all-or-nothing per flight:
if anything at all is off, it returns ``None`` and the flight goes through the exact per-record path, which
names each problem. So the fast path never decides a reject; it only proves that there is none.
"""

from __future__ import annotations

import io
import os

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.json as pj

from pipeline.aot.stream import FlightEntry, batch_body
from pipeline.curation.tables import FRAMES, OBJECTS
from pipeline.curation.validate import ABOVE_HORIZON_VALUES, RecordProblem, _class_of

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


def parse_batch(body: bytes) -> pa.StructArray | None:
    """The entities of one batch as a struct array, or None where Arrow's strict reader refuses them."""
    text = b'{"e": [' + body.replace(b"NaN", b"null") + b"]}"
    try:
        table = pj.read_json(io.BytesIO(text), read_options=pj.ReadOptions(block_size=len(text) + 1, use_threads=False),
                             parse_options=_PARSE)
    except (pa.ArrowInvalid, pa.ArrowNotImplementedError):
        return None
    return table.column("e").chunk(0).flatten() if table.num_rows == 1 else None


def _all(mask: pa.Array | np.ndarray) -> bool:
    if isinstance(mask, np.ndarray):
        return bool(mask.all())
    return mask.null_count == 0 and bool(pc.all(mask).as_py() is not False)


def _repeat(value: str, n: int) -> pa.Array:
    return pa.array([value] * n, pa.string())


def _np(a: pa.Array) -> np.ndarray:
    return a.to_numpy(zero_copy_only=False)


class _Columns:
    """The checked columns of one batch (objects and empty-frame records together)."""

    def __init__(self, e: pa.StructArray, flight_id: str, width: int, height: int, tol: float):
        self.ok = False
        if e.null_count:
            return
        time, blob, ids, bb, labels = (e.field(n) for n in ("time", "blob", "id", "bb", "labels"))
        if time.null_count or blob.null_count or blob.field("frame").null_count:
            return
        self.time, self.frame = _np(time), _np(blob.field("frame"))
        if not ((self.time >= 10**18).all() and (self.frame >= 0).all()):
            return
        fid = e.field("flight_id")
        if fid.null_count or not _all(pc.equal(fid, flight_id)):
            return
        expected = pc.binary_join_element_wise(pc.cast(time, pa.string()), f"{flight_id}.png", "")
        img = e.field("img_name")
        if img.null_count or not _all(pc.equal(img, expected)):
            return
        is_obj = _np(ids.is_valid())
        if not (is_obj == _np(bb.is_valid())).all():
            return
        self.is_obj = is_obj
        obj = pa.array(is_obj)
        ids, bb = ids.filter(obj), bb.filter(obj)
        if len(ids):
            if not _all(pc.equal(pc.list_value_length(bb), 4)):
                return
            values = bb.flatten()
            if values.null_count:
                return
            box = _np(values).reshape(-1, 4)
            if not np.isfinite(box).all():
                return
            x, y, w, h = box.T
            if not ((w > 0) & (h > 0) & (x >= -tol) & (y >= -tol) & (x + w <= width + tol)
                    & (y + h <= height + tol)).all():
                return
            aoh = labels.filter(obj)
            if aoh.null_count or aoh.field("is_above_horizon").null_count:
                return
            aoh = _np(aoh.field("is_above_horizon"))
            if not np.isin(aoh, ABOVE_HORIZON_VALUES).all():
                return
            rng = blob.field("range_distance_m").filter(obj)
            known = _np(rng.is_valid())
            r = _np(rng.fill_null(0.0))
            if not (np.isfinite(r) & (r >= 0)).all():
                return
            encoded = ids.dictionary_encode()
            try:
                names = [_class_of(i, 0) for i in encoded.dictionary.to_pylist()]
            except RecordProblem:
                return
            self.ids = ids
            self.classes = pa.array(names, pa.string()).take(encoded.indices)
            self.box, self.range, self.known, self.aoh = box, r, known, aoh
        else:
            self.ids, self.classes = pa.array([], pa.string()), pa.array([], pa.string())
            self.box, self.range = np.zeros((0, 4)), np.zeros(0)
            self.known, self.aoh = np.zeros(0, bool), np.zeros(0, np.int64)
        self.ok = True


def read_flight(fd: int, entry: FlightEntry, part: str, width: int, height: int, tolerance_px: float,
                spans: list[tuple[int, int]] | None) -> tuple[pa.Table, pa.Table, int, int] | None:
    """-> (frames, objects, entities read, entities outside the partial set), or None: use the exact path."""
    if entry.truncated is not None or any(b.n_in_strings for b in entry.batches):
        return None
    fid = entry.flight_id
    parts = []
    for ref in entry.batches:
        e = parse_batch(batch_body(os.pread(fd, ref.end - ref.start, ref.start)))
        if e is None:
            return None
        cols = _Columns(e, fid, width, height, tolerance_px)
        if not cols.ok:
            return None
        parts.append(cols)
    if not parts:
        return FRAMES.empty_table(), OBJECTS.empty_table(), 0, 0
    n = sum(len(c.frame) for c in parts)
    frame = np.concatenate([c.frame for c in parts])
    time = np.concatenate([c.time for c in parts])
    is_obj = np.concatenate([c.is_obj for c in parts])
    keep = np.ones(n, bool)
    if spans is not None:
        keep = np.zeros(n, bool)
        for lo, hi in spans:
            keep |= (frame >= lo) & (frame <= hi)
    # Frame/time consistency: one time per frame, increasing with the frame number.
    order = np.argsort(frame[keep], kind="stable")
    f, t = frame[keep][order], time[keep][order]
    same = f[1:] == f[:-1]
    if not (t[1:][same] == t[:-1][same]).all():
        return None
    first = np.concatenate([[True], ~same]) if len(f) else np.zeros(0, bool)
    frames_u, times_u = f[first], t[first]
    if not (np.diff(times_u) > 0).all():
        return None
    # The objects: kept ones only, then one record per (frame, object).
    obj_keep = keep[is_obj]
    ids = pa.concat_arrays([c.ids for c in parts]).filter(pa.array(obj_keep))
    classes = pa.concat_arrays([c.classes for c in parts]).filter(pa.array(obj_keep))
    obj_frame = frame[is_obj][obj_keep]
    table = pa.Table.from_arrays([
        _repeat(part, len(ids)), _repeat(fid, len(ids)),
        pa.array(obj_frame, pa.int64()), pa.array(time[is_obj][obj_keep], pa.int64()), ids, classes,
        *(pa.array(col, pa.float64()) for col in np.concatenate([c.box for c in parts])[obj_keep].T),
        pa.array(np.concatenate([c.range for c in parts])[obj_keep], pa.float64(),
                 mask=~np.concatenate([c.known for c in parts])[obj_keep]),
        pa.array(np.concatenate([c.known for c in parts])[obj_keep], pa.bool_()),
        pa.array(np.concatenate([c.aoh for c in parts])[obj_keep].astype(np.int8), pa.int8()),
    ], schema=OBJECTS)
    objects = table.take(pc.sort_indices(table, [("frame", "ascending"), ("object_id", "ascending")]))
    if objects.num_rows > 1:
        of, oi = _np(objects.column("frame")), objects.column("object_id")
        dup = (of[1:] == of[:-1]) & _np(pc.equal(oi.slice(1), oi.slice(0, len(oi) - 1)))
        if dup.any():
            return None
    n_objects = np.zeros(len(frames_u), np.int32)
    np.add.at(n_objects, np.searchsorted(frames_u, obj_frame), 1)
    nf = len(frames_u)
    frames = pa.Table.from_arrays([
        _repeat(part, nf), _repeat(fid, nf),
        pa.array(frames_u, pa.int64()), pa.array(times_u, pa.int64()),
        pc.binary_join_element_wise(pc.cast(pa.array(times_u, pa.int64()), pa.string()), f"{fid}.png", ""),
        pa.array(np.full(nf, width, np.int32), pa.int32()), pa.array(np.full(nf, height, np.int32), pa.int32()),
        pa.array(n_objects, pa.int32()),
    ], schema=FRAMES)
    return frames, objects, n, int(n - keep.sum())
