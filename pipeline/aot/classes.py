"""Object classes: AOT has no class field; the class is the object id minus its instance number."""

from __future__ import annotations

import re

from pipeline.core.errors import AOTFormatError

# The paper's order (figure 2 and the detector's class indices).
CLASSES = ("Airborne", "Airplane", "Bird", "Drone", "Flock", "Helicopter")
CLASS_INDEX = {name: i for i, name in enumerate(CLASSES)}
# Planned (GPS-tracked) is not a name: an object is planned iff its label carries a range (docs/AOT.md; at most
# one per flight, usually Helicopter1 or Airplane1, while Airplane2 or an unplanned Airplane1 carry NaN).

_ID_RE = re.compile(r"(?P<name>[A-Za-z]+)(?P<number>[0-9]+)")
# Case-insensitive lookup repairs spellings such as ``BIrd`` found in the real ground truth.
_BY_LOWER = {name.lower(): name for name in CLASSES}


def class_from_id(object_id: str, *, file: str | None = None, record: str | None = None) -> str:
    """``'Airplane1'`` -> ``'Airplane'``, ``'BIrd3'`` -> ``'Bird'``; unknown classes raise."""
    m = _ID_RE.fullmatch(object_id) if isinstance(object_id, str) else None
    if m is None:
        raise AOTFormatError(f"object id {object_id!r} is not <Class><number>", file=file, record=record)
    name = _BY_LOWER.get(m["name"].lower())
    if name is None:
        raise AOTFormatError(
            f"object id {object_id!r} has unknown class {m['name']!r} (known: {', '.join(CLASSES)})",
            file=file, record=record,
        )
    return name
