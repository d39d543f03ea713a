"""COCO detection JSON of one curated split (docs/EXPORTS.md).

``images``: every curated frame of the split (empty frames too), ids and ``file_name`` from
``pipeline.export.split_tables``; ``annotations``: one per curated object with COCO's ``bbox`` ``[x, y, w, h]``
(frame pixels, left/top), ``area = w * h``, ``iscrowd 0``, plus the curation fields (``range_m`` null when unknown
or removed by a rule, ``range_m_raw``, ``placeholder_box``, ``planned``, ``is_above_horizon``, ``object_id``,
``fixes``). Written with sorted keys and no whitespace: same tables -> same bytes.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from pipeline.core.atomic import write_text_atomic
from pipeline.export.images import clear, place_image
from pipeline.export.split_tables import (
    CATEGORY_IDS,
    SplitTables,
    categories,
    image_file_name,
)

FORMAT_VERSION = 1


def coco_dataset(tables: SplitTables, quarantined: dict[str, str] | None = None) -> dict[str, Any]:
    """The COCO dict of one split; ``quarantined`` (key -> reason, from the shard manifest) adds the
    ``quarantined`` field (reason or null) to every image."""
    images, annotations = [], []
    for frame in tables.frames:
        image = {"id": frame["image_id"], "file_name": image_file_name(frame), "width": int(frame["width"]),
                 "height": int(frame["height"]), "key": frame["key"], "part": frame["part"],
                 "flight_id": frame["flight_id"], "frame": int(frame["frame"]), "time_ns": int(frame["time_ns"])}
        if quarantined is not None:
            image["quarantined"] = quarantined.get(frame["key"])
        images.append(image)
        for o in tables.objects.get(frame["key"], []):
            annotations.append({
                "id": len(annotations) + 1, "image_id": frame["image_id"], "category_id": CATEGORY_IDS[o["class"]],
                "bbox": [o["x"], o["y"], o["w"], o["h"]], "area": o["w"] * o["h"], "iscrowd": 0,
                "object_id": o["object_id"], "range_m": o["range_m"], "range_m_raw": o["range_m_raw"],
                "placeholder_box": bool(o["placeholder_box"]), "planned": bool(o["planned"]),
                "is_above_horizon": int(o["is_above_horizon"]),
                "fixes": tables.fixes.get((frame["key"], o["object_id"]), []),
            })
    return {
        "info": {"description": f"AOT curated split {tables.split!r} (aotdepth export)", "split": tables.split,
                 "format_version": FORMAT_VERSION},
        "licenses": [],
        "categories": categories(),
        "images": images,
        "annotations": annotations,
    }


def dumps(data: Any) -> str:
    return json.dumps(data, sort_keys=True, separators=(",", ":"), allow_nan=False) + "\n"


def write_coco(out: Path, tables: SplitTables, *, raw: Path, images: str = "none",
               quarantined: dict[str, str] | None = None) -> dict[str, Any]:
    """``out/<split>.json`` and, with images link/copy, ``out/images/<split>/<file_name>``. Returns counts."""
    data = coco_dataset(tables, quarantined)
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{tables.split}.json"
    write_text_atomic(path, dumps(data))
    image_root = out / "images" / tables.split
    clear(image_root)
    placed = skipped = 0
    for im in data["images"]:
        if im.get("quarantined") == "missing":
            skipped += images != "none"   # the shard stage found no image: nothing to link
            continue
        placed += place_image(raw / im["file_name"], image_root / im["file_name"], images)
    return {"format": "coco", "split": tables.split, "file": str(path), "images": len(data["images"]),
            "annotations": len(data["annotations"]), "images_placed": placed, "images_missing": skipped}
