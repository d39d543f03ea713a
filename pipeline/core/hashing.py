"""File digests, streamed (``hashlib.file_digest``): md5 to compare with S3 ETags, sha256 for shard manifests; and
the check of a file against the sha256 its writer recorded, made once per process while the file stays unchanged."""

from __future__ import annotations

import hashlib
from collections.abc import Mapping
from pathlib import Path


def file_digest(path: str | Path, algorithm: str) -> str:
    with open(path, "rb") as fh:
        return hashlib.file_digest(fh, algorithm).hexdigest()


def md5_file(path: str | Path) -> str:
    return file_digest(path, "md5")


def sha256_file(path: str | Path) -> str:
    return file_digest(path, "sha256")


# Files found to hold the recorded content, by (path, size, mtime, inode, sha256): a reader that opens the same file
# again (a training's shards every epoch, a feature cache once per seed and use) does not hash it again, and a file
# rewritten since is hashed anew.
_MATCHED: set[tuple] = set()


def _key(path: str | Path, sha: str) -> tuple:
    st = Path(path).stat()
    return str(Path(path).resolve()), st.st_size, st.st_mtime_ns, st.st_ino, sha


def sha256_mismatch(path: str | Path, expected: str) -> str | None:
    """None when the file at ``path`` has sha256 ``expected``; else the sha256 it has."""
    key = _key(path, expected)
    if key in _MATCHED:
        return None
    found = sha256_file(path)
    if found != expected:
        return found
    _MATCHED.add(key)
    return None


def sha256_recorded(path: str | Path) -> str:
    """The sha256 a writer records for the file it has just written, remembered as checked: the same process then
    opening it (features@ predicting from the cache it made) does not hash it again."""
    found = sha256_file(path)
    _MATCHED.add(_key(path, found))
    return found


def first_mismatch(expected: Mapping[str | Path, str]) -> tuple[Path, str, str] | None:
    """``(path, expected, found)`` of the first file (in ``expected``'s order) whose sha256 differs, or None."""
    for path, want in expected.items():
        found = sha256_mismatch(path, want)
        if found is not None:
            return Path(path), want, found
    return None
