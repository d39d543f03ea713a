"""The fast path of ingest: a whole flight parsed and checked as columns, with no Python work per label.

Each batch of entities is parsed by Arrow's strict JSON reader (:mod:`pipeline.aot.batches`; polars' reader was
measured faster but coerces bad types silently, see bench/bench_ingest.py), then every rule of
:mod:`pipeline.curation.validate` is checked with vectorised operations. The path is all-or-nothing per flight:
if anything at all is off, it returns ``None`` and the flight goes through the exact per-record path, which
names each problem. So the fast path never decides a reject; it only proves that there is none.

Cheap by construction: the string rules (``flight_id``, ``img_name``) are compared as fixed-width byte matrices
instead of formatted strings.
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from pipeline.aot.batches import batch_text, parse_batch, valid_mask
from pipeline.aot.encounters import in_spans_mask
from pipeline.aot.stream import FlightEntry
from pipeline.curation.downloaded import fetched_frames
from pipeline.curation.schemas import FRAMES, OBJECTS
from pipeline.curation.validate import ABOVE_HORIZON_VALUES, RecordProblem, _class_of

_TIME_DIGITS = 19  # 10**18 <= time < 2**63
_POW10 = 10 ** np.arange(_TIME_DIGITS - 1, -1, -1, dtype=np.int64)


_VIEWS = {pa.int64(): np.int64, pa.float64(): np.float64, pa.int32(): np.int32}


def _np(a: pa.Array) -> np.ndarray:
    """The values as numpy; null-free numbers as a view of the data buffer (``to_numpy`` was measured ~500x slower
    on the 19-digit time column)."""
    if a.type in _VIEWS and not a.null_count:
        return _slots(a)
    return a.to_numpy(zero_copy_only=False)


def _slots(a: pa.Array) -> np.ndarray:
    """The data buffer of a fixed-width array, null slots included (their values are undefined)."""
    dtype = _VIEWS[a.type]
    return np.frombuffer(a.buffers()[1], dtype, len(a), a.offset * np.dtype(dtype).itemsize)


def _arrow(values: np.ndarray, type_: pa.DataType, valid: np.ndarray | None = None) -> pa.Array:
    """A numpy array as an Arrow array over its buffer (``pa.array`` on numpy imports pandas); ``valid``: nulls."""
    n = len(values)
    bitmap = None if valid is None or valid.all() else pa.py_buffer(np.packbits(valid, bitorder="little"))
    if type_ == pa.bool_():
        data = pa.py_buffer(np.packbits(values.astype(bool, copy=False), bitorder="little"))
    else:
        data = pa.py_buffer(np.ascontiguousarray(values, dtype=type_.to_pandas_dtype()))
    return pa.Array.from_buffers(type_, n, [bitmap, data], null_count=-1 if bitmap is not None else 0)


def _fixed_width(a: pa.Array, width: int) -> np.ndarray | None:
    """A null-free string array whose values all have ``width`` bytes, as an (n, width) uint8 matrix; else None."""
    if a.null_count or a.type != pa.string():
        return None
    offsets = np.frombuffer(a.buffers()[1], np.int32, len(a) + 1, a.offset * 4)
    if not (np.diff(offsets) == width).all():
        return None
    data = np.frombuffer(a.buffers()[2], np.uint8) if a.buffers()[2] is not None else np.zeros(0, np.uint8)
    return data[offsets[0]:offsets[-1]].reshape(len(a), width)


def _digits(values: np.ndarray) -> np.ndarray:
    """The 19 decimal digits of each value (all 19-digit, as ``10**18 <= time < 2**63`` was checked) as bytes."""
    return ((values[:, None] // _POW10) % 10 + 48).astype(np.uint8)


class _Columns:
    """The checked columns of one batch (objects and empty-frame records together); ``ok`` false: not proven."""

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
        name = f"{flight_id}.png".encode()
        fid, img = _fixed_width(e.field("flight_id"), len(flight_id)), _fixed_width(e.field("img_name"),
                                                                                    _TIME_DIGITS + len(name))
        if fid is None or img is None or not (fid == np.frombuffer(flight_id.encode(), np.uint8)).all():
            return
        if not ((img[:, _TIME_DIGITS:] == np.frombuffer(name, np.uint8)).all()
                and (img[:, :_TIME_DIGITS] == _digits(self.time)).all()):
            return
        is_obj = valid_mask(ids)
        if not (is_obj == valid_mask(bb)).all():
            return
        self.is_obj = is_obj
        all_obj = bool(is_obj.all())
        obj = None if all_obj else _arrow(is_obj, pa.bool_())
        if not all_obj:
            ids, bb = ids.filter(obj), bb.filter(obj)
        if not len(ids):
            self.ids, self.classes = pa.array([], pa.string()), pa.array([], pa.string())
            self.box, self.range = np.zeros((0, 4)), np.zeros(0)
            self.known, self.aoh = np.zeros(0, bool), np.zeros(0, np.int64)
            self.ok = True
            return
        offsets = _np(bb.offsets)
        if not (np.diff(offsets) == 4).all():
            return
        values = bb.values.slice(int(offsets[0]), int(offsets[-1] - offsets[0]))
        if values.null_count:
            return
        box = _np(values).reshape(-1, 4)
        if not np.isfinite(box).all():
            return
        x, y, w, h = box.T
        if not ((w > 0) & (h > 0) & (x >= -tol) & (y >= -tol) & (x + w <= width + tol) & (y + h <= height + tol)).all():
            return
        aoh = labels if all_obj else labels.filter(obj)
        if aoh.null_count or aoh.field("is_above_horizon").null_count:
            return
        aoh = _np(aoh.field("is_above_horizon"))
        if not np.isin(aoh, ABOVE_HORIZON_VALUES).all():
            return
        rng = blob.field("range_distance_m")
        rng = rng if all_obj else rng.filter(obj)
        known = valid_mask(rng)
        r = np.where(known, _slots(rng), 0.0)  # unknown ranges (NaN, null or no key) as 0 for the checks
        if not (np.isfinite(r) & (r >= 0)).all():
            return
        encoded = ids.dictionary_encode()
        try:
            names = [_class_of(i, 0) for i in encoded.dictionary.to_pylist()]
        except RecordProblem:
            return
        self.ids, self.id_codes, self.id_names = ids, _np(encoded.indices), encoded.dictionary.to_pylist()
        self.classes = pa.array(names, pa.string()).take(encoded.indices)
        self.box, self.range, self.known, self.aoh = box, r, known, aoh
        self.ok = True


def _id_ranks(parts: list[_Columns]) -> np.ndarray:
    """Each object's id as its rank among the flight's distinct ids (code point order = Arrow's UTF-8 order)."""
    names = sorted({n for c in parts if len(c.ids) for n in c.id_names})
    rank = {n: k for k, n in enumerate(names)}
    return np.concatenate([np.array([rank[n] for n in c.id_names], np.int64)[c.id_codes] if len(c.ids)
                           else np.zeros(0, np.int64) for c in parts])


def read_flight(fd: int, entry: FlightEntry, part: str, width: int, height: int, tolerance_px: float,
                spans: list[tuple[int, int]] | None, downloaded: np.ndarray | None = None,
                ) -> tuple[pa.Table, pa.Table, tuple, int, int, int] | None:
    """-> (frames, objects, track, entities read, outside the partial set, not downloaded), or None: use the
    exact path. ``track``: every object record in file order, in scope or not, as the arrays of
    :func:`pipeline.curation.ranges.track_ranges` (frame, time_ns, object_id, range_m, known).

    ``downloaded``: the times of the flight's fetched images (None: every frame counts as downloaded).
    """
    if entry.truncated is not None or any(b.n_in_strings for b in entry.batches):
        return None
    fid = entry.flight_id
    parts = []
    for ref in entry.batches:
        text = batch_text(fd, ref)
        e = parse_batch(text) if text is not None else None
        if e is None:
            return None
        cols = _Columns(e, fid, width, height, tolerance_px)
        if not cols.ok:
            return None
        parts.append(cols)
    if not parts:
        empty = (np.zeros(0, np.int64), np.zeros(0, np.int64), pa.array([], pa.string()), np.zeros(0), np.zeros(0, bool))
        return FRAMES.empty_table(), OBJECTS.empty_table(), empty, 0, 0, 0
    frame = np.concatenate([c.frame for c in parts])
    time = np.concatenate([c.time for c in parts])
    is_obj = np.concatenate([c.is_obj for c in parts])
    n = len(frame)
    keep = np.ones(n, bool) if spans is None else in_spans_mask(frame, spans)
    not_selected = int(n - keep.sum())
    not_downloaded = 0
    if downloaded is not None:
        got = np.isin(frame, fetched_frames(frame, time, downloaded))
        not_downloaded = int((keep & ~got).sum())
        keep &= got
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
    # The objects: kept ones only, sorted by (frame, object id), then one record per (frame, object).
    obj_keep = keep[is_obj]
    obj_frame = frame[is_obj][obj_keep]
    ranks = _id_ranks(parts)[obj_keep]
    order = np.lexsort((ranks, obj_frame))
    if len(order) > 1 and ((obj_frame[order][1:] == obj_frame[order][:-1]) & (ranks[order][1:] == ranks[order][:-1])).any():
        return None
    sel = np.flatnonzero(obj_keep)[order]  # positions among the flight's objects, in output order
    take = _arrow(sel, pa.int64())
    known = np.concatenate([c.known for c in parts])[sel]
    box = np.concatenate([c.box for c in parts])[sel]
    n_obj = len(sel)
    objects = pa.Table.from_arrays([
        pa.repeat(part, n_obj).cast(pa.string()), pa.repeat(fid, n_obj).cast(pa.string()),
        _arrow(obj_frame[order], pa.int64()), _arrow(time[is_obj][sel], pa.int64()),
        pa.concat_arrays([c.ids for c in parts]).take(take), pa.concat_arrays([c.classes for c in parts]).take(take),
        *(_arrow(col, pa.float64()) for col in box.T),
        _arrow(np.where(known, np.concatenate([c.range for c in parts])[sel], 0.0), pa.float64(), valid=known),
        _arrow(known, pa.bool_()),
        _arrow(np.concatenate([c.aoh for c in parts])[sel], pa.int8()),
    ], schema=OBJECTS)
    nf = len(frames_u)
    n_objects = np.bincount(np.searchsorted(frames_u, obj_frame), minlength=nf).astype(np.int32)
    frames = pa.Table.from_arrays([
        pa.repeat(part, nf).cast(pa.string()), pa.repeat(fid, nf).cast(pa.string()),
        _arrow(frames_u, pa.int64()), _arrow(times_u, pa.int64()),
        pc.binary_join_element_wise(pc.cast(_arrow(times_u, pa.int64()), pa.string()), f"{fid}.png", ""),
        _arrow(np.full(nf, width), pa.int32()), _arrow(np.full(nf, height), pa.int32()),
        _arrow(n_objects, pa.int32()),
    ], schema=FRAMES)
    track = (frame[is_obj], time[is_obj], pa.concat_arrays([c.ids for c in parts]),
             np.concatenate([c.range for c in parts]), np.concatenate([c.known for c in parts]))
    return frames, objects, track, n, not_selected, not_downloaded
