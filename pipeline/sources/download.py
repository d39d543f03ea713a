"""Download an AOT tree from S3: plan the keys, fetch them in parallel, resumable and verified, write the manifest.

Order per part: the ImageSets files first (they decide what else is wanted), then the images -- for the partial
set only those of the frames :class:`pipeline.aot.encounters.PartialSelection` keeps (the selection ingest uses).

Resume and verification:
- a file is written under ``<name>.part`` and renamed into place only once its size (and MD5, where the ETag is a
  plain MD5) match, so a final name never holds a partial file; a ``.part`` left by a killed run is resumed with
  a ``Range`` request (``If-Match`` the listed ETag, so a changed object restarts from zero);
- a small journal (``.aotdepth-download.jsonl`` under ``out``: key, size, etag, md5, mtime) remembers finished
  files, so a re-run skips them without hashing, and an object whose ETag changed since is fetched again; with
  no journal entry a present file of the right size is hashed and kept if its MD5 matches the ETag.
Every key is checked against the AOT layout before a local path is built from it.
"""

from __future__ import annotations

import hashlib
import os
import random
import sys
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait
from pathlib import Path
from typing import Any

from botocore.exceptions import BotoCoreError, ClientError
from tqdm import tqdm
from urllib3.exceptions import HTTPError as Urllib3HTTPError

from pipeline.aot.layout import (
    BUCKET,
    GROUNDTRUTH_JSON,
    VALID_ENCOUNTERS_JSON,
    parse_image_key,
    validate_flight_id,
    validate_part,
)
from pipeline.errors import AOTFormatError
from pipeline.hashing import md5_file
from pipeline.sources.manifest import MANIFEST_NAME, write_manifest
from pipeline.sources.journal import JOURNAL_NAME, PART_SUFFIX, Journal
from pipeline.sources.s3 import make_client
from pipeline.sources.selection import (
    DEFAULT_PARTS,
    OPTIONAL_IMAGESETS,
    REQUIRED_IMAGESETS,
    DownloadResult,
    RemoteObject,
    local_path,
    partial_image_names,
    select_flights,
)
from pipeline.sources.verify import CHUNK, already_present, etag_matches, is_plain_md5_etag, strip_etag

DEFAULT_WORKERS = 16
DEFAULT_ATTEMPTS = 10


class DownloadError(RuntimeError):
    """Objects that could not be fetched after every attempt (the link, not the input, is at fault)."""




# -------------------------------------------------------------------------------------------------- listing


def list_prefix(client, bucket: str, prefix: str, *, delimiter: str | None = None) -> tuple[list[RemoteObject], list[str]]:
    """Every object (and common prefix, with a delimiter) under ``prefix``: paginated ``list_objects_v2``."""
    kwargs = {"Bucket": bucket, "Prefix": prefix}
    if delimiter:
        kwargs["Delimiter"] = delimiter
    objects, prefixes = [], []
    try:
        for page in client.get_paginator("list_objects_v2").paginate(**kwargs):
            objects += [RemoteObject(o["Key"], int(o["Size"]), strip_etag(o.get("ETag"))) for o in page.get("Contents", [])]
            prefixes += [p["Prefix"] for p in page.get("CommonPrefixes", [])]
    except ClientError as exc:
        raise _client_error(exc, bucket, prefix) from None
    except BotoCoreError as exc:  # endpoint unreachable after every retry
        raise DownloadError(f"cannot list s3://{bucket}/{prefix}: {exc}") from None
    return objects, prefixes


def _client_error(exc: ClientError, bucket: str, key: str) -> AOTFormatError:
    code = exc.response.get("Error", {}).get("Code", "")
    where = f"s3://{bucket}/{key}"
    if code == "NoSuchBucket":
        return AOTFormatError(f"bucket {bucket!r} does not exist", file=where)
    if code in ("AccessDenied", "403", "AllAccessDisabled"):
        return AOTFormatError(
            f"access denied to bucket {bucket!r} (anonymous access needs a public bucket; try --profile)", file=where
        )
    return AOTFormatError(f"S3 error {code or exc}", file=where)


def plan_imagesets(client, bucket: str, part: str) -> list[RemoteObject]:
    """The ImageSets files of one part: the ground truth and valid encounters (required), their CSVs if present."""
    validate_part(part)
    listed, _ = list_prefix(client, bucket, f"{part}/ImageSets/")
    by_key = {o.key: o for o in listed}
    if not listed:
        raise AOTFormatError(f"part {part!r} not found (no objects under {part}/ImageSets/)", file=f"s3://{bucket}/{part}/")
    missing = [name for name in REQUIRED_IMAGESETS if f"{part}/{name}" not in by_key]
    if missing:
        raise AOTFormatError(f"part {part!r} lacks {', '.join(missing)}", file=f"s3://{bucket}/{part}/")
    return [by_key[f"{part}/{n}"] for n in REQUIRED_IMAGESETS + OPTIONAL_IMAGESETS if f"{part}/{n}" in by_key]


def plan_images(
    client,
    bucket: str,
    part: str,
    out: str | Path,
    *,
    partial: bool,
    flights: int | None,
    workers: int = DEFAULT_WORKERS,
) -> tuple[list[RemoteObject], list[str]]:
    """Images to fetch for one part (its ImageSets already under ``out``) and the wanted keys the bucket lacks.

    Partial: the kept frames of the partial-set flights. Full: every image of the listed flight folders. Either
    way one listing per flight folder (in parallel) gives size and ETag without a request per object. Every
    listed key is checked against the layout: one that is not an AOT image key is refused (``AOTFormatError``).
    """
    if partial:
        root = Path(out) / part
        wanted = partial_image_names(root / GROUNDTRUTH_JSON, root / VALID_ENCOUNTERS_JSON, flights=flights)
    else:
        _, folders = list_prefix(client, bucket, f"{part}/Images/", delimiter="/")
        ids = [p[len(f"{part}/Images/"):].rstrip("/") for p in folders]
        for flight_id in ids:
            validate_flight_id(flight_id, file=f"s3://{bucket}/{part}/Images/")
        wanted = {f: None for f in select_flights(ids, flights)}

    def list_flight(flight_id: str) -> list[RemoteObject]:
        return list_prefix(client, bucket, f"{part}/Images/{flight_id}/")[0]

    with ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
        listings = dict(zip(wanted, pool.map(list_flight, wanted)))
    objects, missing, refused = [], [], []
    for flight_id, names in wanted.items():
        listed = {o.key: o for o in listings[flight_id]}
        if names is None:  # full set: everything listed, each key checked
            for key, obj in sorted(listed.items()):
                try:
                    parsed = parse_image_key(key, file=f"s3://{bucket}")
                except AOTFormatError:
                    refused.append(key)
                    continue
                if (parsed.part, parsed.flight_id) != (part, flight_id):
                    refused.append(key)
                    continue
                objects.append(obj)
        else:
            for name in names:
                key = f"{part}/Images/{flight_id}/{name}"
                parse_image_key(key)
                if key in listed:
                    objects.append(listed[key])
                else:
                    missing.append(key)
    if refused:
        shown = ", ".join(repr(k) for k in refused[:5])
        more = f" (and {len(refused) - 5} more)" if len(refused) > 5 else ""
        raise AOTFormatError(f"refused {len(refused)} key(s) outside the AOT layout: {shown}{more}", file=f"s3://{bucket}/{part}/Images/")
    return objects, missing






# ---------------------------------------------------------------------------------------------------- fetch


class _Retry(Exception):
    """A fetch attempt that failed in a way another attempt may fix."""


_TRANSIENT = (BotoCoreError, Urllib3HTTPError, ConnectionError, TimeoutError, _Retry)


class _Progress:
    """A thread-safe byte counter around tqdm (bytes, rate, ETA); ``credit`` may go back when a part is discarded."""

    def __init__(self, total: int, desc: str, enabled: bool):
        self.bar = tqdm(total=total, desc=desc, unit="B", unit_scale=True, unit_divisor=1024,
                        disable=not enabled, mininterval=0.5, dynamic_ncols=True)
        self.lock = threading.Lock()

    def add(self, n: int) -> None:
        if n:
            with self.lock:
                self.bar.update(n)

    def close(self) -> None:
        self.bar.close()


def fetch_object(
    client, bucket: str, obj: RemoteObject, out: str | Path, journal: Journal, *,
    attempts: int = DEFAULT_ATTEMPTS, progress: _Progress | None = None, sleep: Callable[[float], None] = time.sleep,
) -> tuple[dict[str, Any], str]:
    """Brings one object to ``out/<key>``; returns (manifest row, 'skipped' | 'fetched')."""
    path = local_path(out, obj.key)
    progress = progress or _Progress(obj.size, obj.key, False)
    present = already_present(path, obj, journal)
    if present is not None:
        md5, verified = present
        _remember(journal, path, obj, md5, verified)
        return _row(obj, md5, verified), "skipped"
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + PART_SUFFIX)
    credited = [0]  # bytes of this object counted on the progress bar

    def credit(now: int) -> None:
        progress.add(now - credited[0])
        credited[0] = now

    last: Exception | None = None
    for attempt in range(attempts):
        try:
            md5, verified = _fetch_once(client, bucket, obj, tmp, credit)
            os.replace(tmp, path)
            _remember(journal, path, obj, md5, verified)
            return _row(obj, md5, verified), "fetched"
        except ClientError as exc:
            code = exc.response.get("Error", {}).get("Code", "")
            status = exc.response.get("ResponseMetadata", {}).get("HTTPStatusCode", 0)
            if code in ("PreconditionFailed", "412"):
                _discard(tmp, credit)
                raise DownloadError(f"s3://{bucket}/{obj.key}: changed in the bucket during the download; run again") from None
            if code in ("NoSuchKey", "404"):
                _discard(tmp, credit)
                raise DownloadError(f"s3://{bucket}/{obj.key}: removed from the bucket during the download; run again") from None
            if status < 500 and code not in ("RequestTimeout", "SlowDown", "InternalError"):
                raise _client_error(exc, bucket, obj.key) from None
            last = exc
        except _TRANSIENT as exc:
            last = exc
        sleep(min(0.05 * 2**attempt, 5.0) * random.random())
    raise DownloadError(f"s3://{bucket}/{obj.key}: failed after {attempts} attempts: {last}")


def _fetch_once(client, bucket: str, obj: RemoteObject, tmp: Path, credit: Callable[[int], None]) -> tuple[str, bool]:
    offset = tmp.stat().st_size if tmp.exists() else 0
    if offset > obj.size:
        _discard(tmp, credit)
        offset = 0
    credit(offset)
    if offset < obj.size or obj.size == 0:
        kwargs = {"Bucket": bucket, "Key": obj.key}
        if obj.etag:
            kwargs["IfMatch"] = f'"{obj.etag}"'
        if offset:
            kwargs["Range"] = f"bytes={offset}-"
        resp = client.get_object(**kwargs)
        if offset and not resp.get("ContentRange"):
            offset = 0  # the server sent the whole object: start over
        hasher = hashlib.md5() if offset == 0 else None
        written = offset
        with open(tmp, "ab" if offset else "wb") as fh:
            for chunk in resp["Body"].iter_chunks(CHUNK):
                fh.write(chunk)
                if hasher is not None:
                    hasher.update(chunk)
                written += len(chunk)
                credit(written)
        md5 = hasher.hexdigest() if hasher is not None else None
    else:
        md5 = None  # a complete .part from a killed run: verify it below
    size = tmp.stat().st_size
    if size != obj.size:
        if size > obj.size:
            _discard(tmp, credit)
        raise _Retry(f"got {size} of {obj.size} bytes")
    md5 = md5 or md5_file(tmp)
    verified = etag_matches(tmp, md5, obj)
    if not verified and is_plain_md5_etag(obj.etag):
        _discard(tmp, credit)
        raise _Retry(f"MD5 {md5} differs from ETag {obj.etag}")
    return md5, verified


def _discard(tmp: Path, credit: Callable[[int], None]) -> None:
    tmp.unlink(missing_ok=True)
    credit(0)


def _remember(journal: Journal, path: Path, obj: RemoteObject, md5: str, verified: bool) -> None:
    entry = {"key": obj.key, "size": obj.size, "etag": obj.etag, "md5": md5, "verified": verified,
             "mtime_ns": path.stat().st_mtime_ns}
    if journal.get(obj.key) != entry:
        journal.record(entry)


def _row(obj: RemoteObject, md5: str, verified: bool) -> dict[str, Any]:
    return {"key": obj.key, "size": obj.size, "etag": obj.etag, "md5": md5, "path": obj.key, "verified": verified}


def fetch_all(
    client, bucket: str, objects: Sequence[RemoteObject], out: str | Path, journal: Journal, *,
    workers: int = DEFAULT_WORKERS, attempts: int = DEFAULT_ATTEMPTS, progress: bool = True, desc: str = "download",
) -> tuple[list[dict[str, Any]], dict[str, int]]:
    """Fetches ``objects`` with a thread pool; every object is tried even if others fail, then failures raise."""
    for obj in objects:  # refuse before anything is written
        local_path(out, obj.key)
    bar = _Progress(sum(o.size for o in objects), desc, progress)
    rows, counts, failures = [], {"fetched": 0, "skipped": 0, "fetched_bytes": 0}, []
    todo = iter(objects)
    try:
        with ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
            pending: set = set()
            while True:
                # A bounded window of futures: the full set has millions of objects.
                while len(pending) < 4 * max(1, workers) and (obj := next(todo, None)) is not None:
                    pending.add(pool.submit(fetch_object, client, bucket, obj, out, journal, attempts=attempts,
                                            progress=bar))
                if not pending:
                    break
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for fut in done:
                    try:
                        row, status = fut.result()
                    except DownloadError as exc:
                        failures.append(str(exc))
                        continue
                    rows.append(row)
                    counts[status] += 1
                    if status == "fetched":
                        counts["fetched_bytes"] += row["size"]
                bar.bar.set_postfix_str(f"{counts['fetched']} fetched, {counts['skipped']} present", refresh=False)
    finally:
        bar.close()
    if failures:
        failures.sort()
        shown = "\n  ".join(failures[:10])
        raise DownloadError(f"{len(failures)} object(s) failed (run again to resume):\n  {shown}")
    return rows, counts


# ------------------------------------------------------------------------------------------------ the stage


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
