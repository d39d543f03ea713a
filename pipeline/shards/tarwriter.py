"""Deterministic, uncompressed tar shards: the same samples always give the same bytes.

Every member is a regular file with a fixed USTAR header: mtime 0, uid/gid 0, empty uname/gname, mode 0o644,
no pax or GNU extension headers (sample keys are short ASCII names). Members are written in the order given:
the shard writer adds, per sample, ``<key>.json`` then ``<key>.png`` (extensions in alphabetical order, the
order ``tar --sort=name`` gives); WebDataset only needs the members of a sample to be consecutive. The archive
ends with the two zero blocks of the format, without tarfile's padding to a 10 KiB record (readers do not need
it), so the size of a shard is known before it is written (:func:`tar_size`).

Speed: the header is a fixed 512-byte template with only name, size and checksum filled in (byte-identical to
``tarfile.TarInfo.tobuf`` for these fields -- tested), one ``writev`` per sample, and the sha256 is computed
while writing, so no shard is read back. (Hashing in a second thread was tried: slower on a
busy 2-core machine.)
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Iterable, Sequence
from pathlib import Path

from pipeline.core.atomic import DiskFullError, free_bytes, is_disk_full, temporary_path

BLOCK = 512
END_OF_ARCHIVE = b"\0" * (2 * BLOCK)
_ZEROS = b"\0" * BLOCK
_MAX_NAME = 100
_MAX_SIZE = 8**11 - 1  # 11 octal digits: 8 GiB, far above any frame


def _template() -> bytes:
    head = bytearray(BLOCK)
    head[100:108] = b"0000644\0"      # mode
    head[108:116] = b"0000000\0"      # uid
    head[116:124] = b"0000000\0"      # gid
    head[136:148] = b"00000000000\0"  # mtime
    head[148:156] = b" " * 8          # checksum field counts as spaces while summing
    head[156:157] = b"0"              # regular file
    head[257:263] = b"ustar\0"
    head[263:265] = b"00"
    return bytes(head)


_TEMPLATE = _template()
_TEMPLATE_SUM = sum(_TEMPLATE)


def member_size(data_size: int) -> int:
    """Bytes one member takes in the archive: one header block plus the data padded to whole blocks."""
    return BLOCK + -(-data_size // BLOCK) * BLOCK


def tar_size(data_sizes: Iterable[int]) -> int:
    """Exact size of the archive holding members of these sizes."""
    return sum(member_size(n) for n in data_sizes) + len(END_OF_ARCHIVE)


def member_header(name: str, size: int) -> bytes:
    """The USTAR header of a regular file with the fixed fields above."""
    raw = name.encode("ascii")
    if not raw or len(raw) > _MAX_NAME or b"\0" in raw:
        raise ValueError(f"tar member name {name!r} must be 1..{_MAX_NAME} ASCII characters")
    if not 0 <= size <= _MAX_SIZE:
        raise ValueError(f"tar member {name!r}: size {size} out of range")
    size_field = b"%011o\0" % size
    checksum = _TEMPLATE_SUM + sum(raw) + sum(size_field)
    return b"".join((raw, _ZEROS[: _MAX_NAME - len(raw)], _TEMPLATE[100:124], size_field, _TEMPLATE[136:148],
                     b"%06o\0 " % checksum, _TEMPLATE[156:]))


def _padding(size: int) -> bytes:
    return _ZEROS[: -size % BLOCK]


class TarWriter:
    """Writes one tar file, under its temporary name until ``close()`` renames it into place and returns ``(bytes
    written, sha256 hex)``. Use as a context manager: on an exception the partial shard is removed. ``size``: the
    shard's planned size, named if the disk fills."""

    def __init__(self, path: str | Path, size: int | None = None):
        self.path, self.size = Path(path), size
        self._tmp = temporary_path(self.path)
        self._fd = os.open(self._tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        self._sha = hashlib.sha256()
        self._size = 0
        self._names: set[str] = set()

    def _writev(self, chunks: list[bytes | memoryview]) -> None:
        for chunk in chunks:
            self._sha.update(chunk)
        total = sum(len(c) for c in chunks)
        try:
            done = os.writev(self._fd, chunks)
            if done != total:  # a short write: finish the rest chunk by chunk
                view = memoryview(b"".join(chunks))[done:]
                while view:
                    view = view[os.write(self._fd, view):]
        except OSError as exc:
            if not is_disk_full(exc):
                raise
            self.abort()
            raise DiskFullError(self.path, self.size or self._size + total, free_bytes(self.path.parent),
                                at_least=self.size is None) from None
        self._size += total

    def add_members(self, members: Sequence[tuple[str, bytes | memoryview]]) -> None:
        """Adds the members of one sample in one system call."""
        chunks = []
        for name, data in members:
            if name in self._names:
                raise ValueError(f"{self.path}: duplicate member {name!r}")
            self._names.add(name)
            chunks += (member_header(name, len(data)), data, _padding(len(data)))
        self._writev([c for c in chunks if c])

    def add(self, name: str, data: bytes | memoryview) -> None:
        self.add_members([(name, data)])

    def close(self) -> tuple[int, str]:
        self._writev([END_OF_ARCHIVE])
        os.close(self._fd)
        self._fd = -1
        os.replace(self._tmp, self.path)
        return self._size, self._sha.hexdigest()

    def abort(self) -> None:
        """Closes and removes a partly written shard (so no half shard is left behind on error)."""
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1
        self._tmp.unlink(missing_ok=True)

    def __enter__(self) -> "TarWriter":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None:
            self.abort()
