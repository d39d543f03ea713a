"""One split of the curated tables as the exports see it: frames sorted by sample key, their objects, and the
rules of the audit (``label_fixes.parquet``) that changed or flagged each object.

The image ids and category ids that every export and the COCO results reader share live here, so that a results
file written against an export maps back to the same frames:

- ``image_id`` = the 1-based rank of the frame's sample key (``<part>_<flight_id>_<frame:06d>``) among **all**
  curated frames of the split, sorted (quarantined frames included: the ids do not depend on the shards);
- ``category_id`` = index in ``pipeline.aot.CLASSES`` + 1 (Airborne 1, Airplane 2, Bird 3, Drone 4, Flock 5,
  Helicopter 6), the ids ``pipeline.metrics.coco`` scores with; YOLO's class index is the 0-based index.
"""

from __future__ import annotations

import math
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pyarrow.parquet as pq

from pipeline.aot.classes import CLASS_INDEX, CLASSES
from pipeline.aot.layout import sample_key
from pipeline.curation.schemas import CURATED_OBJECTS, FRAMES
from pipeline.core.errors import AOTFormatError
from pipeline.curation.splits_file import read_split_flights

SPLITS = ("train", "val", "test")
CATEGORY_IDS = {name: i + 1 for i, name in enumerate(CLASSES)}
CATEGORY_NAMES = {i: name for name, i in CATEGORY_IDS.items()}
YOLO_CLASS = CLASS_INDEX


def categories() -> list[dict[str, Any]]:
    """The COCO ``categories`` list (the same ids as ``pipeline.metrics.coco``)."""
    return [{"id": CATEGORY_IDS[name], "name": name, "supercategory": "airborne"} for name in CLASSES]


@dataclass(frozen=True)
class SplitTables:
    split: str
    frames: list[dict[str, Any]]                                  # sorted by key; each has "key" and "image_id"
    objects: dict[str, list[dict[str, Any]]] = field(default_factory=dict)   # key -> objects sorted by object_id
    fixes: dict[tuple[str, str], list[str]] = field(default_factory=dict)   # (key, object_id) -> sorted rules

    @property
    def image_ids(self) -> dict[str, int]:
        return {f["key"]: f["image_id"] for f in self.frames}


def _read(path: Path, columns: list[str]) -> list[dict[str, Any]]:
    if not path.exists():
        raise AOTFormatError("file not found", file=str(path))
    table = pq.read_table(path)
    missing = [c for c in columns if c not in table.column_names]
    if missing:
        raise AOTFormatError(f"missing column(s) {', '.join(missing)}", file=str(path))
    return table.select(columns).to_pylist()


def _number(v: Any) -> float | None:
    """Parquet nulls and NaN both mean 'no value' (JSON has no NaN)."""
    return None if v is None or (isinstance(v, float) and math.isnan(v)) else float(v)


def split_keys(curated: str | Path, split: str) -> list[str]:
    """The split's curated frame keys, sorted: ``image_id - 1`` indexes this list."""
    curated = Path(curated)
    flights = read_split_flights(curated / "splits.csv", split)
    rows = _read(curated / "frames.parquet", ["part", "flight_id", "frame"])
    keys = sorted(sample_key(r["part"], r["flight_id"], r["frame"]) for r in rows
                  if (r["part"], r["flight_id"]) in flights)
    if len(set(keys)) != len(keys):
        raise AOTFormatError("duplicate frame (part, flight_id, frame)", file=str(curated / "frames.parquet"))
    return keys


def image_id_map(curated: str | Path, split: str) -> dict[int, str]:
    """image_id -> sample key for one split."""
    return {i + 1: k for i, k in enumerate(split_keys(curated, split))}


def load_split_tables(curated: str | Path, split: str) -> SplitTables:
    """Frames, objects and audit rules of one split (``curated/{frames,objects,label_fixes}.parquet``,
    ``splits.csv``)."""
    curated = Path(curated)
    flights = read_split_flights(curated / "splits.csv", split)
    frames_path, objects_path = curated / "frames.parquet", curated / "objects.parquet"
    frames = [r for r in _read(frames_path, FRAMES.names) if (r["part"], r["flight_id"]) in flights]
    for r in frames:
        r["key"] = sample_key(r["part"], r["flight_id"], r["frame"])
    frames.sort(key=lambda r: r["key"])
    for i, r in enumerate(frames):
        if i and frames[i - 1]["key"] == r["key"]:
            raise AOTFormatError(f"duplicate frame {r['key']}", file=str(frames_path))
        r["image_id"] = i + 1
    known = {r["key"] for r in frames}

    objects: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for j, o in enumerate(_read(objects_path, CURATED_OBJECTS.names)):
        if (o["part"], o["flight_id"]) not in flights:
            continue
        key = sample_key(o["part"], o["flight_id"], o["frame"])
        if key not in known:
            raise AOTFormatError(f"object {o['object_id']} in frame {key} that frames.parquet does not list",
                                 file=str(objects_path), record=f"row {j}")
        if o["class"] not in CATEGORY_IDS:
            raise AOTFormatError(f"unknown class {o['class']!r} (known: {', '.join(CLASSES)})",
                                 file=str(objects_path), record=f"row {j}")
        for c in ("x", "y", "w", "h", "range_m", "range_m_raw"):
            o[c] = _number(o[c])
        if None in (o["x"], o["y"], o["w"], o["h"]):
            raise AOTFormatError(f"object {o['object_id']} in frame {key} has no box", file=str(objects_path),
                                 record=f"row {j}")
        objects[key].append(o)
    for rows in objects.values():
        rows.sort(key=lambda o: o["object_id"])

    # The audit is written at 10 Hz; the curated frames are a subsample, so only some of its rows apply here.
    fixes: dict[tuple[str, str], set[str]] = defaultdict(set)
    fixes_path = curated / "label_fixes.parquet"
    for f in _read(fixes_path, ["part", "flight_id", "frame", "object_id", "rule"]):
        key = sample_key(f["part"], f["flight_id"], f["frame"])
        if key in known:
            fixes[(key, f["object_id"])].add(f["rule"])
    return SplitTables(split, frames, dict(objects), {k: sorted(v) for k, v in sorted(fixes.items())})


def image_file_name(frame: dict[str, Any]) -> str:
    """The frame's path inside an AOT tree (``data/raw``): ``<part>/Images/<flight_id>/<img_name>``."""
    return f"{frame['part']}/Images/{frame['flight_id']}/{frame['img_name']}"


def quarantined_frames(shards: str | Path | None, split: str) -> dict[str, str] | None:
    """key -> reason of the frames the shard stage quarantined (``<shards>/<split>/manifest.json``); None when
    ``shards`` is None (no manifest read: the exports then carry no quarantine flag)."""
    if shards is None:
        return None
    from pipeline.shards.manifest import read_manifest

    path = Path(shards) / split / "manifest.json"
    if not path.exists():
        raise AOTFormatError("file not found (the shard stage's manifest; export without it: --shards none)",
                             file=str(path))
    return {q["key"]: q["reason"] for q in read_manifest(path.parent).get("quarantined") or []}

