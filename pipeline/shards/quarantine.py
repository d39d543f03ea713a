"""Which frames cannot be sharded, and why: a cheap PNG check that reads header bytes only, never decodes.

AOT frames are 8-bit grayscale PNGs whose size the ground truth declares per flight. A frame is quarantined
(listed in the shard manifest with its reason, never dropped silently) when its file is missing, is not a PNG,
has a broken IHDR chunk, is not 8-bit grayscale, has a size other than the declared one, or does not end with
the IEND chunk (a truncated download).
"""

from __future__ import annotations

import os
import struct
import zlib
from dataclasses import dataclass
from pathlib import Path

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
# Signature (8) + IHDR chunk: length (4), type (4), 13 data bytes, CRC (4).
HEADER_BYTES = 8 + 4 + 4 + 13 + 4
IEND_CHUNK = b"\x00\x00\x00\x00IEND\xaeB`\x82"
GRAYSCALE = 0  # PNG colour type

# Reason codes, stable so that metrics and manifests can be compared across runs.
MISSING = "missing"
NOT_PNG = "not_png"
BAD_IHDR = "bad_ihdr"
NOT_GRAY8 = "not_gray8"
SIZE_MISMATCH = "size_mismatch"
TRUNCATED = "truncated"


@dataclass(frozen=True)
class PngCheck:
    """Outcome of :func:`check_png`: ``reason`` is None for a good file; ``size`` is the file size in bytes."""

    reason: str | None
    detail: str = ""
    size: int = 0

    @property
    def ok(self) -> bool:
        return self.reason is None


def check_png(path: str | Path, width: int, height: int) -> PngCheck:
    """Checks the file's PNG signature, IHDR (CRC, size, 8-bit grayscale) and final IEND chunk."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except (FileNotFoundError, NotADirectoryError):
        return PngCheck(MISSING, "file not found")
    except IsADirectoryError:
        return PngCheck(MISSING, "is a directory")
    try:  # two small positioned reads: the header and the last chunk, nothing in between
        size = os.fstat(fd).st_size
        head = os.pread(fd, HEADER_BYTES, 0)
        tail = os.pread(fd, len(IEND_CHUNK), size - len(IEND_CHUNK)) if size >= HEADER_BYTES + len(IEND_CHUNK) else b""
    finally:
        os.close(fd)
    if head[:8] != PNG_SIGNATURE:
        return PngCheck(NOT_PNG, "no PNG signature", size)
    if len(head) < HEADER_BYTES:
        return PngCheck(TRUNCATED, f"only {size} bytes", size)
    length, chunk_type = struct.unpack(">I4s", head[8:16])
    data, crc = head[16:29], struct.unpack(">I", head[29:33])[0]
    if chunk_type != b"IHDR" or length != 13:
        return PngCheck(BAD_IHDR, "first chunk is not a 13-byte IHDR", size)
    if zlib.crc32(b"IHDR" + data) != crc:
        return PngCheck(BAD_IHDR, "IHDR CRC mismatch", size)
    w, h, bit_depth, colour_type = struct.unpack(">IIBB", data[:10])
    if (bit_depth, colour_type) != (8, GRAYSCALE):
        return PngCheck(NOT_GRAY8, f"bit depth {bit_depth}, colour type {colour_type} (want 8-bit grayscale)", size)
    if (w, h) != (int(width), int(height)):
        return PngCheck(SIZE_MISMATCH, f"{w}x{h} but the ground truth declares {int(width)}x{int(height)}", size)
    if tail != IEND_CHUNK:
        return PngCheck(TRUNCATED, "does not end with an IEND chunk", size)
    return PngCheck(None, "", size)
