"""File digests, streamed (``hashlib.file_digest``): md5 to compare with S3 ETags, sha256 for shard manifests."""

from __future__ import annotations

import hashlib
from pathlib import Path


def file_digest(path: str | Path, algorithm: str) -> str:
    with open(path, "rb") as fh:
        return hashlib.file_digest(fh, algorithm).hexdigest()


def md5_file(path: str | Path) -> str:
    return file_digest(path, "md5")


def sha256_file(path: str | Path) -> str:
    return file_digest(path, "sha256")
