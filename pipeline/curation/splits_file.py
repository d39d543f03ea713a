"""``data/curated/splits.csv``, the split stage's contract: ``part,flight_id,split``, one row per flight, sorted.

Its writer (the split stage) and its one reader (evaluation, exports) live here together, below every user."""

from __future__ import annotations

import csv
from pathlib import Path

from pipeline.core.atomic import open_atomic
from pipeline.core.errors import AOTFormatError


def read_split_flights(splits_csv: str | Path, split: str) -> set[tuple[str, str]]:
    """The (part, flight_id) pairs of one split from ``splits.csv``."""
    path = str(splits_csv)
    try:
        with open(splits_csv, newline="", encoding="utf-8") as fh:
            rows = list(csv.DictReader(fh))
    except FileNotFoundError:
        raise AOTFormatError("file not found", file=path) from None
    if rows and not {"part", "flight_id", "split"} <= set(rows[0]):
        raise AOTFormatError("needs columns part, flight_id, split", file=path, record="header")
    flights = {(r["part"], r["flight_id"]) for r in rows if r["split"] == split}
    if not flights:
        known = sorted({r["split"] for r in rows})
        raise AOTFormatError(f"no flight in split {split!r} (splits present: {', '.join(known) or 'none'})", file=path)
    return flights


def write_splits_csv(path: str | Path, assignment: dict[tuple[str, str], str]) -> None:
    """``part,flight_id,split`` sorted by flight, LF line ends: small, stable, diffable."""
    with open_atomic(path, "w", newline="") as fh:
        fh.write("part,flight_id,split\n")
        for (part, fid), split in sorted(assignment.items()):
            fh.write(f"{part},{fid},{split}\n")
