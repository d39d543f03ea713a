"""``ImageSets/groundtruth.json``: the schema and a streaming writer.

Shape (AOT.md): ``{"metadata": {...}, "samples": {<flight_id>: {"metadata": {...}, "entities": [...]}}}``.
One entity per (frame, object); a frame without objects still has one entity, without ``id`` and ``bb``.
Unplanned objects carry ``"range_distance_m": NaN`` -- a bare token that Python's json reads and strict
parsers refuse -- or no range key at all. ``bb`` is ``[left, top, width, height]`` in pixels.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from typing import IO, Any

FILE_METADATA = {"description": "PrimeAir, camera 0 ", "last_modified": "", "version": "1.0"}
ENTITY_KEYS = ("time", "blob", "id", "bb", "labels", "flight_id", "img_name")


@dataclass(frozen=True)
class FlightMeta:
    """Per-flight metadata as the real file writes it."""

    flight_id: str
    number_of_frames: int
    width: int
    height: int
    fps: float = 10.0

    def to_json(self) -> dict[str, Any]:
        return {
            "data_path": f"train/{self.flight_id}/",
            "fps": self.fps,
            "number_of_frames": self.number_of_frames,
            "resolution": {"height": self.height, "width": self.width},
            # Milliseconds, frames x frame period: the real file writes 119900.0 for 1199 frames at 10 fps.
            "duration": round(1000.0 * self.number_of_frames / self.fps, 3),
        }


def entity(
    *,
    time_ns: int,
    frame: int,
    flight_id: str,
    img_name: str,
    object_id: str | None = None,
    bb: tuple[float, float, float, float] | None = None,
    range_m: float | None = None,
    range_key: bool = True,
    is_above_horizon: int = 0,
) -> dict[str, Any]:
    """One entity dict in the real key order. ``range_m=None`` writes ``NaN`` (or no key if not ``range_key``)."""
    blob: dict[str, Any] = {"frame": frame}
    if object_id is not None and range_key:
        blob["range_distance_m"] = math.nan if range_m is None else range_m
    out: dict[str, Any] = {"time": time_ns, "blob": blob}
    if object_id is not None:
        out["id"] = object_id
        out["bb"] = list(bb) if bb is not None else None
        out["labels"] = {"is_above_horizon": is_above_horizon}
    out["flight_id"] = flight_id
    out["img_name"] = img_name
    return out


def write_groundtruth(
    fh: IO[str], flights: Iterable[tuple[FlightMeta, Iterable[dict[str, Any]] | str]], metadata: dict | None = None
) -> None:
    """Streams a ground-truth file: one flight at a time, so a 434 MiB file never sits in memory.

    A flight's entities are dicts, or their list already encoded as ``json.dumps(entities)`` (the synthetic
    generator encodes in its worker processes); both give the same bytes. ``json.dumps`` writes float NaN as the
    bare token ``NaN``, exactly as the real file does.
    """
    fh.write('{"metadata": ')
    fh.write(json.dumps(metadata or FILE_METADATA))
    fh.write(', "samples": {')
    for i, (meta, entities) in enumerate(flights):
        if i:
            fh.write(", ")
        fh.write(json.dumps(meta.flight_id))
        fh.write(': {"metadata": ')
        fh.write(json.dumps(meta.to_json()))
        fh.write(', "entities": ')
        if isinstance(entities, str):
            fh.write(entities)
        else:
            fh.write("[")
            for j, ent in enumerate(entities):
                if j:
                    fh.write(", ")
                fh.write(json.dumps(ent))
            fh.write("]")
        fh.write("}")
    fh.write("}}\n")


def load_groundtruth(path: str) -> dict[str, Any]:
    """Reference reader (whole file through Python's json). Fine for small files and tests; ingest streams."""
    with open(path, encoding="utf-8") as fh:
        return json.load(fh)


def iter_entities(doc: dict[str, Any]) -> Iterator[dict[str, Any]]:
    """Every entity of a loaded document, flights in file order."""
    for sample in doc["samples"].values():
        yield from sample["entities"]
