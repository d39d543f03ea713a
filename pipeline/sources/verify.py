"""Is a local file the listed object? Sizes, MD5 against a plain ETag, reproduced multipart ETags, the journal.

A multipart ETag (``<md5 of the parts' md5s>-<parts>``) can only be checked when the part size is found among
the usual ones (:data:`MULTIPART_SIZES_MIB`); otherwise the file is kept as unverified. No S3 client library.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

from pipeline.core.hashing import md5_file
from pipeline.sources.journal import Journal
from pipeline.sources.selection import RemoteObject

CHUNK = 1 << 20
# Part sizes tried when reproducing a multipart ETag: the AWS CLI / boto3 default first, then common choices.
MULTIPART_SIZES_MIB = (8, 16, 5, 15, 32, 64, 100, 128, 256, 512)


def strip_etag(etag: str | None) -> str | None:
    """S3 returns ETags quoted (``'"abc"'``); the manifest stores them bare."""
    return etag.strip('"') if etag else None


def is_plain_md5_etag(etag: str | None) -> bool:
    """A single-part upload's ETag is the object's MD5; multipart ETags carry ``-<parts>``."""
    return bool(etag) and len(etag) == 32 and "-" not in etag and all(c in "0123456789abcdef" for c in etag)


def multipart_etag(path: str | Path, part_size: int) -> str:
    """The ETag S3 gives a multipart upload: MD5 of the parts' MD5 digests, ``-<number of parts>``."""
    digests = []
    with open(path, "rb") as fh:
        while True:
            part, left = hashlib.md5(), part_size
            while left and (block := fh.read(min(CHUNK, left))):  # bounded memory even for 512 MiB parts
                part.update(block)
                left -= len(block)
            if left == part_size:
                break
            digests.append(part.digest())
    return f"{hashlib.md5(b''.join(digests)).hexdigest()}-{len(digests)}"


def etag_matches(path: str | Path, md5: str, obj: RemoteObject) -> bool:
    """True when the file provably is the object: MD5 == plain ETag, or a reproduced multipart ETag."""
    etag = obj.etag
    if not etag:
        return False
    if is_plain_md5_etag(etag):
        return md5 == etag
    head, _, n = etag.rpartition("-")
    if not head or not n.isdigit() or int(n) < 1:
        return False
    n_parts, mib = int(n), 1 << 20
    derived = -(-obj.size // n_parts)  # the smallest part size giving n parts, rounded up to whole MiB
    candidates = [-(-derived // mib) * mib] + [s * mib for s in MULTIPART_SIZES_MIB]
    seen = set()
    for size in candidates:
        if size in seen or -(-obj.size // size) != n_parts:
            continue
        seen.add(size)
        if multipart_etag(path, size) == etag:
            return True
    return False


def already_present(path: Path, obj: RemoteObject, journal: Journal) -> tuple[str, bool] | None:
    """(md5, verified) if ``path`` already holds the object, else None (fetch it)."""
    try:
        st = path.stat()
    except FileNotFoundError:
        return None
    if st.st_size != obj.size:
        return None
    entry = journal.get(obj.key)
    if entry is not None:
        if entry.get("etag") != obj.etag:
            return None  # the object changed in the bucket since we fetched it
        if entry.get("size") == st.st_size and entry.get("mtime_ns") == st.st_mtime_ns:
            return entry["md5"], bool(entry.get("verified"))
    md5 = md5_file(path)
    if etag_matches(path, md5, obj):
        return md5, True
    return None  # content differs, or a multipart ETag we cannot reproduce and no journal to trust
