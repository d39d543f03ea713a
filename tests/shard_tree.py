"""A small hand-built raw tree + curated tables following docs/CONTRACTS.md, for the shard and figure tests."""

from __future__ import annotations

import hashlib
from pathlib import Path

import cv2
import numpy as np
import polars as pl

from pipeline.aot.layout import image_key, image_name
from pipeline.sources.manifest import write_manifest

W, H = 40, 32
FLIGHT_A = "a" * 31 + "1"
FLIGHT_B = "b" * 31 + "2"
FLIGHT_C = "c" * 31 + "3"
FLIGHT_D = "d" * 31 + "4"
# (part, flight_id, split); FLIGHT_A is in two parts (two cameras recording one flight), in one split.
FLIGHTS = [
    ("part1", FLIGHT_A, "train"),
    ("part1", FLIGHT_B, "val"),
    ("part1", FLIGHT_C, "test"),
    ("part2", FLIGHT_A, "train"),
    ("part2", FLIGHT_D, "train"),
]
FRAMES_PER_FLIGHT = 5
CLASS_CYCLE = ["Helicopter1", "Airplane1", "Bird2", "Drone1", "Flock1", "Airborne3"]


def _png(rng: np.random.Generator) -> bytes:
    ok, buf = cv2.imencode(".png", rng.integers(0, 256, size=(H, W), dtype=np.uint8))
    assert ok
    return buf.tobytes()


def make_tree(root: Path, *, seed: int = 0) -> dict[str, Path]:
    """Writes ``root/raw`` (images + manifest.parquet) and ``root/curated`` (frames, objects, splits, fixes)."""
    rng = np.random.default_rng(seed)
    raw, curated = root / "raw", root / "curated"
    curated.mkdir(parents=True)
    frames, objects, manifest, fixes = [], [], [], []
    n = 0
    for fi, (part, flight, _) in enumerate(FLIGHTS):
        for j in range(FRAMES_PER_FLIGHT):
            frame = 5 * j + 3  # 2 Hz frames of a 10 Hz flight that starts at frame 3
            time_ns = 1_566_556_046_000_000_000 + fi * 10**12 + frame * 10**8
            name = image_name(time_ns, flight)
            key = image_key(part, flight, time_ns)
            path = raw / key
            path.parent.mkdir(parents=True, exist_ok=True)
            data = _png(rng)
            path.write_bytes(data)
            manifest.append({"key": key, "size": len(data), "etag": None, "md5": hashlib.md5(data).hexdigest(),
                             "path": key, "verified": True})
            k = (fi + j) % 4  # 0..3 objects, so some frames are empty
            for o in range(k):
                object_id = CLASS_CYCLE[(n + o) % len(CLASS_CYCLE)]
                planned = object_id in ("Helicopter1", "Airplane1")
                rng_m = float(30 + 97 * ((n + o) % 8)) if planned else None  # 30 .. 709 m: all bins + overflow
                objects.append({
                    "part": part, "flight_id": flight, "frame": frame, "time_ns": time_ns, "object_id": object_id,
                    "class": object_id.rstrip("0123456789"), "x": 1.5 + o, "y": 2.25, "w": 6.0 + (o % 2) * 0.5, "h": 6.0,
                    "range_m": rng_m, "planned": planned, "is_above_horizon": (-1, 0, 1)[o % 3],
                    "range_m_raw": rng_m, "placeholder_box": o % 2 == 0,  # the 6 x 6 boxes
                })
                if planned and (n + o) % 5 == 0:
                    fixes.append({"part": part, "flight_id": flight, "frame": frame, "object_id": object_id,
                                  "class": object_id.rstrip("0123456789"), "rule": "range_below_10m",
                                  "action": "fixed", "field": "range_m", "before": "7.0", "after": "null"})
            n += 1
            frames.append({"part": part, "flight_id": flight, "frame": frame, "time_ns": time_ns,
                           "img_name": name, "width": W, "height": H, "n_objects": k})
    fixes.append({"part": "part1", "flight_id": FLIGHT_B, "frame": 3, "object_id": "Bird2", "class": "Bird",
                  "rule": "tiny_box", "action": "flagged", "field": "w", "before": "6.0", "after": "6.0"})
    frame_schema = {"part": pl.String, "flight_id": pl.String, "frame": pl.Int64, "time_ns": pl.Int64,
                    "img_name": pl.String, "width": pl.Int32, "height": pl.Int32, "n_objects": pl.Int32}
    pl.DataFrame(frames, schema=frame_schema).sort("part", "flight_id", "frame").write_parquet(
        curated / "frames.parquet")
    obj_schema = {"part": pl.String, "flight_id": pl.String, "frame": pl.Int64, "time_ns": pl.Int64,
                  "object_id": pl.String, "class": pl.String, "x": pl.Float64, "y": pl.Float64, "w": pl.Float64,
                  "h": pl.Float64, "range_m": pl.Float64, "planned": pl.Boolean, "is_above_horizon": pl.Int8,
                  "range_m_raw": pl.Float64, "placeholder_box": pl.Boolean}
    pl.DataFrame(objects, schema=obj_schema).sort("part", "flight_id", "frame", "object_id").write_parquet(
        curated / "objects.parquet")
    pl.DataFrame([{"part": p, "flight_id": f, "split": s} for p, f, s in FLIGHTS]).sort(
        "part", "flight_id").write_csv(curated / "splits.csv")
    pl.DataFrame(fixes, schema={c: pl.String for c in ("part", "flight_id")} | {"frame": pl.Int64} | {
        c: pl.String for c in ("object_id", "class", "rule", "action", "field", "before", "after")}).write_parquet(
        curated / "label_fixes.parquet")
    write_manifest(raw / "manifest.parquet", manifest)
    return {"raw": raw, "curated": curated}


def image_path(raw: Path, part: str, flight_id: str, frame_index: int) -> Path:
    """Path of the ``frame_index``-th image (in frame order) of a flight."""
    frames = pl.read_parquet(raw.parent / "curated" / "frames.parquet").filter(
        (pl.col("part") == part) & (pl.col("flight_id") == flight_id)).sort("frame")
    return raw / part / "Images" / flight_id / frames["img_name"][frame_index]
