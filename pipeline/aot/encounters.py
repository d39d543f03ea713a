"""Valid encounters: the official selection rule, and a reader/writer of the file's real format.

Rule (the official ``calculate_encounters``): keep labelled rows with ``range_distance_m <= 700`` (NaN fails,
so only planned objects), sort by flight, id, time, frame; a new encounter starts when the flight or id changes
or the frame step is above 3 (or negative); keep encounters with >= 30 labelled frames and a minimum range of at
most 330 m (1.1 x 300).

Format: not one JSON document. pandas ``to_json(orient='records', lines=True, indent=4)`` wrote pretty-printed
records separated by ``"\\n\\n    "``; the starter kit splits on that separator and parses each piece.

The partial set (starter kit ``partial=True``): flights with an encounter, and in them the frames with
``framemin <= frame <= framemax`` of some encounter -- all objects of those frames, unplanned ones included.
"""

from __future__ import annotations

import json
import math
import statistics
from collections import defaultdict
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from pipeline.core.atomic import write_text_atomic
from pipeline.core.errors import AOTFormatError

MAX_RANGE_M = 700.0
MAX_GAP = 3
MIN_ENC_LEN = 30
MAX_MIN_RANGE_M = 1.1 * 300.0
SEPARATOR = "\n\n    "
DOUBLE_PRECISION = 10


@dataclass(frozen=True)
class LabelRow:
    """The fields of one labelled entity that the encounter rule reads."""

    flight_id: str
    object_id: str
    time_ns: int
    frame: int
    range_m: float | None
    is_above_horizon: int
    img_name: str


def rows_from_entities(entities: Iterable[Mapping[str, Any]]) -> list[LabelRow]:
    """Ground-truth entities -> label rows (entities without an object id are empty frames and skipped)."""
    rows = []
    for e in entities:
        if "id" not in e:
            continue
        rng = e.get("blob", {}).get("range_distance_m")
        rows.append(LabelRow(
            flight_id=e["flight_id"], object_id=e["id"], time_ns=int(e["time"]), frame=int(e["blob"]["frame"]),
            range_m=None if rng is None or (isinstance(rng, float) and math.isnan(rng)) else float(rng),
            is_above_horizon=int(e.get("labels", {}).get("is_above_horizon", 0)), img_name=e["img_name"],
        ))
    return rows


def derive_encounters(
    rows: Iterable[LabelRow],
    *,
    max_range_m: float = MAX_RANGE_M,
    max_gap: int = MAX_GAP,
    min_enc_len: int = MIN_ENC_LEN,
    max_min_range_m: float = MAX_MIN_RANGE_M,
) -> list[dict[str, Any]]:
    """The official rule; returns records in the file's field order. Ids count every encounter before filtering."""
    kept = sorted(
        (r for r in rows if r.range_m is not None and r.range_m <= max_range_m),
        key=lambda r: (r.flight_id, r.object_id, r.time_ns, r.frame),
    )
    groups: list[list[LabelRow]] = []
    for r in kept:
        prev = groups[-1][-1] if groups else None
        step = r.frame - prev.frame if prev else 0
        if prev is None or prev.flight_id != r.flight_id or prev.object_id != r.object_id or step > max_gap or step < 0:
            groups.append([r])
        else:
            groups[-1].append(r)
    out = []
    for enc_id, g in enumerate(groups):
        ranges = [r.range_m for r in g]
        if len(g) < min_enc_len or min(ranges) > max_min_range_m:
            continue
        frames = [r.frame for r in g]
        out.append({
            "encounter_id": float(enc_id),
            "flight_id": g[0].flight_id,
            "framemin": min(frames),
            "framemax": max(frames),
            "framecount": len(g),
            "enc_len_with_gaps": max(frames) - min(frames) + 1,
            "is_above_horizon": sum(r.is_above_horizon for r in g) / len(g),
            "min_enc_range": min(ranges),
            "max_enc_range": max(ranges),
            "median_enc_range": float(statistics.median(ranges)),
            "mean_enc_range": sum(ranges) / len(ranges),
            "img_name": [r.img_name for r in g],
        })
    return out


def _pretty(value: Any, indent: int) -> str:
    """pandas-style pretty JSON: no space after ':', four-space indentation, lists one item a line."""
    pad, inner = " " * indent, " " * (indent + 4)
    if isinstance(value, dict):
        items = [f"{inner}{json.dumps(k)}:{_pretty(v, indent + 4)}" for k, v in value.items()]
        return "{\n" + ",\n".join(items) + f"\n{pad}}}"
    if isinstance(value, list):
        if not value:
            return "[]"
        return "[\n" + ",\n".join(f"{inner}{_pretty(v, indent + 4)}" for v in value) + f"\n{pad}]"
    if isinstance(value, float) and math.isfinite(value):
        # pandas' to_json default double_precision=10: ten decimal places (37.83541666666667 -> 37.8354166667).
        return json.dumps(round(value, DOUBLE_PRECISION))
    return json.dumps(value)


def format_encounters(records: Iterable[Mapping[str, Any]]) -> str:
    """The bytes pandas writes: a leading newline, records indented by four, ``SEPARATOR`` between them."""
    pieces = [_pretty(dict(r), 4) for r in records]
    return ("\n    " + SEPARATOR.join(pieces) + "\n") if pieces else "\n"


def write_encounters(path: str, records: Iterable[Mapping[str, Any]]) -> None:
    write_text_atomic(path, format_encounters(records))


def parse_encounters(text: str, *, file: str = "<valid encounters>") -> list[dict[str, Any]]:
    """Splits on the separator as the starter kit does and checks every record's fields."""
    out = []
    for i, piece in enumerate(p for p in text.split(SEPARATOR) if p.strip()):
        where = f"record {i}"
        try:
            rec = json.loads(piece)
        except json.JSONDecodeError as exc:
            raise AOTFormatError(f"not JSON ({exc.msg} at line {exc.lineno} col {exc.colno})", file=file, record=where) from None
        if not isinstance(rec, dict):
            raise AOTFormatError("record is not a JSON object", file=file, record=where)
        missing = [f for f in ("flight_id", "framemin", "framemax") if f not in rec]
        if missing:
            raise AOTFormatError(f"missing field(s) {', '.join(missing)}", file=file, record=where)
        for f in ("framemin", "framemax"):
            if not isinstance(rec[f], int) or isinstance(rec[f], bool):
                raise AOTFormatError(f"{f} is {rec[f]!r}, not an integer frame number", file=file, record=where)
        if rec["framemin"] > rec["framemax"]:
            raise AOTFormatError(f"framemin {rec['framemin']} > framemax {rec['framemax']}", file=file, record=where)
        out.append(rec)
    return out


def read_encounters(path: str) -> list[dict[str, Any]]:
    with open(path, encoding="utf-8") as fh:
        return parse_encounters(fh.read(), file=str(path))


class PartialSelection:
    """The partial set of one part: which flights, and which frames inside them, the starter kit keeps."""

    def __init__(self, encounters: Iterable[Mapping[str, Any]]):
        spans: dict[str, list[tuple[int, int]]] = defaultdict(list)
        for rec in encounters:
            spans[rec["flight_id"]].append((int(rec["framemin"]), int(rec["framemax"])))
        self.spans = {f: _merge(s) for f, s in sorted(spans.items())}

    @property
    def flights(self) -> list[str]:
        return list(self.spans)

    def keeps(self, flight_id: str, frame: int) -> bool:
        return in_spans(frame, self.spans.get(flight_id, ()))


# The one rule of partial-set membership (download, local, ingest's exact and fast paths all use it): a frame
# belongs when framemin <= frame <= framemax of one of its flight's (merged) encounter spans.
def in_spans(frame: int, spans: Iterable[tuple[int, int]]) -> bool:
    return any(lo <= frame <= hi for lo, hi in spans)


def in_spans_mask(frames: np.ndarray, spans: Iterable[tuple[int, int]]) -> np.ndarray:
    """:func:`in_spans` over an array of frame numbers (the columnar ingest path)."""
    keep = np.zeros(len(frames), bool)
    for lo, hi in spans:
        keep |= (frames >= lo) & (frames <= hi)
    return keep


def _merge(spans: list[tuple[int, int]]) -> list[tuple[int, int]]:
    merged: list[tuple[int, int]] = []
    for lo, hi in sorted(spans):
        if merged and lo <= merged[-1][1] + 1:
            merged[-1] = (merged[-1][0], max(merged[-1][1], hi))
        else:
            merged.append((lo, hi))
    return merged
