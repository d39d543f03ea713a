"""The YOLO (Ultralytics / Darknet) layout of the curated splits (docs/EXPORTS.md).

``data.yaml`` (``path``, ``train``/``val``/``test`` image folders, ``names`` = ``pipeline.aot.CLASSES`` by 0-based
index), ``labels/<split>/<key>.txt`` with one ``class cx cy w h`` line per object (normalised by the frame's width
and height, objects sorted by object_id; an empty file for an empty frame), ``ranges/<split>.csv`` with each label
line's object and range (YOLO has no field for it), and with images link/copy ``images/<split>/<key>.png``
(Ultralytics finds a label by swapping ``images`` for ``labels`` in the image path).
"""

from __future__ import annotations

import csv
import io
from pathlib import Path
from typing import Any

from pipeline.core.atomic import write_text_atomic
from pipeline.aot.classes import CLASSES
from pipeline.core.errors import AOTFormatError
from pipeline.export.images import clear, place_image
from pipeline.export.split_tables import SPLITS, YOLO_CLASS, SplitTables, image_file_name

# 8 decimals of a fraction of the frame: x = (cx - w / 2) * width comes back within 1e-8 of the image size
DIGITS = 8
RANGES_HEADER = ("key", "line", "object_id", "range_m", "range_m_raw", "placeholder_box", "fixes")


def data_yaml() -> str:
    """The dataset YAML: the same for any subset of splits exported, so re-exporting one split never changes it.
    ``path: .`` is this file's folder for Ultralytics only when run from there: give an absolute path to train
    from elsewhere (the export writes none)."""
    lines = ["# aotdepth export --format yolo (docs/EXPORTS.md); ranges per label line in ranges/<split>.csv",
             "path: .", *(f"{s}: images/{s}" for s in SPLITS), "names:"]
    lines += [f"  {i}: {name}" for i, name in enumerate(CLASSES)]
    return "\n".join(lines) + "\n"


def label_line(cls: str, x: float, y: float, w: float, h: float, width: int, height: int) -> str:
    cx, cy = (x + w / 2) / width, (y + h / 2) / height
    return f"{YOLO_CLASS[cls]} " + " ".join(f"{v:.{DIGITS}f}" for v in (cx, cy, w / width, h / height))


def parse_label_line(line: str, width: int, height: int, *, file: str = "<label>", record: str | None = None
                     ) -> tuple[str, float, float, float, float]:
    """``class cx cy w h`` -> (class name, x, y, w, h) in frame pixels (left/top): the inverse of ``label_line``."""
    parts = line.split()
    try:
        c, cx, cy, w, h = int(parts[0]), *map(float, parts[1:])
        name = CLASSES[c]
    except (ValueError, IndexError, TypeError):
        raise AOTFormatError(f"not 'class cx cy w h' with a class in 0..{len(CLASSES) - 1}: {line!r}",
                             file=file, record=record) from None
    return name, (cx - w / 2) * width, (cy - h / 2) * height, w * width, h * height


def _fmt(v: float | None) -> str:
    return "" if v is None else repr(v)


def write_yolo(out: Path, tables: SplitTables, *, raw: Path, images: str = "none",
               quarantined: dict[str, str] | None = None) -> dict[str, Any]:
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / "data.yaml", data_yaml())
    labels_dir, images_dir = out / "labels" / tables.split, out / "images" / tables.split
    clear(labels_dir)
    clear(images_dir)
    labels_dir.mkdir(parents=True)
    ranges = io.StringIO()
    writer = csv.writer(ranges, lineterminator="\n")
    writer.writerow(RANGES_HEADER)
    n_lines = placed = skipped = 0
    for frame in tables.frames:
        objects = tables.objects.get(frame["key"], [])
        lines = [label_line(o["class"], o["x"], o["y"], o["w"], o["h"], frame["width"], frame["height"])
                 for o in objects]
        write_text_atomic(labels_dir / f"{frame['key']}.txt", "".join(f"{line}\n" for line in lines))
        for i, o in enumerate(objects):
            writer.writerow((frame["key"], i + 1, o["object_id"], _fmt(o["range_m"]), _fmt(o["range_m_raw"]),
                             str(bool(o["placeholder_box"])).lower(),
                             ";".join(tables.fixes.get((frame["key"], o["object_id"]), []))))
        n_lines += len(lines)
        if quarantined and quarantined.get(frame["key"]) == "missing":
            skipped += images != "none"   # the shard stage found no image: nothing to link
            continue
        placed += place_image(raw / image_file_name(frame), images_dir / f"{frame['key']}.png", images)
    ranges_path = out / "ranges" / f"{tables.split}.csv"
    ranges_path.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(ranges_path, ranges.getvalue())
    return {"format": "yolo", "split": tables.split, "file": str(out / "data.yaml"), "images": len(tables.frames),
            "annotations": n_lines, "images_placed": placed, "images_missing": skipped}
