"""Streaming reader of ``groundtruth.json``: bounded memory, fast, and exact about the real file's quirks.

The real part1 file is about 434 MiB, holds bare ``NaN`` tokens (which orjson and polars refuse) and is one JSON
document, so neither ``json.load`` (gigabytes of Python objects) nor a line reader fits. Two passes:

1. :func:`index_groundtruth` scans the bytes once, chunk by chunk, with numpy: real quotes (escapes honoured)
   give the in-string mask, brackets outside strings give the nesting depth. A tiny state machine over the few
   events at depth <= 3 (``samples``, flight keys, ``metadata``, ``entities``) records, per flight, its metadata
   and the byte spans of its entities array, cut at entity boundaries into batches of about ``batch_bytes``.
2. :func:`read_batch` reads one batch, turns bare ``NaN`` into ``null`` and parses it with orjson. A batch with an
   ``N`` inside a string (where a textual replacement could alter a string) is parsed by Python's json instead,
   which reads ``NaN`` itself; a batch that is not valid JSON is split into its elements for per-record reporting.

Memory is bounded by one chunk plus one batch; flights can then be read in any order (ingest sorts by flight id).
"""

from __future__ import annotations

import json
import os
from bisect import bisect_left
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import orjson

from pipeline.core.errors import AOTFormatError

CHUNK_BYTES = 8 << 20
BATCH_BYTES = 8 << 20
_QUOTE, _BACKSLASH, _COMMA, _N = 34, 92, 44, 78
# +1 for an opening bracket, -1 for a closing one: depth is a cumulative sum over the structural characters.
_LUT = np.zeros(256, np.int8)
_LUT[ord("{")] = _LUT[ord("[")] = 1
_LUT[ord("}")] = _LUT[ord("]")] = -1
_WHITESPACE = b" \t\r\n"


@dataclass(frozen=True)
class EntityBatch:
    """Bytes ``[start, end)`` of whole entities of one flight (a continuation batch starts with a comma)."""

    start: int
    end: int
    n_in_strings: bool  # an 'N' inside a string: parse with Python's json rather than replacing NaN textually


@dataclass
class FlightEntry:
    flight_id: str
    offset: int  # byte offset of the flight's object
    metadata: Any = None
    batches: list[EntityBatch] = field(default_factory=list)
    truncated: tuple[int, int] | None = None  # byte span of an entity cut off by the end of the file


@dataclass
class GroundTruthIndex:
    path: str
    size: int
    metadata: Any
    flights: list[FlightEntry]
    truncated: bool  # the file ended inside an entities array (the cut entity is in that flight's ``truncated``)


def _real_quotes(arr: np.ndarray, buf: bytes, lead_backslashes: int) -> np.ndarray:
    """Positions of the quotes that are not escaped (a quote after an odd run of backslashes is escaped)."""
    q = np.flatnonzero(arr == _QUOTE)
    if lead_backslashes == 0 and buf.find(b"\\") < 0:
        return q
    keep = np.ones(len(q), dtype=bool)
    for i, p in enumerate(q.tolist()):
        run = 0
        while p - run - 1 >= 0 and buf[p - run - 1] == _BACKSLASH:
            run += 1
        if run == p:  # the run reaches the chunk start: add the previous chunk's trailing backslashes
            run += lead_backslashes
        keep[i] = run % 2 == 0
    return q[keep]


def _trailing_backslashes(buf: bytes, previous: int) -> int:
    run = len(buf) - len(buf.rstrip(b"\\"))
    return run + previous if run == len(buf) else run


class _Structure:
    """Vectorised structure of one chunk: real quotes, structural characters outside strings and their depths."""

    def __init__(self, buf: bytes, *, depth: int, in_string: bool, lead_backslashes: int):
        self.arr = arr = np.frombuffer(buf, np.uint8)
        self.parity = 1 if in_string else 0
        self.quotes = q = _real_quotes(arr, buf, lead_backslashes)
        s = np.flatnonzero((arr == 123) | (arr == 125) | (arr == 91) | (arr == 93))
        if len(s) and (len(q) or in_string):
            s = s[((np.searchsorted(q, s) + self.parity) & 1) == 0]
        self.pos = s
        self.delta = _LUT[arr[s]].astype(np.int64)
        self.after = depth + np.cumsum(self.delta)
        self.before = self.after - self.delta
        self.start_depth = depth
        self.end_depth = int(self.after[-1]) if len(s) else depth
        self.end_in_string = bool((self.parity + len(q)) & 1)

    def depth_at(self, positions: np.ndarray, start_depth: int) -> np.ndarray:
        """Depth at each (non-structural) position: the depth after the last structural character before it."""
        k = np.searchsorted(self.pos, positions) - 1
        if not len(self.after):
            return np.full(len(positions), start_depth, dtype=np.int64)
        return np.where(k >= 0, self.after[np.maximum(k, 0)], start_depth)

    def shallow_openings(self, max_depth: int) -> list[tuple[int, int]]:
        """(position, depth) of the strings that open at depth <= ``max_depth``: only the few regions between
        structural characters that sit that shallow are searched, never the deep entity data."""
        n = len(self.arr)
        regions = [(0, int(self.pos[0]) if len(self.pos) else n, self.start_depth)] if self.start_depth <= max_depth else []
        for k in np.flatnonzero(self.after <= max_depth).tolist():
            hi = int(self.pos[k + 1]) if k + 1 < len(self.pos) else n
            regions.append((int(self.pos[k]), hi, int(self.after[k])))
        out = []
        q = self.quotes
        for lo, hi, depth in regions:
            a, b = int(np.searchsorted(q, lo)), int(np.searchsorted(q, hi))
            out += [(int(q[i]), depth) for i in range(a, b) if (i + self.parity) % 2 == 0]
        return out

    def inside_string(self, positions: np.ndarray) -> np.ndarray:
        return ((np.searchsorted(self.quotes, positions) + self.parity) & 1).astype(bool)


class _Indexer:
    """The state machine over the coarse events of the document (depth <= 3)."""

    def __init__(self, path: str, fd: int, size: int, batch_bytes: int):
        self.path, self.fd, self.size, self.batch_bytes = path, fd, size, batch_bytes
        self.depth, self.in_string, self.backslashes = 0, False, 0
        self.kind: list[str | None] = [None] * 6   # container kind at each depth 1..4
        self.opener: list[int] = [0] * 6           # its opening character
        self.key: list[str | None] = [None] * 6    # the last key read at that depth
        self.start: list[int] = [0] * 6            # its opening byte
        self.metadata: Any = None
        self.flights: list[FlightEntry] = []
        self.flight: FlightEntry | None = None
        self.batch_start = 0
        self.last_end: int | None = None           # end of the last complete entity in the open entities array
        self.n_in_strings: list[int] = []          # absolute positions of 'N' inside strings (rare)
        self.closed = False

    def error(self, problem: str, pos: int) -> AOTFormatError:
        return AOTFormatError(f"{problem} (byte {pos})", file=self.path)

    # -- per chunk ---------------------------------------------------------------------------------------------
    def feed(self, buf: bytes, base: int) -> None:
        st = _Structure(buf, depth=self.depth, in_string=self.in_string, lead_backslashes=self.backslashes)
        if len(st.after) and int(st.after.min()) < 0:
            raise self.error("unbalanced closing bracket", base + int(st.pos[int(np.argmax(st.after < 0))]))
        n = np.flatnonzero(st.arr == _N)
        if len(n):
            self.n_in_strings.extend((n[st.inside_string(n)] + base).tolist())
        ends = st.pos[(st.after == 4) & (st.delta == -1)] + base
        coarse = np.flatnonzero(np.minimum(st.before, st.after) <= 3)
        events = [(int(st.pos[i]) + base, int(st.delta[i]), int(st.before[i])) for i in coarse.tolist()]
        openings = st.shallow_openings(3)
        if openings:
            events += [(p + base, 0, d) for p, d in openings]
            events.sort()
        cursor = base
        for pos, delta, depth in events:
            self.cut(ends, cursor, pos)
            cursor = pos
            if delta == 0:
                self.on_string(pos, depth)
            elif delta > 0:
                self.on_open(pos, buf[pos - base], depth)
            else:
                self.on_close(pos, buf[pos - base], depth)
        self.cut(ends, cursor, base + len(buf))
        self.depth, self.in_string = st.end_depth, st.end_in_string
        self.backslashes = _trailing_backslashes(buf, self.backslashes)

    def cut(self, ends: np.ndarray, lo: int, hi: int) -> None:
        """Inside an open entities array, close a batch at the first entity end past ``batch_bytes``."""
        if self.kind[4] != "entities":
            return
        i, j = int(np.searchsorted(ends, lo)), int(np.searchsorted(ends, hi))
        if j <= i:
            return
        self.last_end = int(ends[j - 1]) + 1
        while True:
            k = max(i, int(np.searchsorted(ends, self.batch_start + self.batch_bytes - 1)))
            if k >= j:
                return
            end = int(ends[k]) + 1
            self.emit(self.batch_start, end)
            self.batch_start, i = end, k + 1

    def emit(self, start: int, end: int) -> None:
        k = bisect_left(self.n_in_strings, start)
        flagged = k < len(self.n_in_strings) and self.n_in_strings[k] < end
        self.flight.batches.append(EntityBatch(start, end, flagged))

    # -- events ------------------------------------------------------------------------------------------------
    def on_string(self, pos: int, depth: int) -> None:
        if depth < 1 or self.kind[depth] not in ("root", "samples", "flight"):
            return
        key = self.read_key(pos)
        if key is not None:
            self.key[depth] = key

    def read_key(self, pos: int) -> str | None:
        """The string at ``pos`` if it is an object key (followed by ':'), else None. Keys are short."""
        raw = os.pread(self.fd, 4096, pos)
        j = 0
        while True:
            j = raw.find(b'"', j + 1)
            if j < 0:
                return None
            run = len(raw[:j]) - len(raw[:j].rstrip(b"\\"))
            if run % 2 == 0:
                break
        if not raw[j + 1:].lstrip(_WHITESPACE).startswith(b":"):
            return None
        return json.loads(raw[: j + 1])

    def on_open(self, pos: int, char: int, depth: int) -> None:
        child = depth + 1
        brace = char == ord("{")
        parent = "top" if depth == 0 else self.kind[depth]
        key = self.key[depth] if depth else None
        if parent == "top":
            if not brace or self.closed:
                raise self.error("the document is not one JSON object", pos)
            new = "root"
        elif parent == "root":
            if key == "samples":
                if not brace:
                    raise self.error("'samples' is a list; expected an object keyed by flight id", pos)
                new = "samples"
            else:
                new = "root_meta" if key == "metadata" and brace else "skip"
        elif parent == "samples":
            if not brace:
                raise self.error(f"samples[{key!r}] is a list; expected a flight object", pos)
            if key is None:
                raise self.error("a flight object without a key", pos)
            self.flight = FlightEntry(key, pos)
            new = "flight"
        elif parent == "flight":
            if key == "entities":
                if brace:
                    raise self.error(f"samples[{self.flight.flight_id!r}].entities is not a list", pos)
                new = "entities"
                self.batch_start, self.last_end = pos + 1, None
            else:
                new = "flight_meta" if key == "metadata" and brace else "skip"
        else:
            new = "skip"
        self.kind[child], self.opener[child], self.start[child], self.key[child] = new, char, pos, None

    def on_close(self, pos: int, char: int, depth: int) -> None:
        kind = self.kind[depth]
        if (self.opener[depth] == ord("{")) != (char == ord("}")):
            raise self.error(f"{chr(char)!r} closes a {chr(self.opener[depth])!r}", pos)
        if kind == "root_meta":
            self.metadata = self.parse_span(self.start[depth], pos + 1)
        elif kind == "flight_meta":
            self.flight.metadata = self.parse_span(self.start[depth], pos + 1)
        elif kind == "entities":
            if pos > self.batch_start:
                self.emit(self.batch_start, pos)
        elif kind == "flight":
            self.flights.append(self.flight)
            self.flight = None
        elif kind == "root":
            self.closed = True
        self.kind[depth] = None

    def parse_span(self, start: int, end: int) -> Any:
        raw = os.pread(self.fd, end - start, start)
        try:
            return json.loads(raw)
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise self.error(f"metadata is not JSON ({exc})", start) from None

    # -- end of file -------------------------------------------------------------------------------------------
    def finish(self) -> GroundTruthIndex:
        if self.closed and self.depth == 0 and not self.in_string:
            return GroundTruthIndex(self.path, self.size, self.metadata, self.flights, truncated=False)
        if self.kind[4] != "entities" or self.flight is None:
            where = next((k for k in reversed(self.kind) if k), "the document")
            raise self.error(f"file ends inside {where} (truncated?)", self.size)
        tail = self.batch_start
        if self.last_end is not None and self.last_end > self.batch_start:
            self.emit(self.batch_start, self.last_end)
            tail = self.last_end
        self.flight.truncated = (tail, self.size)
        self.flights.append(self.flight)
        return GroundTruthIndex(self.path, self.size, self.metadata, self.flights, truncated=True)


def index_groundtruth(
    path: str | os.PathLike,
    *,
    batch_bytes: int = BATCH_BYTES,
    chunk_bytes: int = CHUNK_BYTES,
    progress: Callable[[int], None] | None = None,
) -> GroundTruthIndex:
    """One pass over the file: flights (in file order), their metadata and entity batches. ``progress(n_bytes)``."""
    path = str(path)
    size = os.path.getsize(path)
    with open(path, "rb", buffering=0) as fh:
        indexer = _Indexer(path, fh.fileno(), size, max(1, int(batch_bytes)))
        base = 0
        while buf := fh.read(chunk_bytes):
            indexer.feed(buf, base)
            base += len(buf)
            if progress:
                progress(len(buf))
        return indexer.finish()


def split_elements(body: bytes) -> list[tuple[int, int]]:
    """Spans of the top-level comma-separated elements of ``body`` (no enclosing brackets), stripped."""
    if not body.strip(_WHITESPACE):
        return []
    st = _Structure(body, depth=0, in_string=False, lead_backslashes=0)
    commas = np.flatnonzero(st.arr == _COMMA)
    if len(commas):
        commas = commas[~st.inside_string(commas)]
        commas = commas[st.depth_at(commas, 0) == 0]
    bounds = [-1, *commas.tolist(), len(body)]
    spans = []
    for a, b in zip(bounds[:-1], bounds[1:]):
        piece = body[a + 1:b]
        lead = len(piece) - len(piece.lstrip(_WHITESPACE))
        spans.append((a + 1 + lead, a + 1 + len(piece.rstrip(_WHITESPACE))))
    return spans


@dataclass
class Batch:
    """The parsed entities of one batch; ``raw(i)`` gives entity i's exact text (for rejects)."""

    entities: list[Any]
    body: bytes
    spans: list[tuple[int, int]] | None = None
    errors: dict[int, str] = field(default_factory=dict)  # element index -> why it is not JSON

    def raw(self, i: int) -> str:
        if self.spans is None:
            self.spans = split_elements(self.body)
        a, b = self.spans[i]
        return self.body[a:b].decode("utf-8", errors="replace")


def batch_body(data: bytes) -> bytes:
    """A batch's bytes without the comma that separates it from the previous batch."""
    body = data.lstrip(_WHITESPACE)
    return body[1:] if body.startswith(b",") else body


def read_batch(fd: int, batch: EntityBatch) -> Batch:
    """Parse one batch. Elements that are not JSON become ``None`` with their error in ``Batch.errors``."""
    body = batch_body(os.pread(fd, batch.end - batch.start, batch.start))
    text = b"[" + body + b"]"
    try:
        if batch.n_in_strings:
            return Batch(json.loads(text), body)
        return Batch(orjson.loads(text.replace(b"NaN", b"null")), body)
    except (orjson.JSONDecodeError, json.JSONDecodeError, UnicodeDecodeError):
        pass
    # Slow path, only for broken batches: parse element by element so that one bad record costs one reject.
    spans = split_elements(body)
    out = Batch([], body, spans)
    for i, (a, b) in enumerate(spans):
        piece = body[a:b]
        try:
            out.entities.append(json.loads(piece) if piece else None)
            if not piece:
                out.errors[i] = "empty element in the entities array"
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            out.entities.append(None)
            out.errors[i] = f"not JSON ({exc.msg if hasattr(exc, 'msg') else exc})"
    return out


def iter_batches(fd: int, entry: FlightEntry) -> Iterator[Batch]:
    for batch in entry.batches:
        yield read_batch(fd, batch)
