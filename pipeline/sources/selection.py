"""What to fetch or verify of an AOT tree: the parts' ImageSets files, the flights (``flights: N``), the images
of the partial set, and the local path of a key (built only after the key passed the layout check).

Shared by the ``s3`` source (:mod:`pipeline.sources.s3`) and the ``local`` one (:mod:`pipeline.sources.local`);
imports no S3 client library.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.compute as pc

from pipeline.aot.encounters import PartialSelection, in_spans_mask, read_encounters
from pipeline.aot.layout import (
    GROUNDTRUTH_CSV,
    GROUNDTRUTH_JSON,
    IMAGE_NAME_RE,
    IMAGESETS_FILES,
    VALID_ENCOUNTERS_CSV,
    VALID_ENCOUNTERS_JSON,
    parse_image_key,
    parse_image_name,
    validate_flight_id,
    validate_part,
)
from pipeline.aot.stream import FlightEntry, index_groundtruth, read_batch
from pipeline.aot.batches import frames_and_names
from pipeline.core.errors import AOTFormatError

DEFAULT_PARTS = ("part1",)
REQUIRED_IMAGESETS = (GROUNDTRUTH_JSON, VALID_ENCOUNTERS_JSON)
OPTIONAL_IMAGESETS = (GROUNDTRUTH_CSV, VALID_ENCOUNTERS_CSV)


@dataclass(frozen=True)
class RemoteObject:
    key: str
    size: int
    etag: str | None


@dataclass
class DownloadResult:
    rows: list[dict[str, Any]]
    counts: dict[str, int] = field(default_factory=dict)


def local_path(out: str | Path, key: str) -> Path:
    """The local path of an AOT key, built only after the key passed the layout check.

    Accepted: ``<part>/<one of the ImageSets files>`` and ``<part>/Images/<flight>/<time><flight>.png``. Anything
    else (``..``, absolute keys, odd characters) raises :class:`AOTFormatError` before a path exists.
    """
    part, _, rest = key.partition("/") if isinstance(key, str) else ("", "", "")
    if not (rest in IMAGESETS_FILES and _is_part(part)):
        parse_image_key(key)  # raises with the key in the message
    root = Path(os.path.abspath(out))
    path = root.joinpath(*key.split("/"))
    # Belt and braces, lexically (the part folder may be a link made by the local source).
    if root not in Path(os.path.normpath(path)).parents:
        raise AOTFormatError(f"key {key!r} would leave the target directory")
    return path


def _is_part(part: str) -> bool:
    try:
        validate_part(part)
    except AOTFormatError:
        return False
    return True


def select_flights(flight_ids: Iterable[str], n: int | None) -> list[str]:
    """The deterministic subset ``--flights N``: the first ``n`` flight ids in sorted order (all when None)."""
    ordered = sorted(set(flight_ids))
    if n is None:
        return ordered
    if n < 1:
        raise ValueError(f"flights must be >= 1 or None, got {n}")
    return ordered[:n]


def partial_image_names(
    groundtruth_path: str | Path, encounters_path: str | Path, *, flights: int | None = None, workers: int = 2
) -> dict[str, list[str]]:
    """Flight id -> sorted image names of the frames the partial set keeps (the first ``flights`` flights).

    The frame -> image name mapping comes from the ground truth's entities (one per frame and object; empty
    frames have one too), read with the streaming index :mod:`pipeline.aot.stream` (bounded memory: the real
    file is 434 MiB). Each batch is parsed as columns by Arrow (``frames_and_names``); a batch Arrow refuses goes
    through Python's reader, record by record, with the same rule. Entities that are not JSON objects are left to
    ingest, which reports them. Every kept name must be ``<time><flight id>.png`` of its own flight. Flights are
    read by ``workers`` threads (Arrow releases the GIL); the first bad name in file order is the one reported.
    """
    selection = PartialSelection(read_encounters(str(encounters_path)))
    for flight_id in selection.flights:
        validate_flight_id(flight_id, file=str(encounters_path))
    wanted = set(select_flights(selection.flights, flights))
    index = index_groundtruth(groundtruth_path)
    names: dict[str, list[str]] = {f: [] for f in wanted}
    with open(groundtruth_path, "rb") as fh, ThreadPoolExecutor(max(1, workers)) as pool:
        todo = [e for e in index.flights if e.flight_id in wanted]
        found = pool.map(lambda e: _flight_names(fh.fileno(), e, selection, str(groundtruth_path)), todo)
        for entry, kept in zip(todo, found):
            names[entry.flight_id] = sorted(set(names[entry.flight_id]) | set(kept))
    return dict(sorted(names.items()))


_NAME_PATTERN = f"^{IMAGE_NAME_RE.pattern}$"


def _flight_names(fd: int, entry: FlightEntry, selection: PartialSelection, path: str) -> list[str]:
    """The image names of one flight's kept frames, in the order of the file, each checked."""
    fid, spans = entry.flight_id, selection.spans[entry.flight_id]
    kept: dict[Any, None] = {}
    arrow_names, by_python = [], False
    for ref in entry.batches:
        cols = frames_and_names(fd, ref)
        if cols is not None:
            frame, valid, img_name = cols
            mask = valid & in_spans_mask(frame, spans)
            if not mask.any():
                continue
            chosen = img_name.filter(pa.array(mask))
            if not chosen.null_count:
                kept.update(dict.fromkeys(chosen.to_pylist()))
                arrow_names.append(chosen)
                continue
        by_python = True
        for ent in read_batch(fd, ref).entities:   # refused by Arrow, or a kept record without a name
            blob = ent.get("blob") if isinstance(ent, dict) else None
            frame = blob.get("frame") if isinstance(blob, dict) else None
            if isinstance(frame, int) and selection.keeps(fid, frame):
                kept[ent.get("img_name")] = None
    arrow_ok = all(pc.all(pc.match_substring_regex(a, _NAME_PATTERN)).as_py() is not False
                   and pc.all(pc.equal(pc.utf8_slice_codeunits(a, 19, 51), fid)).as_py() is not False
                   for a in arrow_names)
    if by_python or not arrow_ok:
        for name in kept:   # names from Python's reader, or a bad one: find it and say which
            _, name_flight = parse_image_name(name, file=path, record=f"samples[{fid}]")
            if name_flight != fid:
                raise AOTFormatError(f"image {name!r} belongs to flight {name_flight}", file=path,
                                     record=f"samples[{fid}]")
    return list(kept)
