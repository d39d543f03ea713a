"""COCO-format detection results (the list of ``{image_id, category_id, bbox, score}`` every detector framework
writes) <-> the predictions table (``pipeline.predictions``), so any detector's results can be evaluated.

Image ids and category ids are those of ``aotdepth export --format coco`` (``pipeline.export.split_tables``): by
default computed from the curated tables of the split, or read from a COCO ground-truth file (``images[].key``,
``categories[].name``). Depth is an optional ``depth_m`` (or ``range_m``) per record, metres or null; bin models may
add ``depth_probs``. Other fields (``id``, ``area``, ``segmentation``, ...) are ignored.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pyarrow as pa

from pipeline.core.atomic import write_text_atomic
from pipeline.core.errors import AOTFormatError
from pipeline.export.split_tables import CATEGORY_IDS, CATEGORY_NAMES, image_id_map
from pipeline.predictions import to_table, validate

DEPTH_FIELDS = ("depth_m", "range_m")


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _integer(v: Any) -> int | None:
    """An id: an int, or a float with an integral value (some writers emit ``3.0``)."""
    if isinstance(v, bool):
        return None
    if isinstance(v, int):
        return v
    if isinstance(v, float) and v.is_integer():
        return int(v)
    return None


def results_to_predictions(results: Any, images: Mapping[int, str], *, file: str = "<results>",
                           categories: Mapping[int, str] | None = None) -> pa.Table:
    """COCO results (a list of dicts) -> the predictions table, validated.

    ``images``: image_id -> sample key; ``categories``: category_id -> class (default ``CATEGORY_NAMES``).
    Errors name ``file`` and the record's index."""
    categories = CATEGORY_NAMES if categories is None else categories
    if not isinstance(results, list):
        raise AOTFormatError("COCO results must be a JSON list of {image_id, category_id, bbox, score}", file=file)
    rows = []
    for i, r in enumerate(results):
        where = f"record {i}"
        if not isinstance(r, dict):
            raise AOTFormatError(f"not an object: {r!r}", file=file, record=where)
        missing = [k for k in ("image_id", "category_id", "bbox", "score") if k not in r]
        if missing:
            raise AOTFormatError(f"missing field(s) {', '.join(missing)}", file=file, record=where)
        image_id, category_id = _integer(r["image_id"]), _integer(r["category_id"])
        if image_id not in images:
            raise AOTFormatError(f"unknown image_id {r['image_id']!r} (the split has image ids 1..{len(images)}; "
                                 "ids as in aotdepth export --format coco)", file=file, record=where)
        if category_id not in categories:
            raise AOTFormatError(f"unknown category_id {r['category_id']!r} (known: "
                                 f"{', '.join(f'{k} {v}' for k, v in sorted(categories.items()))})",
                                 file=file, record=where)
        bbox = r["bbox"]
        if not (isinstance(bbox, list) and len(bbox) == 4 and all(_is_number(v) for v in bbox)):
            raise AOTFormatError(f"bbox must be [x, y, w, h] (4 finite numbers), got {bbox!r}", file=file,
                                 record=where)
        if bbox[2] <= 0 or bbox[3] <= 0:
            raise AOTFormatError(f"bbox width and height must be > 0, got {bbox!r}", file=file, record=where)
        if not (_is_number(r["score"]) and 0 <= r["score"] <= 1):
            raise AOTFormatError(f"score must be a number in [0, 1], got {r['score']!r}", file=file, record=where)
        given = [k for k in DEPTH_FIELDS if k in r]
        if len(given) > 1:
            raise AOTFormatError("both depth_m and range_m given: use one", file=file, record=where)
        depth = r[given[0]] if given else None
        if depth is not None and not _is_number(depth):
            raise AOTFormatError(f"{given[0]} must be a finite number or null, got {depth!r}", file=file,
                                 record=where)
        probs = r.get("depth_probs")
        if probs is not None and not (isinstance(probs, list) and all(_is_number(p) for p in probs)):
            raise AOTFormatError("depth_probs must be a list of numbers or null", file=file, record=where)
        rows.append({"key": images[image_id], "class": categories[category_id],
                     "x": float(bbox[0]), "y": float(bbox[1]), "w": float(bbox[2]), "h": float(bbox[3]),
                     "score": float(r["score"]), "depth_m": None if depth is None else float(depth),
                     "depth_probs": None if probs is None else [float(p) for p in probs]})
    table = to_table(rows)
    validate(table, file=file)   # the contract's own check, as for a Parquet file
    return table


def predictions_to_results(table: pa.Table, image_ids: Mapping[str, int]) -> list[dict[str, Any]]:
    """The predictions table -> COCO results, in table order; ``depth_m`` / ``depth_probs`` only where set."""
    results = []
    for i, row in enumerate(table.to_pylist()):
        if row["key"] not in image_ids:
            raise AOTFormatError(f"key {row['key']!r} is not a frame of the split", file="<predictions>",
                                 record=f"row {i}")
        r = {"image_id": image_ids[row["key"]], "category_id": CATEGORY_IDS[row["class"]],
             "bbox": [row["x"], row["y"], row["w"], row["h"]], "score": row["score"]}
        if row["depth_m"] is not None:
            r["depth_m"] = row["depth_m"]
        if row["depth_probs"] is not None:
            r["depth_probs"] = row["depth_probs"]
        results.append(r)
    return results


def write_results(path: str | Path, results: list[dict[str, Any]]) -> None:
    write_text_atomic(path, json.dumps(results, sort_keys=True, separators=(",", ":"), allow_nan=False) + "\n")


def _load_json(path: Path, what: str) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise AOTFormatError(f"file not found ({what})", file=str(path)) from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise AOTFormatError(f"not valid JSON ({exc})", file=str(path)) from None


def gt_mappings(coco_gt: Path, split: str) -> tuple[dict[int, str], dict[int, str]]:
    """(image_id -> key, category_id -> class) from an ``aotdepth export`` COCO file of ``split``."""
    gt = _load_json(coco_gt, "COCO ground truth")
    if not isinstance(gt, dict) or not isinstance(gt.get("images"), list):
        raise AOTFormatError("not a COCO ground-truth file (no 'images' list)", file=str(coco_gt))
    gt_split = (gt.get("info") or {}).get("split")
    if gt_split is not None and gt_split != split:
        raise AOTFormatError(f"ground truth of split {gt_split!r}, but split {split!r} is evaluated",
                             file=str(coco_gt))
    images = {}
    for i, im in enumerate(gt["images"]):
        if not isinstance(im, dict) or "key" not in im or _integer(im.get("id")) is None:
            raise AOTFormatError("image without 'id' and 'key' (the sample key aotdepth export writes)",
                                 file=str(coco_gt), record=f"images[{i}]")
        images[_integer(im["id"])] = im["key"]
    categories = {}
    for i, c in enumerate(gt.get("categories") or []):
        name = c.get("name") if isinstance(c, dict) else None
        if name not in CATEGORY_IDS or _integer(c.get("id")) is None:
            raise AOTFormatError(f"category {c!r} is not one of {', '.join(CATEGORY_IDS)} with an id",
                                 file=str(coco_gt), record=f"categories[{i}]")
        categories[_integer(c["id"])] = name
    return images, categories or dict(CATEGORY_NAMES)


def read_results(path: str | Path, *, curated: str | Path, split: str, coco_gt: str | Path | None = None
                 ) -> pa.Table:
    """A COCO results JSON file as the predictions table of ``split``: ids from ``coco_gt`` when given, else the
    deterministic ids of the split's curated frames."""
    path = Path(path)
    results = _load_json(path, "COCO results")
    if coco_gt is None:
        images, categories = image_id_map(curated, split), None
    else:
        images, categories = gt_mappings(Path(coco_gt), split)
    return results_to_predictions(results, images, file=str(path), categories=categories)
