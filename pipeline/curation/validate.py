"""Validation of ground-truth records: one entity at a time, then the consistency of a whole flight.

Record checks (:func:`check_entity`): types; a 19-digit nanosecond time (below 2**63); ``img_name == <time><flight_id>.png``;
``flight_id`` equal to its ``samples`` key; a known class; a box of four finite numbers with positive size inside
the image; a range that is a finite number >= 0, or unknown (``NaN``, ``null`` or no key); ``is_above_horizon`` in
{-1, 0, 1}. An entity without ``id`` and ``bb`` is a frame record (a frame with no object).

Flight checks (:class:`FlightRecords`): one record per (frame, object) (later duplicates rejected, the first kept);
all records of a frame share its time (that of its first record); time increases with the frame number.

Every problem becomes a reject with its reason; nothing is repaired silently.

Scope comes first: :meth:`FlightRecords.finish` keeps the frames of the partial set (``spans``) whose image was
downloaded (``fetched``), and only those records meet the flight checks; the others are counted, not judged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import pyarrow as pa

from pipeline.aot import class_from_id
from pipeline.aot.encounters import in_spans
from pipeline.curation.schemas import FRAMES, OBJECTS
from pipeline.core.errors import AOTFormatError

ABOVE_HORIZON_VALUES = (-1, 0, 1)
_CLASS_OF: dict[str, str] = {}  # object id -> class, memoised (a file has few distinct ids)


class RecordProblem(Exception):
    """A record that breaks a rule; carries what could still be read of it."""

    def __init__(self, reason: str, frame: int | None = None, object_id: str | None = None):
        super().__init__(reason)
        self.reason, self.frame, self.object_id = reason, frame, object_id
        self.time_ns: int | None = None  # the record's time where it was readable (names the frame's image)


def _class_of(object_id: Any, frame: int) -> str:
    cls = _CLASS_OF.get(object_id) if isinstance(object_id, str) else None
    if cls is None:
        try:
            cls = class_from_id(object_id)
        except AOTFormatError as exc:
            raise RecordProblem(exc.problem, frame, object_id if isinstance(object_id, str) else None) from None
        _CLASS_OF[object_id] = cls
    return cls


def _number(v: Any) -> bool:
    return (type(v) is float or type(v) is int) and math.isfinite(v)


# One record: (frame, time_ns, object_id | None, class, x, y, w, h, range_m | None, is_above_horizon)
Record = tuple


def check_entity(e: Any, flight_id: str, width: int, height: int, tolerance_px: float = 0.0) -> Record:
    """The checked values of one entity, or :class:`RecordProblem`. Written flat: it runs once per label."""
    if type(e) is not dict:
        raise RecordProblem(f"entity is {type(e).__name__}, not a JSON object")
    blob = e.get("blob")
    frame = blob.get("frame") if type(blob) is dict else None
    if type(frame) is not int or not 0 <= frame < 2**63:
        raise RecordProblem(f"blob.frame is {frame!r}, not an integer >= 0" if type(blob) is dict
                            else "blob missing or not an object")
    oid = e.get("id")
    oid_seen = oid if type(oid) is str else None
    t = e.get("time")
    if type(t) is not int or not 10**18 <= t < 2**63:
        raise RecordProblem(f"time is {t!r}, not a 19-digit integer (ns)", frame, oid_seen)
    try:
        return _check_rest(e, blob, frame, t, oid, flight_id, width, height, tolerance_px)
    except RecordProblem as p:
        p.time_ns = t
        raise


def _check_rest(e: dict, blob: dict, frame: int, t: int, oid: Any, flight_id: str, width: int, height: int,
                tolerance_px: float) -> Record:
    oid_seen = oid if type(oid) is str else None
    if e.get("flight_id") != flight_id:
        raise RecordProblem(f"flight_id {e.get('flight_id')!r} differs from its samples key {flight_id!r}",
                            frame, oid_seen)
    img = e.get("img_name")
    if img != f"{t}{flight_id}.png":
        raise RecordProblem(f"img_name {img!r} is not <time><flight_id>.png ({t}{flight_id}.png)", frame, oid_seen)
    bb = e.get("bb")
    if oid is None and bb is None:  # an empty frame (a null id and box read as absent)
        return (frame, t, None, None, 0.0, 0.0, 0.0, 0.0, None, 0)
    if oid is None:
        raise RecordProblem("box without an object id", frame)
    cls = _class_of(oid, frame)
    if type(bb) is not list or len(bb) != 4 or not all(_number(v) for v in bb):
        raise RecordProblem(f"bb is {bb!r}, not [left, top, width, height] of 4 finite numbers", frame, oid)
    x, y, w, h = float(bb[0]), float(bb[1]), float(bb[2]), float(bb[3])
    if not (w > 0.0 and h > 0.0):
        raise RecordProblem(f"box {bb!r} has no positive size", frame, oid)
    if x < -tolerance_px or y < -tolerance_px or x + w > width + tolerance_px or y + h > height + tolerance_px:
        raise RecordProblem(f"box {bb!r} is not inside the {width}x{height} image", frame, oid)
    rng = blob.get("range_distance_m")
    if rng is not None:
        if type(rng) is not float and type(rng) is not int:
            raise RecordProblem(f"range_distance_m is {rng!r}, not a number", frame, oid)
        if rng != rng:  # NaN: unplanned object, unknown range
            rng = None
        elif not math.isfinite(rng) or rng < 0:
            raise RecordProblem(f"range_distance_m {rng!r} is not a finite distance >= 0", frame, oid)
        else:
            rng = float(rng)
    labels = e.get("labels")
    aoh = labels.get("is_above_horizon") if type(labels) is dict else None
    if type(aoh) is not int or aoh not in ABOVE_HORIZON_VALUES:
        raise RecordProblem(f"labels.is_above_horizon is {aoh!r}, not one of -1, 0, 1", frame, oid)
    return (frame, t, oid, cls, x, y, w, h, rng, aoh)


@dataclass
class Reject:
    entity_index: int
    frame: int | None
    object_id: str | None
    reason: str


@dataclass
class FlightRecords:
    """The checked records of one flight, in file order, until :meth:`finish` runs the flight-level checks."""

    part: str
    flight_id: str
    width: int
    height: int
    records: list[tuple[int, Record]] = field(default_factory=list)  # (entity index, record)

    def add(self, index: int, record: Record) -> None:
        self.records.append((index, record))

    def finish(self, spans: list[tuple[int, int]] | None = None, fetched: set[int] | None = None,
               ) -> tuple[pa.Table, pa.Table, list[Reject], int, int]:
        """-> (frames, objects, rejects, n outside the selection, n not downloaded).

        ``spans``: the partial set's frame ranges; ``fetched``: the frames whose image was downloaded (None: all).
        """
        records = self.records
        outside = not_downloaded = 0
        if spans is not None:
            kept = [r for r in records if in_spans(r[1][0], spans)]
            outside, records = len(records) - len(kept), kept
        if fetched is not None:
            kept = [r for r in records if r[1][0] in fetched]
            not_downloaded, records = len(records) - len(kept), kept
        rejects: list[Reject] = []
        bad: set[int] = set()
        seen: set[tuple[int, str]] = set()
        frame_time: dict[int, int] = {}
        for idx, (frame, t, oid, *_rest) in records:
            if oid is not None:
                if (frame, oid) in seen:
                    rejects.append(Reject(idx, frame, oid, f"duplicate record of ({frame}, {oid}); the first is kept"))
                    bad.add(idx)
                    continue
                seen.add((frame, oid))
            first = frame_time.setdefault(frame, t)
            if t != first:
                rejects.append(Reject(idx, frame, oid, f"time {t} differs from frame {frame}'s time {first}"))
                bad.add(idx)
        last = None
        bad_frames = set()
        for frame in sorted(frame_time):
            if last is not None and frame_time[frame] <= last:
                bad_frames.add(frame)
            else:
                last = frame_time[frame]
        if bad_frames:
            for idx, (frame, _t, oid, *_rest) in records:
                if frame in bad_frames and idx not in bad:
                    rejects.append(Reject(idx, frame, oid, f"time of frame {frame} does not increase with the frame number"))
                    bad.add(idx)
        good = [r for idx, r in records if idx not in bad] if bad else [r for _, r in records]
        return self._frames(good), self._objects(good), rejects, outside, not_downloaded

    def _frames(self, good: list[Record]) -> pa.Table:
        counts: dict[int, list[int]] = {}
        for frame, t, oid, *_ in good:
            c = counts.setdefault(frame, [t, 0])
            if oid is not None:
                c[1] += 1
        frames = sorted(counts)
        n = len(frames)
        return pa.Table.from_arrays([
            pa.array([self.part] * n, pa.string()), pa.array([self.flight_id] * n, pa.string()),
            pa.array(frames, pa.int64()), pa.array([counts[f][0] for f in frames], pa.int64()),
            pa.array([f"{counts[f][0]}{self.flight_id}.png" for f in frames], pa.string()),
            pa.array([self.width] * n, pa.int32()), pa.array([self.height] * n, pa.int32()),
            pa.array([counts[f][1] for f in frames], pa.int32()),
        ], schema=FRAMES)

    def _objects(self, good: list[Record]) -> pa.Table:
        objs = sorted((r for r in good if r[2] is not None), key=lambda r: (r[0], r[2]))
        n = len(objs)
        cols = list(zip(*objs)) if objs else [()] * 10
        return pa.Table.from_arrays([
            pa.array([self.part] * n, pa.string()), pa.array([self.flight_id] * n, pa.string()),
            pa.array(cols[0], pa.int64()), pa.array(cols[1], pa.int64()),
            pa.array(cols[2], pa.string()), pa.array(cols[3], pa.string()),
            pa.array(cols[4], pa.float64()), pa.array(cols[5], pa.float64()),
            pa.array(cols[6], pa.float64()), pa.array(cols[7], pa.float64()),
            pa.array(cols[8], pa.float64()), pa.array([r is not None for r in cols[8]], pa.bool_()),
            pa.array(cols[9], pa.int8()),
        ], schema=OBJECTS)
