"""The ``s3`` source put together: plan and fetch the ImageSets of every part, then their images, and write the
manifest of what was brought over (``out/manifest.parquet``) with the counts of the run."""

from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path

from pipeline.aot.layout import BUCKET, validate_part
from pipeline.core.errors import AOTFormatError
from pipeline.sources.journal import JOURNAL_NAME, Journal
from pipeline.sources.manifest import MANIFEST_NAME, write_manifest
from pipeline.sources.s3.client import DEFAULT_ATTEMPTS, DEFAULT_WORKERS, make_client
from pipeline.sources.s3.plan import plan_images, plan_imagesets
from pipeline.sources.s3.transfer import fetch_all
from pipeline.sources.selection import DEFAULT_PARTS, DownloadResult


def download(
    out: str | Path,
    *,
    bucket: str = BUCKET,
    parts: Sequence[str] = DEFAULT_PARTS,
    partial: bool = True,
    flights: int | None = None,
    workers: int = DEFAULT_WORKERS,
    attempts: int = DEFAULT_ATTEMPTS,
    endpoint_url: str | None = None,
    profile: str | None = None,
    progress: bool = True,
    client=None,
) -> DownloadResult:
    """The ``s3`` source: ImageSets of every part, then the images; writes ``out/manifest.parquet``."""
    out = Path(out)
    parts = [validate_part(p) for p in parts]
    if not parts:
        raise AOTFormatError("no parts given")
    client = client or make_client(endpoint_url=endpoint_url, profile=profile, attempts=attempts, workers=workers)
    journal = Journal(out / JOURNAL_NAME)
    counts = {"fetched": 0, "skipped": 0, "fetched_bytes": 0}
    try:
        imagesets = [o for part in parts for o in plan_imagesets(client, bucket, part)]
        rows, c = fetch_all(client, bucket, imagesets, out, journal, workers=workers, attempts=attempts,
                            progress=progress, desc="ImageSets")
        _add(counts, c)
        missing: list[str] = []
        for part in parts:
            images, lacking = plan_images(client, bucket, part, out, partial=partial, flights=flights, workers=workers)
            missing += lacking
            got, c = fetch_all(client, bucket, images, out, journal, workers=workers, attempts=attempts,
                               progress=progress, desc=f"{part} images")
            rows += got
            _add(counts, c)
    finally:
        journal.compact()
    write_manifest(out / MANIFEST_NAME, rows)
    counts.update(files=len(rows), bytes=sum(r["size"] for r in rows), missing=len(missing),
                  verified=sum(bool(r["verified"]) for r in rows))
    if missing:
        print(f"warning: {len(missing)} image(s) of the selection are not in the bucket, e.g. {missing[0]}",
              file=sys.stderr)
    return DownloadResult(rows=sorted(rows, key=lambda r: r["key"]), counts=counts)


def _add(total: dict[str, int], more: dict[str, int]) -> None:
    for k, v in more.items():
        total[k] = total.get(k, 0) + v
