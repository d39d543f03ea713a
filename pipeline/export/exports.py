"""Run the COCO / YOLO exports of the curated splits (``aotdepth export`` and the ``export`` stage share this).

Layout under the output folder: ``coco/<split>.json`` (+ ``coco/images/<split>/<file_name>``) and ``yolo/``
(``data.yaml``, ``labels/``, ``ranges/``, ``images/``); docs/EXPORTS.md.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pipeline.core.errors import AOTFormatError
from pipeline.export.coco import write_coco
from pipeline.export.images import IMAGE_MODES, check_mode
from pipeline.export.split_tables import SPLITS, load_split_tables, quarantined_frames
from pipeline.export.yolo import write_yolo
from pipeline.core.params import ParamsError, config_from_section

WRITERS = {"coco": write_coco, "yolo": write_yolo}
FORMATS = tuple(WRITERS)


@dataclass(frozen=True)
class ExportConfig:
    """params.yaml ``export``."""

    formats: tuple[str, ...] = FORMATS
    splits: tuple[str, ...] = SPLITS
    images: str = "none"            # none | link | copy
    quarantine_flags: bool = True   # read the shard manifests: COCO images carry 'quarantined'


def _names(value: Any, known: tuple[str, ...], where: str, file: str) -> tuple[str, ...]:
    if not isinstance(value, list) or not value or not all(v in known for v in value) or len(set(value)) < len(value):
        raise ParamsError(f"{file}: {where}: expected a non-empty list of distinct names from {list(known)}, "
                          f"got {value!r}")
    return tuple(value)


def export_config(section: Mapping[str, Any] | None, *, file: str = "params.yaml") -> ExportConfig:
    cfg = config_from_section(ExportConfig, section, "export", file=file, nested={
        "formats": lambda v: FORMATS if v is None else _names(v, FORMATS, "export.formats", file),
        "splits": lambda v: SPLITS if v is None else _names(v, SPLITS, "export.splits", file),
    })
    if cfg.images not in IMAGE_MODES:
        raise ParamsError(f"{file}: export.images: expected one of {list(IMAGE_MODES)}, got {cfg.images!r}")
    return cfg


def run_exports(out: Path, *, formats: Iterable[str], splits: Iterable[str], curated: Path, raw: Path,
                images: str = "none", shards: Path | None = None) -> list[dict[str, Any]]:
    """Every (format, split) export; one summary dict each. ``shards`` None: no quarantine flags."""
    check_mode(images)
    formats, summaries = list(formats), []
    unknown = [f for f in formats if f not in WRITERS]
    if unknown:
        raise AOTFormatError(f"unknown export format(s) {unknown} (known: {', '.join(FORMATS)})")
    for split in splits:
        tables = load_split_tables(curated, split)
        quarantined = quarantined_frames(shards, split)
        for fmt in formats:
            summaries.append(WRITERS[fmt](out / fmt, tables, raw=raw, images=images, quarantined=quarantined))
    return summaries


def summary_line(s: Mapping[str, Any]) -> str:
    placed = f", {s['images_placed']} images placed" if s["images_placed"] else ""
    missing = f", {s['images_missing']} quarantined as missing (no image)" if s.get("images_missing") else ""
    return (f"{s['format']} {s['split']}: {s['images']} images, {s['annotations']} objects{placed}{missing} "
            f"-> {s['file']}")
