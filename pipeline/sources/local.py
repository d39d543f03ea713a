"""The ``local`` source: an existing AOT copy on disk (e.g. ``aws s3 sync --no-sign-request``), used in place.

Nothing is copied. When the copy lives elsewhere, ``out/<part>`` becomes a link to ``<root>/<part>`` (one link
per part, not per file: the full set has millions). The selection (partial set, ``flights``) is the one the
``s3`` source uses, and the manifest has the same columns. ``verified`` means the file is complete: a PNG
starts with the PNG signature and ends with the IEND chunk, a JSON file ends with its closing brace; MD5s are
computed unless ``hash_files=False`` (or taken from the s3 source's journal when the copy was made by it).
"""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

from tqdm import tqdm

from pipeline.aot.layout import GROUNDTRUTH_JSON, VALID_ENCOUNTERS_JSON, parse_image_key, validate_part
from pipeline.core.errors import AOTFormatError
from pipeline.core.hashing import md5_file
from pipeline.sources.journal import JOURNAL_NAME, PART_SUFFIX, Journal
from pipeline.sources.manifest import MANIFEST_NAME, write_manifest
from pipeline.sources.selection import (
    DEFAULT_PARTS,
    OPTIONAL_IMAGESETS,
    REQUIRED_IMAGESETS,
    DownloadResult,
    local_path,
    partial_image_names,
    select_flights,
)

DEFAULT_WORKERS = 4  # verification (MD5) threads; params.yaml download.local.workers
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
PNG_IEND = b"\x00\x00\x00\x00IEND\xaeB`\x82"


def link_part(root: Path, out: Path, part: str) -> None:
    """Makes ``out/<part>`` reach ``root/<part>``: nothing to do in place, else one symlink (never a copy)."""
    src, dst = root / part, out / part
    if not src.is_dir():
        raise AOTFormatError(f"part {part!r} not found (no folder {src})", file=str(root))
    if dst.exists() and os.path.samefile(src, dst):
        return
    if dst.is_symlink():
        dst.unlink()  # a link to an older copy: point it at this one
    elif dst.exists():
        raise AOTFormatError(f"{dst} exists and is not {src}; remove it or choose another --out", file=str(out))
    out.mkdir(parents=True, exist_ok=True)
    os.symlink(os.path.abspath(src), dst, target_is_directory=True)


def complete(path: Path) -> bool:
    """Cheap completeness check that catches the usual damage of an interrupted copy: a truncated file."""
    size = path.stat().st_size
    with open(path, "rb") as fh:
        head = fh.read(len(PNG_SIGNATURE))
        if path.suffix == ".png":
            if size < len(PNG_SIGNATURE) + len(PNG_IEND) or head != PNG_SIGNATURE:
                return False
            fh.seek(size - len(PNG_IEND))
            return fh.read() == PNG_IEND
        if path.suffix == ".json":
            fh.seek(max(0, size - 64))
            return fh.read().rstrip().endswith(b"}")
    return size > 0


def _files_in(folder: Path) -> set[str]:
    """Names of the regular files (or links to them) in ``folder``; empty when there is no such folder."""
    try:
        with os.scandir(folder) as entries:
            return {e.name for e in entries if e.is_file()}
    except (FileNotFoundError, NotADirectoryError):
        return set()


def plan_local(root: Path, part: str, *, partial: bool, flights: int | None) -> tuple[list[str], list[str]]:
    """Keys of one part in the copy (ImageSets first) and the wanted image keys the copy lacks."""
    base = root / part
    if not base.is_dir():
        raise AOTFormatError(f"part {part!r} not found (no folder {base})", file=str(root))
    missing_sets = [n for n in REQUIRED_IMAGESETS if not (base / n).is_file()]
    if missing_sets:
        raise AOTFormatError(f"part {part!r} lacks {', '.join(missing_sets)}", file=str(base))
    keys = [f"{part}/{n}" for n in REQUIRED_IMAGESETS + OPTIONAL_IMAGESETS if (base / n).is_file()]
    missing: list[str] = []
    if partial:
        # The names are checked (<time><flight id>.png of their flight, validated ids): the keys are well formed.
        # One directory listing per flight instead of a stat per image (a labels-only tree has no folders at all).
        wanted = partial_image_names(base / GROUNDTRUTH_JSON, base / VALID_ENCOUNTERS_JSON, flights=flights)
        for flight_id, names in wanted.items():
            present = _files_in(base / "Images" / flight_id)
            prefix = f"{part}/Images/{flight_id}/"
            for name in names:
                (keys if name in present else missing).append(prefix + name)
        return keys, missing
    images = base / "Images"
    folders = sorted(d.name for d in images.iterdir()) if images.is_dir() else []
    refused = []
    for flight_id in select_flights(folders, flights):
        folder = images / flight_id
        if not folder.is_dir():
            refused.append(f"{part}/Images/{flight_id}")
            continue
        for name in sorted(os.listdir(folder)):
            if name.endswith(PART_SUFFIX):
                continue  # a temporary file of an interrupted s3 download
            key = f"{part}/Images/{flight_id}/{name}"
            try:
                parsed = parse_image_key(key)
            except AOTFormatError:
                refused.append(key)
                continue
            if parsed.part != part:
                refused.append(key)
                continue
            keys.append(key)
    if refused:
        shown = ", ".join(repr(k) for k in refused[:5])
        raise AOTFormatError(f"refused {len(refused)} file(s) outside the AOT layout: {shown}", file=str(images))
    return keys, missing


def use_local(
    root: str | Path,
    out: str | Path,
    *,
    parts: Sequence[str] = DEFAULT_PARTS,
    partial: bool = True,
    flights: int | None = None,
    workers: int = DEFAULT_WORKERS,
    hash_files: bool = True,
    progress: bool = True,
) -> DownloadResult:
    """Verifies the copy under ``root`` in place, links it under ``out`` if elsewhere, writes the manifest."""
    root, out = Path(root), Path(out)
    parts = [validate_part(p) for p in parts]
    if not root.is_dir():
        raise AOTFormatError(f"local copy {root} is not a folder")
    journal = Journal(root / JOURNAL_NAME)  # present when the copy was made by the s3 source
    keys, missing = [], []
    for part in parts:
        got, lacking = plan_local(root, part, partial=partial, flights=flights)
        keys += got
        missing += lacking
    for part in parts:
        link_part(root, out, part)

    def check(key: str) -> dict[str, Any]:
        path = local_path(out, key)
        st = path.stat()
        entry = journal.get(key)
        known = entry is not None and entry.get("size") == st.st_size and entry.get("mtime_ns") == st.st_mtime_ns
        md5 = entry["md5"] if known else (md5_file(path) if hash_files else None)
        return {"key": key, "size": st.st_size, "etag": entry.get("etag") if known else None, "md5": md5,
                "path": key, "verified": complete(path)}

    with ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
        rows = list(tqdm(pool.map(check, keys), total=len(keys), desc="verify", unit="file",
                         disable=not progress, mininterval=0.5))
    bad = sorted(r["key"] for r in rows if not r["verified"])
    if bad:
        shown = ", ".join(bad[:5])
        raise AOTFormatError(f"{len(bad)} incomplete file(s) in the local copy (truncated?): {shown}", file=str(root))
    write_manifest(out / MANIFEST_NAME, rows)
    if missing:
        print(f"warning: {len(missing)} image(s) of the selection are not in the copy, e.g. {missing[0]}",
              file=sys.stderr)
    counts = {"files": len(rows), "bytes": sum(r["size"] for r in rows), "missing": len(missing),
              "verified": len(rows), "fetched": 0, "skipped": len(rows), "fetched_bytes": 0}
    return DownloadResult(rows=sorted(rows, key=lambda r: r["key"]), counts=counts)
