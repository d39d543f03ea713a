"""Writing an output so that a killed or failed write never leaves a complete-looking file behind.

The bytes go to a temporary name in the same folder (``.<stem>.tmp<suffix>``: hidden, matched by no reader's
pattern, and of the same extension, which writers such as numpy and matplotlib go by), renamed over the final name
once complete; the rename is atomic, so the final name holds either the old file, nothing, or the whole new file.
The temporary name is fixed, so a re-run writing the same file replaces what a killed run left there. (A kill of
the process, that is: the data is not fsynced against a power cut.)

A full disk is one error, :class:`DiskFullError`, naming the path and the space the write needed, the partial
temporary file removed.
"""

from __future__ import annotations

import errno
import os
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO

TMP_MARK = ".tmp"


def temporary_path(path: str | Path) -> Path:
    """Where ``path`` is written before it is renamed into place."""
    path = Path(path)
    return path.with_name(f".{path.stem}{TMP_MARK}{path.suffix}")


def final_path(tmp: str | Path) -> Path:
    """The path a temporary file is renamed to (the inverse of :func:`temporary_path`)."""
    tmp = Path(tmp)
    name = Path(tmp.name[1:])
    if name.stem.endswith(TMP_MARK):
        return tmp.with_name(name.stem[: -len(TMP_MARK)] + name.suffix)
    if name.name.endswith(TMP_MARK):
        return tmp.with_name(name.name[: -len(TMP_MARK)])
    raise ValueError(f"{tmp}: not a temporary file's name")


def is_temporary(path: str | Path) -> bool:
    """Whether ``path`` is named as :func:`temporary_path` names a file being written."""
    path = Path(path)
    return path.name.startswith(".") and (path.stem.endswith(TMP_MARK) or path.name.endswith(TMP_MARK))


def size_text(n: int) -> str:
    for unit, scale in (("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if n >= scale:
            return f"{n / scale:.1f} {unit}"
    return f"{n} bytes"


def free_bytes(path: str | Path) -> int:
    """Free space on the filesystem holding ``path`` (its nearest existing folder)."""
    path = Path(path).absolute()
    while not path.exists() and path != path.parent:
        path = path.parent
    return shutil.disk_usage(path).free


class DiskFullError(OSError):
    """No space left for ``path``: ``needed`` bytes (``at_least``: the write failed after that many, so it needs
    more), ``free`` bytes free. One line: ``<path>: no space left on device: <needed> needed, <free> free``."""

    def __init__(self, path: str | Path, needed: int | None, free: int | None = None, *, at_least: bool = False):
        self.path, self.needed, self.free, self.at_least = str(path), needed, free, at_least
        super().__init__(errno.ENOSPC, self._message())

    def _message(self) -> str:
        need = "more space needed" if self.needed is None else \
            f"{'more than ' if self.at_least else ''}{size_text(self.needed)} needed"
        free = "" if self.free is None else f", {size_text(self.free)} free"
        return f"{self.path}: no space left on device: {need}{free}"

    def __str__(self) -> str:
        return self._message()

    def __reduce__(self):   # crosses process pools whole (OSError's own pickles only errno and message)
        return _rebuild_disk_full, (self.path, self.needed, self.free, self.at_least)


def _rebuild_disk_full(path, needed, free, at_least):
    return DiskFullError(path, needed, free, at_least=at_least)


def is_disk_full(exc: BaseException) -> bool:
    """Whether ``exc`` is the filesystem running out of space (an OSError, or a library's error quoting one)."""
    if isinstance(exc, OSError) and exc.errno in (errno.ENOSPC, errno.EDQUOT):
        return True
    return isinstance(exc, (OSError, RuntimeError)) and "No space left on device" in str(exc)


def check_space(path: str | Path, needed: int, replaced: int = 0) -> None:
    """Refuses, before anything is written, a write of ``needed`` bytes under ``path`` that cannot fit (``replaced``:
    the bytes of files it removes first, counted as free)."""
    free = free_bytes(path) + replaced
    if needed > free:
        raise DiskFullError(path, needed, free)


def abandon(path: str | Path, exc: BaseException, size: int | None = None) -> BaseException:
    """Removes ``path``'s temporary file after ``exc`` and returns the error to raise: a full disk as DiskFullError
    (``size``: the bytes the file needed; unknown, the bytes written before the disk filled), else ``exc``."""
    path, tmp = Path(path), temporary_path(path)
    written = tmp.stat().st_size if tmp.exists() else 0
    tmp.unlink(missing_ok=True)
    if is_disk_full(exc) and not isinstance(exc, DiskFullError):
        return DiskFullError(path, size if size is not None else written, free_bytes(path.parent),
                             at_least=size is None)
    return exc


@contextmanager
def atomic_path(path: str | Path, *, size: int | None = None) -> Iterator[Path]:
    """Yields the temporary path to write ``path`` through (for writers that take a path); renamed into place when
    the block ends, removed when it raises. ``size``: the bytes it will hold, named if the disk is full."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temporary_path(path)
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException as exc:
        error = abandon(path, exc, size)
        if error is exc:
            raise
        raise error from None


@contextmanager
def open_atomic(path: str | Path, mode: str = "w", **kwargs) -> Iterator[IO]:
    """``open(path, mode)`` through the temporary name (``"w"`` text or ``"wb"``), renamed into place on close."""
    if mode not in ("w", "wb"):
        raise ValueError(f"open_atomic: mode {mode!r}: only 'w' and 'wb' write a whole file")
    if mode == "w":
        kwargs.setdefault("encoding", "utf-8")
    with atomic_path(path) as tmp, open(tmp, mode, **kwargs) as fh:
        yield fh


def reserve(path: str | Path, size: int) -> None:
    """Allocates ``size`` bytes of the file at ``path`` now, where a memory map would otherwise meet a full disk in
    the middle of its writes (a SIGBUS, no message)."""
    fd = os.open(path, os.O_RDWR)
    try:
        os.posix_fallocate(fd, 0, size)
    except OSError as exc:
        if is_disk_full(exc):
            raise DiskFullError(final_path(path) if is_temporary(path) else path, size, free_bytes(path)) from None
        if exc.errno not in (errno.EOPNOTSUPP, errno.EINVAL):
            raise
    finally:
        os.close(fd)


def write_bytes_atomic(path: str | Path, data: bytes | bytearray | memoryview) -> None:
    with atomic_path(path, size=len(data)) as tmp:
        tmp.write_bytes(data)


def write_text_atomic(path: str | Path, text: str, encoding: str = "utf-8") -> None:
    write_bytes_atomic(path, text.encode(encoding))


def remove_temporaries(folder: str | Path) -> list[Path]:
    """Deletes what killed writes left in ``folder`` (a folder a stage keeps between runs); returns them."""
    folder = Path(folder)
    if not folder.is_dir():
        return []
    left = sorted(p for p in folder.rglob(".*") if p.is_file() and is_temporary(p))
    for p in left:
        p.unlink()
    return left
