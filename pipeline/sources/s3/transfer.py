"""How the ``s3`` source fetches: objects to files in parallel, resumable, retried and verified.

- A file is written under ``<name>.part`` and renamed into place only once its size (and MD5, where the ETag is a
  plain MD5) match, so a final name never holds a partial file; a ``.part`` left by a killed run is resumed with
  a ``Range`` request (``If-Match`` the listed ETag, so a changed object restarts from zero).
- The journal (:mod:`pipeline.sources.journal`, under ``out``: key, size, etag, md5, mtime) remembers finished
  files, so a re-run skips them without hashing, and an object whose ETag changed since is fetched again; with
  no journal entry a present file of the right size is hashed and kept if its MD5 matches the ETag
  (:func:`pipeline.sources.verify.already_present`).
- A transient failure (the link, a 5xx, a short read, a wrong MD5) is retried with jittered backoff; every object
  is tried before the failures are reported together (:class:`DownloadError`: a re-run resumes).
"""

from __future__ import annotations

import hashlib
import os
import random
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait
from pathlib import Path
from typing import Any

from botocore.exceptions import BotoCoreError, ClientError
from tqdm import tqdm
from urllib3.exceptions import HTTPError as Urllib3HTTPError

from pipeline.core.atomic import DiskFullError, check_space, free_bytes, is_disk_full
from pipeline.core.hashing import md5_file
from pipeline.sources.journal import PART_SUFFIX, Journal
from pipeline.sources.s3.client import DEFAULT_ATTEMPTS, DEFAULT_WORKERS, DownloadError, client_error
from pipeline.sources.selection import RemoteObject, local_path
from pipeline.sources.verify import CHUNK, already_present, etag_matches, is_plain_md5_etag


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
                raise DownloadError(f"s3://{bucket}/{obj.key}: changed in the bucket during the download; "
                                    "run again") from None
            if code in ("NoSuchKey", "404"):
                _discard(tmp, credit)
                raise DownloadError(f"s3://{bucket}/{obj.key}: removed from the bucket during the download; "
                                    "run again") from None
            if status < 500 and code not in ("RequestTimeout", "SlowDown", "InternalError"):
                raise client_error(exc, bucket, obj.key) from None
            last = exc
        except _TRANSIENT as exc:
            last = exc
        sleep(min(0.05 * 2**attempt, 5.0) * random.random())
    raise DownloadError(f"s3://{bucket}/{obj.key}: failed after {attempts} attempts: {last}")


def _fetch_once(client, bucket: str, obj: RemoteObject, tmp: Path, credit: Callable[[int], None]) -> tuple[str, bool]:
    """One try: resume (or start) ``tmp``, then check its size and MD5 against the listing; (md5, verified)."""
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
        try:
            with open(tmp, "ab" if offset else "wb") as fh:
                for chunk in resp["Body"].iter_chunks(CHUNK):
                    fh.write(chunk)
                    if hasher is not None:
                        hasher.update(chunk)
                    written += len(chunk)
                    credit(written)
        except OSError as exc:   # the .part stays: a re-run with space resumes it
            if is_disk_full(exc):
                raise DiskFullError(local_path_of(tmp), obj.size - offset, free_bytes(tmp.parent)) from None
            raise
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


def missing_bytes(objects: Sequence[RemoteObject], out: str | Path) -> int:
    """What fetching ``objects`` still writes: each absent file's size, less what its ``.part`` already holds."""
    total = 0
    for obj in objects:
        path = local_path(out, obj.key)
        if not path.exists():
            part = path.with_name(path.name + PART_SUFFIX)
            total += max(0, obj.size - (part.stat().st_size if part.exists() else 0))
    return total


def local_path_of(tmp: Path) -> Path:
    """The final name of a ``.part`` file."""
    return tmp.with_name(tmp.name[: -len(PART_SUFFIX)])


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
    check_space(out, missing_bytes(objects, out))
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
