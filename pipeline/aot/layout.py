"""Where things live in an AOT tree (the S3 bucket and any local copy share one layout).

``<part>/ImageSets/groundtruth.json`` and friends, and ``<part>/Images/<flight_id>/<timestamp><flight_id>.png``
with a 19-digit nanosecond timestamp and a 32-character lowercase-hex flight id.
"""

from __future__ import annotations

import re
from typing import NamedTuple

from pipeline.core.errors import AOTFormatError

BUCKET = "airborne-obj-detection-challenge-training"
PARTS = ("part1", "part2", "part3")

GROUNDTRUTH_JSON = "ImageSets/groundtruth.json"
GROUNDTRUTH_CSV = "ImageSets/groundtruth.csv"
VALID_ENCOUNTERS_JSON = "ImageSets/valid_encounters_maxRange700_maxGap3_minEncLen30.json"
VALID_ENCOUNTERS_CSV = "ImageSets/valid_encounters_maxRange700_maxGap3_minEncLen30.csv"
IMAGESETS_FILES = (GROUNDTRUTH_JSON, GROUNDTRUTH_CSV, VALID_ENCOUNTERS_JSON, VALID_ENCOUNTERS_CSV)

FLIGHT_ID_RE = re.compile(r"[a-f0-9]{32}")
PART_RE = re.compile(r"part[0-9]+")
IMAGE_NAME_RE = re.compile(r"(?P<time>[0-9]{19})(?P<flight>[a-f0-9]{32})\.png")
IMAGE_KEY_RE = re.compile(
    r"(?P<part>part[0-9]+)/Images/(?P<dir>[a-f0-9]{32})/(?P<time>[0-9]{19})(?P<flight>[a-f0-9]{32})\.png"
)


class ImageName(NamedTuple):
    part: str
    flight_id: str
    time_ns: int


def validate_part(part: str, *, file: str | None = None, record: str | None = None) -> str:
    if not isinstance(part, str) or not PART_RE.fullmatch(part):
        raise AOTFormatError(f"part {part!r} is not of the form 'part<N>'", file=file, record=record)
    return part


def validate_flight_id(flight_id: str, *, file: str | None = None, record: str | None = None) -> str:
    if not isinstance(flight_id, str) or not FLIGHT_ID_RE.fullmatch(flight_id):
        raise AOTFormatError(
            f"flight id {flight_id!r} is not 32 lowercase hex characters", file=file, record=record
        )
    return flight_id


def image_name(time_ns: int, flight_id: str) -> str:
    """``<19-digit time><flight_id>.png``: the name AOT gives every frame."""
    validate_flight_id(flight_id)
    if not isinstance(time_ns, int) or not 10**18 <= time_ns < 10**19:
        raise AOTFormatError(f"timestamp {time_ns!r} is not a 19-digit nanosecond time")
    return f"{time_ns:019d}{flight_id}.png"


def parse_image_name(name: str, *, file: str | None = None, record: str | None = None) -> tuple[int, str]:
    """``'1566...673f...png'`` -> ``(time_ns, flight_id)``; malformed names raise :class:`AOTFormatError`."""
    m = IMAGE_NAME_RE.fullmatch(name) if isinstance(name, str) else None
    if m is None:
        raise AOTFormatError(
            f"image name {name!r} does not match <19-digit time><32-hex flight id>.png", file=file, record=record
        )
    return int(m["time"]), m["flight"]


def imagesets_key(part: str, filename: str) -> str:
    """Key of an ImageSets file, e.g. ``part1/ImageSets/groundtruth.json``."""
    validate_part(part)
    return f"{part}/{filename}"


def image_key(part: str, flight_id: str, time_ns: int) -> str:
    """Key of one frame: ``<part>/Images/<flight_id>/<time><flight_id>.png``."""
    validate_part(part)
    return f"{part}/Images/{flight_id}/{image_name(time_ns, flight_id)}"


def parse_image_key(key: str, *, file: str | None = None) -> ImageName:
    """Checks a key against the layout before any path is built from it (no ``..``, no odd characters)."""
    m = IMAGE_KEY_RE.fullmatch(key) if isinstance(key, str) else None
    if m is None:
        raise AOTFormatError(
            f"key {key!r} is not <part>/Images/<flight_id>/<time><flight_id>.png", file=file
        )
    if m["dir"] != m["flight"]:
        raise AOTFormatError(f"key {key!r}: folder flight id differs from the file name's", file=file)
    return ImageName(m["part"], m["flight"], int(m["time"]))


def sample_key(part: str, flight_id: str, frame: int) -> str:
    """The WebDataset sample key ``<part>_<flight_id>_<frame:06d>`` (no dots: WebDataset splits keys there)."""
    return f"{part}_{flight_id}_{int(frame):06d}"
