"""The ground truth of one split as flat numpy arrays, keyed like the predictions (``sample_key``).

Every kept frame of the split is an image of the evaluation, empty frames included: a detection on an empty
frame is a false positive, and COCO needs the frame as an image for that.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from pipeline.aot.classes import CLASS_INDEX
from pipeline.aot.layout import sample_key
from pipeline.core.errors import AOTFormatError
from pipeline.curation.splits_file import read_split_flights

FRAME_COLUMNS = ("part", "flight_id", "frame", "width", "height")
OBJECT_COLUMNS = ("part", "flight_id", "frame", "class", "x", "y", "w", "h", "range_m")


@dataclass(frozen=True)
class GroundTruth:
    """Frames (``keys``, sorted) and their objects; ``obj_frame`` indexes ``keys``; unknown range is NaN."""

    split: str
    keys: tuple[str, ...]
    width: np.ndarray       # (F,) int64
    height: np.ndarray      # (F,) int64
    obj_frame: np.ndarray   # (M,) int64
    boxes: np.ndarray       # (M, 4) float64, left, top, width, height
    labels: np.ndarray      # (M,) int64, index into pipeline.aot.CLASSES
    range_m: np.ndarray     # (M,) float64, NaN when unknown

    @property
    def key_index(self) -> dict[str, int]:
        return {k: i for i, k in enumerate(self.keys)}


def _read_columns(path: Path, columns: tuple[str, ...]) -> dict[str, np.ndarray]:
    if not path.exists():
        raise AOTFormatError("file not found", file=str(path))
    table = pq.read_table(path)
    missing = [c for c in columns if c not in table.column_names]
    if missing:
        raise AOTFormatError(f"missing column(s) {', '.join(missing)}", file=str(path))
    return {c: table.column(c).to_numpy(zero_copy_only=False) for c in columns}


def _in_split(cols: dict[str, np.ndarray], flights: set[tuple[str, str]]) -> np.ndarray:
    return np.fromiter(((p, f) in flights for p, f in zip(cols["part"], cols["flight_id"])), bool, len(cols["part"]))


def load_groundtruth(curated_dir: str | Path, split: str, exclude: set[str] | frozenset[str] = frozenset()
                     ) -> GroundTruth:
    """Reads ``frames.parquet``, ``objects.parquet`` and ``splits.csv`` of ``curated_dir`` for one split.

    ``exclude``: sample keys left out with their objects (the frames the shard stage quarantined, which were never
    predicted: their objects must not count as misses)."""
    curated = Path(curated_dir)
    flights = read_split_flights(curated / "splits.csv", split)
    frames = _read_columns(curated / "frames.parquet", FRAME_COLUMNS)
    objects = _read_columns(curated / "objects.parquet", OBJECT_COLUMNS)

    keep = _in_split(frames, flights)
    if exclude:
        keep &= np.fromiter((sample_key(p, f, n) not in exclude for p, f, n in
                             zip(frames["part"], frames["flight_id"], frames["frame"])), bool, len(keep))
    keys = [sample_key(p, f, n)
            for p, f, n in zip(frames["part"][keep], frames["flight_id"][keep], frames["frame"][keep])]
    order = np.argsort(np.array(keys, dtype=object), kind="stable") if keys else np.zeros(0, np.int64)
    keys = [keys[i] for i in order]
    if len(set(keys)) != len(keys):
        raise AOTFormatError("duplicate frame (part, flight_id, frame)", file=str(curated / "frames.parquet"))
    index = {k: i for i, k in enumerate(keys)}

    okeep = _in_split(objects, flights)
    if exclude:
        okeep &= np.fromiter((sample_key(p, f, n) not in exclude for p, f, n in
                              zip(objects["part"], objects["flight_id"], objects["frame"])), bool, len(okeep))
    obj_frame = np.empty(int(okeep.sum()), np.int64)
    for j, (p, f, n) in enumerate(zip(objects["part"][okeep], objects["flight_id"][okeep], objects["frame"][okeep])):
        i = index.get(sample_key(p, f, n))
        if i is None:
            raise AOTFormatError(f"object in frame {sample_key(p, f, n)} that frames.parquet does not list",
                                 file=str(curated / "objects.parquet"))
        obj_frame[j] = i
    labels = np.empty(len(obj_frame), np.int64)
    for j, name in enumerate(objects["class"][okeep]):
        if name not in CLASS_INDEX:
            raise AOTFormatError(f"unknown class {name!r}", file=str(curated / "objects.parquet"), record=f"row {j}")
        labels[j] = CLASS_INDEX[name]
    boxes = np.stack([np.asarray(objects[c][okeep], np.float64) for c in ("x", "y", "w", "h")], axis=1).reshape(-1, 4)
    range_m = np.asarray(objects["range_m"][okeep], np.float64)  # pyarrow turns nulls into NaN
    return GroundTruth(
        split=split,
        keys=tuple(keys),
        width=np.asarray(frames["width"][keep], np.int64)[order],
        height=np.asarray(frames["height"][keep], np.int64)[order],
        obj_frame=obj_frame,
        boxes=boxes,
        labels=labels,
        range_m=range_m,
    )
