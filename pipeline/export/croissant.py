"""Croissant 1.1 description of the curated shards: ``data/shards/croissant.json``.

A plain JSON-LD dict, written with sorted keys and no clock time or absolute path, so equal shards and params give
equal bytes. What it holds:

- ``distribution``: every Parquet and tar shard as a ``cr:FileObject`` (path relative to the shards folder, size,
  sha256 from the split manifests), and one ``cr:FileSet`` over the Parquet shards of all splits, which the record
  sets read.
- record set ``splits`` (``dataType: cr:Split``, data ``train``/``val``/``test`` mapped to ``cr:TrainingSplit``,
  ``cr:ValidationSplit``, ``cr:TestSplit``); ``frames`` (one record per Parquet row: key, part, flight_id, frame,
  time_ns, img_name, width, height, ``split`` from the file's folder, referencing ``splits/name``; ``image`` with
  ``shard.embed_images``) with the frame's objects as the repeated nested field ``frames/objects``
  (``isArray`` + ``subField``, one entry per labelled object). mlcroissant has no operation that turns a
  ``list<struct>`` cell into records of their own, so the objects are a nested field of their frame, not a record
  set: each entry belongs to the frame whose ``key`` it sits in.
- licence and citations: AOT's (CDLA-Permissive-1.0, the AWS Open Data registry entry) and the paper's.
- provenance (PROV-O, as Croissant 1.1 recommends): ``prov:wasDerivedFrom`` AOT, ``prov:wasGeneratedBy`` one
  ``prov:Activity`` per pipeline stage with its params.yaml section as JSON, and the label rules of
  :mod:`pipeline.curation.rules` with their action.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pyarrow as pa

from pipeline.core.atomic import write_bytes_atomic
from pipeline.curation.rules import RULES
from pipeline.shards.manifest import read_manifest
from pipeline.shards.parquet import IMAGE_FIELD, OBJECT_TYPE, SCHEMA
from pipeline.shards.records import SPLITS

CROISSANT_NAME = "croissant.json"
CONFORMS_TO = "http://mlcommons.org/croissant/1.1"
DATASET_NAME = "aot-depth-curated"
# The version of this metadata layout; the data's identity is the sha256 of every shard.
VERSION = "1.0.0"
# The params.yaml sections that shape the shards, in pipeline order (the datasheet shows the same ones).
PROVENANCE_SECTIONS = ("download", "ingest", "fix_labels", "subsample", "split", "shard")

AOT_URL = "https://registry.opendata.aws/airborne-object-tracking/"
AOT_LICENSE = "https://cdla.dev/permissive-1-0/"  # SPDX CDLA-Permissive-1.0, per the AWS Open Data registry entry
AOT_LICENSE_SPDX = "CDLA-Permissive-1.0"
AOT_CHALLENGE_URL = "https://www.aicrowd.com/challenges/airborne-object-tracking-challenge"
AOT_BIBTEX = (
    "@misc{aicrowd2021aot,\n"
    "  title = {Airborne Object Tracking Challenge},\n"
    "  author = {{Amazon Prime Air} and {AIcrowd}},\n"
    "  year = {2021},\n"
    f"  howpublished = {{\\url{{{AOT_CHALLENGE_URL}}}}},\n"
    f"  note = {{Data: \\url{{{AOT_URL}}}}}\n"
    "}"
)
PAPER_BIBTEX = (
    "@inproceedings{silva2023longrange,\n"
    "  title = {Long Range Object-Level Monocular Depth Estimation for {UAVs}},\n"
    "  author = {Silva, David and Jourdan, Nicolas and G{\\\"a}hlert, Nils},\n"
    "  booktitle = {Scandinavian Conference on Image Analysis (SCIA)},\n"
    "  year = {2023},\n"
    "  eprint = {2302.08943},\n"
    "  archivePrefix = {arXiv}\n"
    "}"
)

CONTEXT = {
    "@language": "en",
    "@vocab": "https://schema.org/",
    "arrayShape": "cr:arrayShape",
    "citeAs": "cr:citeAs",
    "column": "cr:column",
    "conformsTo": "dct:conformsTo",
    "containedIn": "cr:containedIn",
    "cr": "http://mlcommons.org/croissant/",
    "data": {"@id": "cr:data", "@type": "@json"},
    "dataType": {"@id": "cr:dataType", "@type": "@vocab"},
    "dct": "http://purl.org/dc/terms/",
    "equivalentProperty": "cr:equivalentProperty",
    "examples": {"@id": "cr:examples", "@type": "@json"},
    "extract": "cr:extract",
    "field": "cr:field",
    "fileObject": "cr:fileObject",
    "fileProperty": "cr:fileProperty",
    "fileSet": "cr:fileSet",
    "format": "cr:format",
    "includes": "cr:includes",
    "isArray": "cr:isArray",
    "isLiveDataset": "cr:isLiveDataset",
    "jsonPath": "cr:jsonPath",
    "key": "cr:key",
    "md5": "cr:md5",
    "parentField": "cr:parentField",
    "path": "cr:path",
    "prov": "http://www.w3.org/ns/prov#",
    "rai": "http://mlcommons.org/croissant/RAI/",
    "recordSet": "cr:recordSet",
    "references": "cr:references",
    "regex": "cr:regex",
    "repeated": "cr:repeated",
    "replace": "cr:replace",
    "samplingRate": "cr:samplingRate",
    "sc": "https://schema.org/",
    "separator": "cr:separator",
    "source": "cr:source",
    "subField": "cr:subField",
    "transform": "cr:transform",
}

FRAME_DESCRIPTIONS = {
    "key": "Sample key <part>_<flight_id>_<frame:06d>; the WebDataset key of the frame's tar members.",
    "part": "AOT part (part1, part2: camera 0; part3: camera 1).",
    "flight_id": "AOT flight id (32 hex characters); one flight id is in one split across parts.",
    "frame": "Frame number in the flight (10 Hz numbering; the shards keep every keep_every-th).",
    "time_ns": "Timestamp of the frame, Unix time in nanoseconds (the 19 digits of img_name).",
    "img_name": "AOT image file name <time_ns><flight_id>.png.",
    "width": "Image width in pixels.",
    "height": "Image height in pixels.",
    "image": "The frame's 8-bit grayscale PNG, bytes as downloaded.",
}
OBJECT_DESCRIPTIONS = {
    "object_id": "AOT object id, e.g. Airplane1 (the class plus an instance number).",
    "class": "Class: one of Airborne, Airplane, Bird, Drone, Flock, Helicopter.",
    "x": "Box left, pixels.",
    "y": "Box top, pixels.",
    "w": "Box width, pixels.",
    "h": "Box height, pixels.",
    "range_m": "Distance camera-object in metres after the label rules; null for unplanned objects and removed ranges.",
    "planned": "Whether the object is a planned (GPS-tracked) aircraft, the ones with a range.",
    "is_above_horizon": "1 above the horizon, -1 below, 0 unclear.",
}
SPLIT_URLS = {"train": "cr:TrainingSplit", "val": "cr:ValidationSplit", "test": "cr:TestSplit"}
PARQUET_FILES = "parquet-shards"


def _data_type(arrow_type: pa.DataType) -> str:
    if pa.types.is_string(arrow_type):
        return "sc:Text"
    if pa.types.is_integer(arrow_type):
        return "sc:Integer"
    if pa.types.is_floating(arrow_type):
        return "sc:Float"
    if pa.types.is_boolean(arrow_type):
        return "sc:Boolean"
    if pa.types.is_binary(arrow_type):
        return "sc:ImageObject"
    raise ValueError(f"no Croissant data type for Arrow type {arrow_type}")


def _column_field(record_set: str, name: str, arrow_type: pa.DataType, description: str) -> dict[str, Any]:
    return {
        "@type": "cr:Field", "@id": f"{record_set}/{name}", "name": name, "description": description,
        "dataType": _data_type(arrow_type),
        "source": {"fileSet": {"@id": PARQUET_FILES}, "extract": {"column": name}},
    }


def _objects_field() -> dict[str, Any]:
    """``frames/objects``: one entry per object of the frame's ``objects`` list, each subfield read from the
    list's structs by a JSONPath."""
    sub_fields = []
    for child in OBJECT_TYPE:
        sub_fields.append({
            "@type": "cr:Field", "@id": f"frames/objects/{child.name}", "name": child.name,
            "description": OBJECT_DESCRIPTIONS[child.name], "dataType": _data_type(child.type),
            "source": {"fileSet": {"@id": PARQUET_FILES}, "extract": {"column": "objects"},
                       "transform": {"jsonPath": child.name}},
        })
    return {
        "@type": "cr:Field", "@id": "frames/objects", "name": "objects",
        "description": "The labelled objects of the frame (empty list: no object), sorted by object_id; boxes "
                       "are left, top, width, height in pixels.",
        "dataType": "cr:Label", "isArray": True, "arrayShape": "-1", "subField": sub_fields,
    }


def _split_field() -> dict[str, Any]:
    return {
        "@type": "cr:Field", "@id": "frames/split", "name": "split",
        "description": "The split of the frame (the folder of its Parquet shard).", "dataType": "sc:Text",
        "references": {"field": {"@id": "splits/name"}},
        "source": {"fileSet": {"@id": PARQUET_FILES}, "extract": {"fileProperty": "fullpath"},
                   "transform": {"regex": rf"^(?:.*/)?({'|'.join(SPLITS)})(?:/[^/]+\.parquet)?$"}},
    }


def _splits_record_set() -> dict[str, Any]:
    return {
        "@type": "cr:RecordSet", "@id": "splits", "name": "splits", "dataType": "cr:Split",
        "description": "The splits: flights -> train/val/test, every part of one flight id in one split.",
        "key": {"@id": "splits/name"},
        "field": [
            {"@type": "cr:Field", "@id": "splits/name", "name": "name", "dataType": "sc:Text",
             "description": "Split name, the folder of its shards."},
            {"@type": "cr:Field", "@id": "splits/url", "name": "url", "dataType": "sc:URL",
             "description": "Croissant's split concept (cr:TrainingSplit, cr:ValidationSplit, cr:TestSplit)."},
        ],
        "data": [{"splits/name": s, "splits/url": SPLIT_URLS[s]} for s in SPLITS],
    }


def _frames_record_set(embed_images: bool) -> dict[str, Any]:
    fields = [_column_field("frames", f.name, f.type, FRAME_DESCRIPTIONS[f.name])
              for f in SCHEMA if f.name != "objects"]
    fields.append(_split_field())
    if embed_images:
        fields.append(_column_field("frames", IMAGE_FIELD.name, IMAGE_FIELD.type, FRAME_DESCRIPTIONS["image"]))
    fields.append(_objects_field())
    return {
        "@type": "cr:RecordSet", "@id": "frames", "name": "frames",
        "description": "One record per frame (a row of the Parquet shards), with its objects nested.",
        "key": {"@id": "frames/key"}, "field": fields,
    }


def _file_objects(manifests: Mapping[str, Mapping[str, Any]]) -> list[dict[str, Any]]:
    files = []
    for split in SPLITS:
        for shard in manifests[split]["shards"]:
            for kind, fmt in (("parquet", "application/x-parquet"), ("tar", "application/x-tar")):
                entry = shard[kind]
                path = f"{split}/{entry['name']}"
                what = ("Parquet shard: one row per frame, objects nested" if kind == "parquet" else
                        "WebDataset tar shard: <key>.json labels then <key>.png per frame")
                files.append({
                    "@type": "cr:FileObject", "@id": path, "name": path, "contentUrl": path,
                    "description": f"{what} ({split}, {shard['samples']} frames, {shard['objects']} objects).",
                    "encodingFormat": fmt, "contentSize": f"{entry['bytes']} B", "sha256": entry["sha256"],
                })
    return files


# Keys that say how a stage runs, not what it makes (params.yaml: "the bytes do not depend on it"): left out, so that
# croissant.json, like the shards it describes, is the same for any worker count or transfer setting.
RUN_ONLY_KEYS = frozenset({"workers", "attempts", "batch_mib", "endpoint_url", "profile"})


def _without_run_only(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {k: _without_run_only(v) for k, v in value.items() if k not in RUN_ONLY_KEYS}
    return value


def provenance_params(params: Mapping[str, Any]) -> dict[str, Any]:
    """The sections of :data:`PROVENANCE_SECTIONS` of the params.yaml mapping (a missing one is null), without the
    :data:`RUN_ONLY_KEYS`."""
    return {name: _without_run_only(params[name]) if name in params else None for name in PROVENANCE_SECTIONS}


def _provenance(params: Mapping[str, Any]) -> list[dict[str, Any]]:
    """One PROV activity per stage that shapes the shards, its params section as canonical JSON; the label rules
    are listed with fix_labels."""
    rules = "; ".join(f"{r.name} ({r.action}): {r.description}" for r in RULES)
    activities = []
    for name in PROVENANCE_SECTIONS:
        section = json.dumps(params[name], sort_keys=True, allow_nan=False)
        described = f"Label rules: {rules}. Params: {section}" if name == "fix_labels" else f"Params: {section}"
        activities.append({"@type": "prov:Activity", "@id": f"stage/{name}", "prov:label": f"stage {name}",
                           "description": described})
    return activities


def build_croissant(manifests: Mapping[str, Mapping[str, Any]], params: Mapping[str, Any]) -> dict[str, Any]:
    """The JSON-LD of the shards described by ``manifests`` (by split); ``params``: :func:`provenance_params`."""
    embed = {bool(manifests[s]["params"]["embed_images"]) for s in SPLITS}
    if len(embed) != 1:
        raise ValueError("the split manifests disagree on shard.embed_images")
    embed_images = embed.pop()
    samples = {s: manifests[s]["samples"] for s in SPLITS}
    objects = {s: manifests[s]["objects"] for s in SPLITS}
    description = (
        "Curated shards of the Amazon Airborne Object Tracking (AOT) dataset for long-range object-level depth "
        "estimation (Silva et al. 2023): the partial set's frames subsampled to 2 Hz, label rules applied "
        "(ranges below the minimum removed, box and class kept), flights split train/val/test. Frames: "
        + ", ".join(f"{s} {samples[s]}" for s in SPLITS) + "; objects: "
        + ", ".join(f"{s} {objects[s]}" for s in SPLITS) + ". Each split folder holds WebDataset tars (PNG + "
        "JSON labels) and Parquet twins (one row per frame"
        + (", PNG bytes in column image" if embed_images else ", labels only") + ")."
    )
    return {
        "@context": CONTEXT,
        "@type": "sc:Dataset",
        "conformsTo": CONFORMS_TO,
        "name": DATASET_NAME,
        "description": description,
        "version": VERSION,
        "url": AOT_URL,
        "license": AOT_LICENSE,
        "citeAs": AOT_BIBTEX + "\n" + PAPER_BIBTEX,
        "citation": [AOT_BIBTEX, PAPER_BIBTEX],
        "creator": {"@type": "sc:Organization", "name": "Amazon Prime Air", "url": AOT_URL},
        "keywords": ["object detection", "monocular depth estimation", "UAV", "detect and avoid", "AOT"],
        "isAccessibleForFree": True,
        "prov:wasDerivedFrom": {"@id": AOT_URL},
        "prov:wasGeneratedBy": _provenance(provenance_params(params)),
        "distribution": _file_objects(manifests) + [{
            "@type": "cr:FileSet", "@id": PARQUET_FILES, "name": PARQUET_FILES,
            "description": "The Parquet shards of every split (<split>/<split>-0000i-of-0000N.parquet).",
            "encodingFormat": "application/x-parquet",
            "includes": [f"{s}/{s}-*-of-*.parquet" for s in SPLITS],
        }],
        "recordSet": [_splits_record_set(), _frames_record_set(embed_images)],
    }


def croissant_bytes(metadata: Mapping[str, Any]) -> bytes:
    return (json.dumps(metadata, indent=2, sort_keys=True, ensure_ascii=False, allow_nan=False) + "\n").encode()


def write_croissant(shards_dir: str | Path, params: Mapping[str, Any]) -> Path:
    """Reads the three split manifests under ``shards_dir`` and writes ``shards_dir/croissant.json``."""
    shards_dir = Path(shards_dir)
    manifests = {s: read_manifest(shards_dir / s) for s in SPLITS}
    path = shards_dir / CROISSANT_NAME
    write_bytes_atomic(path, croissant_bytes(build_croissant(manifests, params)))
    return path
