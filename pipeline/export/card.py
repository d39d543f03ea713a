"""Hugging Face dataset card of the curated shards: ``data/shards/README.md``.

Its YAML header makes ``datasets.load_dataset("data/shards")`` give the splits ``train``, ``val`` and ``test``
from the WebDataset tars (``configs`` -> ``data_files`` ``<split>/*.tar``): the tars always hold the images, so
each row has ``png`` (a PIL image), ``json`` (the sample labels, objects nested) and ``__key__``. The Parquet
shards carry images only with ``shard.embed_images`` and are described by ``croissant.json`` instead. The features
are declared in ``dataset_info`` so that ``datasets`` never has to guess them from the first samples (a first
shard whose objects have no range would be inferred as null). The body gives the counts of the split manifests
and the curation rules with their params. Deterministic: no clock time, no absolute path.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pyarrow as pa
import yaml

from pipeline.core.atomic import write_text_atomic
from pipeline.core import markdown
from pipeline.curation.rules import RULES
from pipeline.export.croissant import (AOT_BIBTEX, AOT_LICENSE, AOT_LICENSE_SPDX, AOT_URL, CROISSANT_NAME,
                                       PAPER_BIBTEX, PROVENANCE_SECTIONS, provenance_params)
from pipeline.shards.manifest import read_manifest
from pipeline.shards.parquet import OBJECT_TYPE, SCHEMA
from pipeline.shards.records import SPLITS

CARD_NAME = "README.md"
HF_LICENSE = AOT_LICENSE_SPDX.lower()  # the Hub's licence identifiers are the lower-case SPDX ids
TAGS = ["aot", "airborne-object-tracking", "uav", "detect-and-avoid", "object-detection", "depth-estimation",
        "webdataset", "croissant"]


def _dtype(arrow_type: pa.DataType) -> str:
    """The ``datasets`` dtype of a sample-JSON value (JSON integers read as int64)."""
    if pa.types.is_string(arrow_type):
        return "string"
    if pa.types.is_integer(arrow_type):
        return "int64"
    if pa.types.is_floating(arrow_type):
        return "float64"
    if pa.types.is_boolean(arrow_type):
        return "bool"
    raise ValueError(f"no datasets dtype for Arrow type {arrow_type}")


def _features() -> list[dict[str, Any]]:
    objects = [{"name": f.name, "dtype": _dtype(f.type)} for f in OBJECT_TYPE]
    label = [{"name": f.name, "dtype": _dtype(f.type)} for f in SCHEMA if f.name != "objects"]
    label.append({"name": "objects", "list": objects})
    return [
        {"name": "json", "struct": label},
        {"name": "png", "dtype": "image"},
        {"name": "__key__", "dtype": "string"},
        {"name": "__url__", "dtype": "string"},
    ]


def card_header(manifests: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    total = sum(manifests[s]["samples"] for s in SPLITS)
    size = "n<1K" if total < 1_000 else "1K<n<10K" if total < 10_000 else "10K<n<100K" if total < 100_000 \
        else "100K<n<1M" if total < 1_000_000 else "1M<n<10M"
    return {
        "license": HF_LICENSE,
        "pretty_name": "AOT curated shards for long-range object-level depth estimation",
        "tags": TAGS,
        "task_categories": ["object-detection", "depth-estimation"],
        "size_categories": [size],
        "configs": [{
            "config_name": "default",
            "default": True,
            "data_files": [{"split": s, "path": f"{s}/{s}-*.tar"} for s in SPLITS],
        }],
        "dataset_info": {"features": _features()},
    }


def _split_table(manifests: Mapping[str, Mapping[str, Any]]) -> list[str]:
    rows = [[s, f"{m['samples']:,}", f"{m['objects']:,}", len(m["shards"]), m["quarantined_count"]]
            for s, m in ((s, manifests[s]) for s in SPLITS)]
    return markdown.table(["split", "frames", "objects", "shards", "quarantined frames"], rows, "lrrrr")


def _curation(params: Mapping[str, Any]) -> list[str]:
    lines = ["Label rules (`pipeline/curation/rules.py`; \"fixed\" changes a value, \"flagged\" only records it in "
             "the audit table):", ""]
    lines += [f"- `{r.name}` ({r.action}): {r.description}" for r in RULES]
    lines += ["", "The params.yaml sections that made these shards (also in `croissant.json` as `prov:wasGeneratedBy`):",
              ""]
    for name in PROVENANCE_SECTIONS:
        lines.append(f"- `{name}`: `{json.dumps(params[name], sort_keys=True, allow_nan=False)}`")
    return lines


def card_text(manifests: Mapping[str, Mapping[str, Any]], params: Mapping[str, Any]) -> str:
    header = yaml.safe_dump(card_header(manifests), sort_keys=False, allow_unicode=True, width=1000)
    body = [
        "# AOT curated shards (long-range object-level depth)",
        "",
        f"Frames of the [Amazon Airborne Object Tracking (AOT)]({AOT_URL}) dataset, curated by this project's DVC "
        "pipeline for the baselines of *Long Range Object-Level Monocular Depth Estimation for UAVs* (Silva, "
        "Jourdan, Gählert, 2023): the partial set, every 5th frame (2 Hz), ranges below the minimum removed "
        "(box and class kept), flights split into train/val/test with every camera of a flight in one split.",
        "",
        "## Load",
        "",
        "```python",
        "import datasets",
        'ds = datasets.load_dataset("data/shards")  # this folder: splits train, val, test',
        'row = ds["train"][0]',
        'row["png"]                   # PIL image, 8-bit grayscale',
        'row["json"]["objects"]       # [{object_id, class, x, y, w, h, range_m, planned, is_above_horizon}]',
        "```",
        "",
        f"`{CROISSANT_NAME}` describes the same shards in Croissant 1.1 (`mlcroissant.Dataset(jsonld=...)`, "
        "record sets `splits` and `frames`, Parquet shards). Each `<split>/` folder holds WebDataset tars "
        "(`<key>.json` then `<key>.png` per frame), their Parquet twins (one row per frame, objects nested) and "
        "`manifest.json` (counts, sha256, quarantined frames).",
        "",
        "## Splits",
        "",
        *_split_table(manifests),
        "",
        "## Curation",
        "",
        *_curation(provenance_params(params)),
        "",
        "## Licence",
        "",
        f"AOT is published under [{AOT_LICENSE_SPDX}]({AOT_LICENSE}) (AWS Open Data registry); these shards are "
        "derived from it and carry the same licence.",
        "",
        "## Citation",
        "",
        "```bibtex",
        AOT_BIBTEX,
        "",
        PAPER_BIBTEX,
        "```",
    ]
    return f"---\n{header}---\n\n" + "\n".join(body) + "\n"


def write_card(shards_dir: str | Path, params: Mapping[str, Any]) -> Path:
    """Reads the three split manifests under ``shards_dir`` and writes ``shards_dir/README.md``."""
    shards_dir = Path(shards_dir)
    manifests = {s: read_manifest(shards_dir / s) for s in SPLITS}
    path = shards_dir / CARD_NAME
    write_text_atomic(path, card_text(manifests, params))
    return path
