"""``manifest.json`` of one split: every shard with its counts, size and sha256, and the quarantined frames.

Downstream DVC stages depend on the manifests (not on the large shards), which change whenever a shard does.
Written with sorted keys and a fixed indent, so equal shards give equal bytes. The readers check each shard against
its entry before they use it (:func:`verified_shard`): a changed byte is one error naming the file and both hashes,
never a sample trained or evaluated on.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from pipeline.core.atomic import write_text_atomic
from pipeline.core.errors import AOTFormatError
from pipeline.core.hashing import sha256_mismatch

MANIFEST_NAME = "manifest.json"
FORMAT_VERSION = 1




def build_manifest(
    split: str,
    shards: list[dict[str, Any]],
    quarantined: list[dict[str, Any]],
    params: dict[str, Any],
) -> dict[str, Any]:
    """``shards``: per shard ``{"tar": {name, bytes, sha256}, "parquet": {...}, "samples", "objects",
    "first_key", "last_key"}``; ``quarantined``: per frame ``{key, part, flight_id, frame, img_name, reason,
    detail}``."""
    reasons: dict[str, int] = {}
    for q in quarantined:
        reasons[q["reason"]] = reasons.get(q["reason"], 0) + 1
    return {
        "format_version": FORMAT_VERSION,
        "split": split,
        "samples": sum(s["samples"] for s in shards),
        "objects": sum(s["objects"] for s in shards),
        "bytes": sum(s["tar"]["bytes"] + s["parquet"]["bytes"] for s in shards),
        "shards": shards,
        "quarantined_count": len(quarantined),
        "quarantined_by_reason": dict(sorted(reasons.items())),
        "quarantined": quarantined,
        "params": params,
    }


def write_manifest(split_dir: str | Path, manifest: dict[str, Any]) -> Path:
    path = Path(split_dir) / MANIFEST_NAME
    write_text_atomic(path, json.dumps(manifest, indent=2, sort_keys=True, allow_nan=False) + "\n")
    return path


def read_manifest(split_dir: str | Path) -> dict[str, Any]:
    path = Path(split_dir) / MANIFEST_NAME
    try:
        manifest = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise AOTFormatError("no shard manifest (run the shard stage first)", file=str(path)) from None
    except json.JSONDecodeError as exc:
        raise AOTFormatError(f"not valid JSON ({exc.msg}, line {exc.lineno})", file=str(path)) from None
    if manifest.get("format_version") != FORMAT_VERSION:
        raise AOTFormatError(f"format_version {manifest.get('format_version')!r}, expected {FORMAT_VERSION}",
                             file=str(path))
    return manifest


def verified_shard(split_dir: str | Path, entry: dict[str, Any]) -> Path:
    """The path of one shard file (a manifest entry ``{name, bytes, sha256}``), once its size and sha256 are those
    the shard stage recorded (hashed once per process: pipeline.core.hashing.sha256_mismatch); an AOTFormatError
    naming the file and the expected and found values otherwise."""
    path = Path(split_dir) / entry["name"]
    try:
        size = path.stat().st_size
    except FileNotFoundError:
        raise AOTFormatError(f"missing, but {MANIFEST_NAME} lists it (rerun the shard stage)", file=str(path)) from None
    if size != entry["bytes"]:
        raise AOTFormatError(f"{size} bytes, but {MANIFEST_NAME} records {entry['bytes']}: the shard changed since it "
                             f"was written (rerun the shard stage)", file=str(path))
    found = sha256_mismatch(path, entry["sha256"])
    if found is not None:
        raise AOTFormatError(f"sha256 {found}, but {MANIFEST_NAME} records {entry['sha256']}: the shard changed since "
                             f"it was written (rerun the shard stage)", file=str(path))
    return path


def verify_shards(split_dir: str | Path) -> list[str]:
    """Problems found re-hashing every shard against the manifest (empty list: all good)."""
    problems = []
    for shard in read_manifest(split_dir)["shards"]:
        for kind in ("tar", "parquet"):
            try:
                verified_shard(split_dir, shard[kind])
            except AOTFormatError as exc:
                problems.append(str(exc))
    return problems
