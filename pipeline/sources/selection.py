"""What to fetch or verify of an AOT tree: the parts' ImageSets files, the flights (``flights: N``), the images
of the partial set, and the local path of a key (built only after the key passed the layout check).

Shared by the ``s3`` source (:mod:`pipeline.sources.download`) and the ``local`` one (:mod:`pipeline.sources.local`);
imports no S3 client library.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pipeline.aot.encounters import PartialSelection, read_encounters
from pipeline.aot.layout import (
    GROUNDTRUTH_CSV,
    GROUNDTRUTH_JSON,
    IMAGESETS_FILES,
    VALID_ENCOUNTERS_CSV,
    VALID_ENCOUNTERS_JSON,
    parse_image_key,
    parse_image_name,
    validate_flight_id,
    validate_part,
)
from pipeline.aot.stream import index_groundtruth, iter_batches
from pipeline.errors import AOTFormatError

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
    groundtruth_path: str | Path, encounters_path: str | Path, *, flights: int | None = None
) -> dict[str, list[str]]:
    """Flight id -> sorted image names of the frames the partial set keeps (the first ``flights`` flights).

    The frame -> image name mapping comes from the ground truth's entities (one per frame and object; empty
    frames have one too), read with the streaming reader :mod:`pipeline.aot.stream` (bounded memory: the real
    file is 434 MiB). Entities that are not JSON objects are left to ingest, which reports them.
    """
    selection = PartialSelection(read_encounters(str(encounters_path)))
    for flight_id in selection.flights:
        validate_flight_id(flight_id, file=str(encounters_path))
    wanted = set(select_flights(selection.flights, flights))
    names: dict[str, set[str]] = {f: set() for f in wanted}
    index = index_groundtruth(groundtruth_path)
    with open(groundtruth_path, "rb") as fh:
        for entry in index.flights:
            if entry.flight_id not in wanted:
                continue
            record = f"samples[{entry.flight_id}]"
            for batch in iter_batches(fh.fileno(), entry):
                for ent in batch.entities:
                    frame = ent.get("blob", {}).get("frame") if isinstance(ent, dict) else None
                    if not isinstance(frame, int) or not selection.keeps(entry.flight_id, frame):
                        continue
                    name = ent.get("img_name")
                    _, name_flight = parse_image_name(name, file=str(groundtruth_path), record=record)
                    if name_flight != entry.flight_id:
                        raise AOTFormatError(f"image {name!r} belongs to flight {name_flight}",
                                             file=str(groundtruth_path), record=record)
                    names[entry.flight_id].add(name)
    return {f: sorted(n) for f, n in sorted(names.items())}
