"""Ingest: every part's ``groundtruth.json`` -> typed, sorted ``frames`` / ``objects`` tables and ``rejects``.

Parts are discovered from the raw tree (``<raw>/<part>/ImageSets/groundtruth.json``, sorted); flights are read in
sorted flight-id order through the streaming index (:mod:`pipeline.aot.stream`), so the outputs come out sorted
without ever holding more than one flight. The partial set uses the one shared implementation
(:func:`pipeline.aot.encounters.read_encounters` + :class:`~pipeline.aot.encounters.PartialSelection`).

What is in scope: the partial set (``partial: true``) and, given the download manifest, the frames whose image
was fetched (``download.s3.flights: N`` or a partial download fetch fewer images than the ground truth lists;
see :mod:`pipeline.curation.downloaded`). Records outside it are counted, not judged: they are neither rows nor
rejects. Accounting, asserted for every run: records in (the entities read) = records out (objects + empty-frame
records) + rejects + not_selected (outside the partial set) + not_downloaded (their frame's image is missing).

Beside them, ``ranges.parquet`` (:mod:`pipeline.curation.ranges`): every ranged object record of the flights in
scope, the frames outside the partial set or without an image included, so that fix_labels' track rules see the
whole track. A side table (metric ``track_ranges``): it does not enter the accounting.

Flights are parsed and checked by a small thread pool (Arrow's reader and numpy release the GIL), at most
``2 * workers`` flights ahead of the writer, and consumed in sorted order: the bytes do not depend on ``workers``.
"""

from __future__ import annotations

import os
from bisect import bisect_right
from collections import deque
from collections.abc import Callable, Iterable, Iterator, Mapping
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
from tqdm import tqdm

from pipeline.aot import GROUNDTRUTH_JSON, VALID_ENCOUNTERS_JSON, validate_flight_id
from pipeline.aot.encounters import PartialSelection, in_spans, read_encounters
from pipeline.aot.layout import PART_RE
from pipeline.aot.stream import BATCH_BYTES, Batch, FlightEntry, index_groundtruth, read_batch
from pipeline.curation.columnar import read_flight
from pipeline.curation.downloaded import Downloaded, downloaded_images
from pipeline.curation.ranges import track_ranges, track_ranges_of_records
from pipeline.curation.schemas import FRAMES, OBJECTS, RANGES, REJECTS, ParquetSink, write_table
from pipeline.curation.validate import FlightRecords, RecordProblem, check_entity
from pipeline.core.errors import AOTFormatError
from pipeline.core.params import ParamsError, config_from_section

FRAMES_FILE, OBJECTS_FILE, REJECTS_FILE = "frames.parquet", "objects.parquet", "rejects.parquet"
RANGES_FILE = "ranges.parquet"  # the full range tracks (pipeline.curation.ranges), beside the objects
DEFAULT_WORKERS = 2
_NO_IMAGES = np.zeros(0, np.int64)


def discover_parts(raw_root: str | Path) -> list[str]:
    """The parts present under the raw root (those with a ground truth), sorted."""
    root = Path(raw_root)
    if not root.is_dir():
        raise AOTFormatError("raw data folder not found", file=str(root))
    parts = sorted(p.name for p in root.iterdir() if PART_RE.fullmatch(p.name) and (p / GROUNDTRUTH_JSON).is_file())
    if not parts:
        raise AOTFormatError(f"no <part>/{GROUNDTRUTH_JSON} found", file=str(root))
    return parts


def load_selection(raw_root: str | Path, part: str) -> PartialSelection:
    path = Path(raw_root) / part / VALID_ENCOUNTERS_JSON
    if not path.is_file():
        raise AOTFormatError("valid-encounters file missing (needed for partial: true)", file=str(path))
    return PartialSelection(read_encounters(str(path)))


@dataclass
class Counts:
    parts: int = 0
    flights_in_files: int = 0
    flights_not_selected: int = 0
    flights: int = 0
    flights_not_downloaded: int = 0  # selected flights of which the manifest lists no image
    entities_read: int = 0
    not_selected: int = 0            # records outside the partial set
    not_downloaded: int = 0          # records in scope whose frame's image the download did not fetch
    objects: int = 0
    frames: int = 0
    frame_records: int = 0
    rejects: int = 0
    rejects_by_reason: dict[str, int] = field(default_factory=dict)
    # Side table, outside the accounting: ranged object records of the flights in scope, selected or not.
    track_ranges: int = 0

    def as_metrics(self) -> dict[str, Any]:
        records_in = self.entities_read
        records_out = self.objects + self.frame_records
        if records_in != records_out + self.rejects + self.not_selected + self.not_downloaded:
            raise AssertionError(f"ingest lost records: in {records_in} != out {records_out} + rejects {self.rejects}"
                                 f" + not selected {self.not_selected} + not downloaded {self.not_downloaded}")
        out = {k: v for k, v in self.__dict__.items() if k != "rejects_by_reason"}
        out.update(records_in=records_in, records_out=records_out,
                   rejects_by_reason=dict(sorted(self.rejects_by_reason.items())))
        return out


def _reason_kind(reason: str) -> str:
    """The reason without its values, so metrics count kinds (``box [..] is not inside`` -> ``box is not inside``)."""
    words = [w for w in reason.split() if not any(c.isdigit() for c in w) and not w.startswith(("'", "[", "("))]
    return " ".join(words[:6])


def _in_order(fn: Callable[[Any], Any], items: Iterable[Any], workers: int) -> Iterator[tuple[Any, Any]]:
    """``(item, fn(item))`` in input order, at most ``2 * workers`` items in flight (bounded memory)."""
    if workers <= 1:
        for item in items:
            yield item, fn(item)
        return
    with ThreadPoolExecutor(workers, thread_name_prefix="ingest") as pool:
        pending: deque = deque()
        for item in items:
            pending.append((item, pool.submit(fn, item)))
            if len(pending) > 2 * workers:
                done, future = pending.popleft()
                yield done, future.result()
        while pending:
            done, future = pending.popleft()
            yield done, future.result()


def _resolution(entry: FlightEntry, path: str) -> tuple[int, int]:
    meta = entry.metadata
    res = meta.get("resolution") if isinstance(meta, dict) else None
    w, h = (res.get("width"), res.get("height")) if isinstance(res, dict) else (None, None)
    if not all(type(v) is int and v > 0 for v in (w, h)):
        raise AOTFormatError("metadata.resolution must hold positive integer width and height",
                             file=path, record=f"samples[{entry.flight_id!r}].metadata")
    return w, h


class _Ingest:
    def __init__(self, out_dir: Path, *, strict: bool, tolerance_px: float, batch_bytes: int, progress: bool,
                 fast: bool = True, workers: int = DEFAULT_WORKERS):
        self.fast, self.workers = fast, max(1, int(workers))
        self.strict, self.tolerance_px, self.batch_bytes, self.progress = strict, tolerance_px, batch_bytes, progress
        self.frames = ParquetSink(out_dir / FRAMES_FILE, FRAMES)
        self.objects = ParquetSink(out_dir / OBJECTS_FILE, OBJECTS)
        self.ranges = ParquetSink(out_dir / RANGES_FILE, RANGES)
        self.rejects: list[dict[str, Any]] = []
        self.counts = Counts()

    def reject(self, path: str, part: str, flight_id: str, index: int, frame: int | None, object_id: str | None,
               reason: str, record: str) -> None:
        if self.strict:
            where = f"samples[{flight_id!r}].entities[{index}]" + (f" (frame {frame})" if frame is not None else "")
            raise AOTFormatError(reason, file=path, record=where)
        self.rejects.append(dict(part=part, flight_id=flight_id, entity_index=index, frame=frame,
                                 object_id=object_id, reason=reason, record=record))
        kind = _reason_kind(reason)
        self.counts.rejects += 1
        self.counts.rejects_by_reason[kind] = self.counts.rejects_by_reason.get(kind, 0) + 1

    def part(self, path: str, part: str, selection: PartialSelection | None, downloaded: Downloaded | None) -> None:
        bar = tqdm(total=os.path.getsize(path), unit="B", unit_scale=True, desc=f"index {part}",
                   disable=not self.progress, leave=False)
        index = index_groundtruth(path, batch_bytes=self.batch_bytes, progress=bar.update)
        bar.close()
        entries = sorted(index.flights, key=lambda f: f.flight_id)
        for a, b in zip(entries, entries[1:]):
            if a.flight_id == b.flight_id:
                raise AOTFormatError("flight id appears twice in samples", file=path, record=f"samples[{a.flight_id!r}]")
        self.counts.parts += 1
        self.counts.flights_in_files += len(entries)
        todo = []
        for entry in entries:
            spans = None
            if selection is not None:
                spans = selection.spans.get(entry.flight_id)
                if spans is None:
                    self.counts.flights_not_selected += 1
                    continue
            times = None
            if downloaded is not None:
                times = downloaded.get((part, entry.flight_id), _NO_IMAGES)
                self.counts.flights_not_downloaded += not len(times)
            todo.append((entry, spans, times))
        with open(path, "rb", buffering=0) as fh:
            fd = fh.fileno()
            bar = tqdm(total=len(todo), desc=f"ingest {part}", unit="flight", disable=not self.progress, leave=False)
            for (entry, spans, times), (width, height, fast) in _in_order(
                    lambda item: self.prepare(fd, path, part, *item), todo, self.workers):
                if fast is not None:
                    frames, objects, ranges, n, not_selected, not_downloaded = fast
                    self.add(frames, objects, ranges, n, not_selected, not_downloaded,
                             frame_records=n - not_selected - not_downloaded - objects.num_rows)
                else:
                    self.exact_flight(fd, path, part, entry, spans, width, height, times)
                bar.update(1)
            bar.close()

    def prepare(self, fd: int, path: str, part: str, entry: FlightEntry, spans: list[tuple[int, int]] | None,
                times: np.ndarray | None) -> tuple[int, int, tuple | None]:
        """(width, height, the fast path's result or None); runs in the pool, so it touches no shared state."""
        fid = entry.flight_id
        validate_flight_id(fid, file=path, record=f"samples[{fid!r}]")
        width, height = _resolution(entry, path)
        fast = read_flight(fd, entry, part, width, height, self.tolerance_px, spans, times) if self.fast else None
        if fast is not None:  # the track's arrays as the ranges table, here in the pool
            fast = (*fast[:2], track_ranges(part, fid, *fast[2]), *fast[3:])
        return width, height, fast

    def add(self, frames: pa.Table, objects: pa.Table, ranges: pa.Table, n: int, not_selected: int,
            not_downloaded: int, *, frame_records: int) -> None:
        c = self.counts
        c.entities_read += n
        c.not_selected += not_selected
        c.not_downloaded += not_downloaded
        c.flights += 1
        c.frames += frames.num_rows
        c.objects += objects.num_rows
        c.frame_records += frame_records
        c.track_ranges += ranges.num_rows
        self.frames.write(frames)
        self.objects.write(objects)
        self.ranges.write(ranges)

    def exact_flight(self, fd: int, path: str, part: str, entry: FlightEntry, spans: list[tuple[int, int]] | None,
                     width: int, height: int, times: np.ndarray | None = None) -> None:
        """The per-record path: names every problem (the fast path only proves there is none).

        A record's problem counts only in scope: a frame outside the partial set, or whose image was not fetched
        (``times``: the fetched images' times), is counted as such instead. A frame is fetched when a record of
        it, good or bad, has a readable time naming a fetched image -- the fast path's rule, on good records.
        """
        fid = entry.flight_id
        records = FlightRecords(part, fid, width, height)
        firsts: list[int] = []  # first entity index of every batch, to find a record's raw text again
        problems: list[tuple[int, RecordProblem, str]] = []  # judged once the fetched frames are known
        index, tol = 0, self.tolerance_px
        for batch_ref in entry.batches:
            batch = read_batch(fd, batch_ref)
            firsts.append(index)
            for i, e in enumerate(batch.entities):
                try:
                    if i in batch.errors:
                        raise RecordProblem(batch.errors[i])
                    records.add(index + i, check_entity(e, fid, width, height, tol))
                except RecordProblem as p:
                    problems.append((index + i, p, batch.raw(i)))
            index += len(batch.entities)
        fetched = None
        if times is not None:
            wanted = set(times.tolist())
            fetched = {r[0] for _, r in records.records if r[1] in wanted}
            fetched |= {p.frame for _, p, _ in problems if p.frame is not None and p.time_ns in wanted}
        not_selected = not_downloaded = 0
        for idx, p, raw in problems:
            if p.frame is not None and spans is not None and not in_spans(p.frame, spans):
                not_selected += 1  # outside the partial set: not ingested, so not a reject either
            elif p.frame is not None and fetched is not None and p.frame not in fetched:
                not_downloaded += 1
            else:
                self.reject(path, part, fid, idx, p.frame, p.object_id, p.reason, raw)
        if entry.truncated is not None:
            a, b = entry.truncated
            tail = os.pread(fd, b - a, a).lstrip(b" \t\r\n,").decode("utf-8", errors="replace")
            self.reject(path, part, fid, index, None, None, "file truncated inside this entity", tail)
            index += 1
        ranges = track_ranges_of_records(part, fid, [r for _, r in records.records])  # before the selection
        frames, objects, rejects, outside, missing = records.finish(spans, fetched)
        reread: dict[int, Batch] = {}  # flight-level rejects are rare: re-read their batches, once each
        for r in sorted(rejects, key=lambda r: r.entity_index):
            k = bisect_right(firsts, r.entity_index) - 1
            if k not in reread:
                reread[k] = read_batch(fd, entry.batches[k])
            raw = reread[k].raw(r.entity_index - firsts[k])
            self.reject(path, part, fid, r.entity_index, r.frame, r.object_id, r.reason, raw)
        self.add(frames, objects, ranges, index, not_selected + outside, not_downloaded + missing,
                 frame_records=len(records.records) - outside - missing - len(rejects) - objects.num_rows)

    def close(self, out_dir: Path) -> None:
        self.frames.close()
        self.objects.close()
        self.ranges.close()
        rows = sorted(self.rejects, key=lambda r: (r["part"], r["flight_id"], r["entity_index"]))
        table = pa.Table.from_pylist(rows, schema=REJECTS) if rows else REJECTS.empty_table()
        write_table(out_dir / REJECTS_FILE, table, REJECTS)


@dataclass(frozen=True)
class IngestOptions:
    """The ``ingest`` section of params.yaml (defaults = the file's; a test compares them)."""

    partial: bool = True
    strict: bool = False
    box_tolerance_px: float = 0.0
    batch_mib: float = 8.0
    match_manifest: bool = True
    workers: int = DEFAULT_WORKERS

    def __post_init__(self):
        if self.box_tolerance_px < 0 or self.batch_mib <= 0 or self.workers < 1:
            raise ParamsError(f"ingest: box_tolerance_px must be >= 0, batch_mib > 0 and workers >= 1 (got "
                              f"{self.box_tolerance_px}, {self.batch_mib}, {self.workers})")


def ingest_options(cfg: Mapping[str, Any] | None, file: str = "params.yaml") -> IngestOptions:
    """The section read strictly (unknown keys refused, numbers checked, never truncated)."""
    return config_from_section(IngestOptions, cfg, "ingest", file=file)


def ingest(
    raw_root: str | Path,
    out_dir: str | Path,
    *,
    partial: bool = True,
    strict: bool = False,
    box_tolerance_px: float = 0.0,
    batch_bytes: int = BATCH_BYTES,
    progress: bool = False,
    fast: bool = True,
    manifest: str | Path | None = None,
    workers: int = DEFAULT_WORKERS,
) -> dict[str, Any]:
    """Ingest every part under ``raw_root`` into ``out_dir``; returns the metrics (counts).

    ``manifest``: the download manifest (data/raw/manifest.parquet); given, only frames whose image it lists are
    ingested, the others count as ``not_downloaded``. ``workers``: threads parsing flights (same bytes for any).
    ``fast=False`` sends every flight through the exact per-record path (the outputs are identical; tests
    use it to prove that).
    """
    out_dir = Path(out_dir)
    parts = discover_parts(raw_root)
    selections = {p: load_selection(raw_root, p) if partial else None for p in parts}
    downloaded = downloaded_images(manifest) if manifest is not None else None
    run = _Ingest(out_dir, strict=strict, tolerance_px=box_tolerance_px, batch_bytes=batch_bytes, progress=progress,
                  fast=fast, workers=workers)
    for part in parts:
        run.part(str(Path(raw_root) / part / GROUNDTRUTH_JSON), part, selections[part], downloaded)
    run.close(out_dir)
    metrics = run.counts.as_metrics()
    metrics.update(partial=bool(partial), manifest=manifest is not None)
    return metrics


def ingest_file(path: str | Path, part: str, out_dir: str | Path, **kwargs: Any) -> dict[str, Any]:
    """One ground-truth file, everything kept (the benchmark's entry point)."""
    out_dir = Path(out_dir)
    run = _Ingest(out_dir, strict=kwargs.get("strict", False), tolerance_px=kwargs.get("box_tolerance_px", 0.0),
                  batch_bytes=kwargs.get("batch_bytes", BATCH_BYTES), progress=kwargs.get("progress", False),
                  workers=kwargs.get("workers", DEFAULT_WORKERS))
    run.part(str(path), part, None, None)
    run.close(out_dir)
    return run.counts.as_metrics()
