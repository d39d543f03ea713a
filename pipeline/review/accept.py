"""A reviewer who accepts the queue's suggestions as they come: the first K rows' suggested decisions as
``review/decisions.csv`` lines (what trusting the queue blindly would change; bench/bench_suspects.py measures it).

Rows are taken in rank order and each row's decisions as the queue suggests them. A decision that the decisions
file would refuse as a contradiction of an earlier one (the same field of the same object-frame, a whole-track
decision over frames already decided, anything beside a ``drop_object``) is skipped and counted, as a reviewer
would skip it; a row without a suggestion (an overlooked object: no decision adds a label) is counted too.
"""

from __future__ import annotations

import csv
from collections.abc import Iterable, Mapping
from pathlib import Path

from pipeline.core.atomic import open_atomic
from pipeline.curation.decisions import COLUMNS, FIELD_OF_ACTION


def accepted_decisions(rows: Iterable[Mapping], *, reviewer: str = "queue") -> tuple[list[dict], dict[str, int]]:
    """(decision lines, counts) for queue rows in rank order; counts: rows, decisions, skipped (contradictions),
    without (rows with no suggestion)."""
    decided: dict[tuple, dict[str, set | None]] = {}   # object -> field -> frames decided (None: every frame)
    out: list[dict] = []
    counts = {"rows": 0, "decisions": 0, "skipped": 0, "without": 0}

    def covers(have: set | None, frame: int | None) -> bool:
        return have is None or (frame is None and bool(have)) or frame in have

    def clashes(fields: dict[str, set | None], field: str, frame: int | None) -> bool:
        if field == "object":   # a drop contradicts any other decision on its frames
            return any(covers(have, frame) for have in fields.values())
        return any(covers(fields.get(f, set()), frame) for f in (field, "object"))

    for r in rows:
        counts["rows"] += 1
        decisions = [d for d in (r.get("decisions") or []) if d.get("action")]
        if not decisions:
            counts["without"] += 1
            continue
        for d in decisions:
            fields = decided.setdefault((r["part"], r["flight_id"], r["object_id"]), {})
            field, frame = FIELD_OF_ACTION[d["action"]], d["frame"]
            if clashes(fields, field, frame):
                counts["skipped"] += 1
                continue
            if frame is None:
                fields[field] = None
            else:
                fields.setdefault(field, set()).add(frame)
            out.append({"part": r["part"], "flight_id": r["flight_id"], "frame": "" if frame is None else frame,
                        "object_id": r["object_id"], "action": d["action"], "rule": "",
                        "value": d["value"] or "", "reason": f"accepted queue rank {r['rank']} ({r['check']})",
                        "reviewer": reviewer})
            counts["decisions"] += 1
    return out, counts


def write_decisions(path: str | Path, lines: list[dict]) -> None:
    """The decisions file (header first), as ``fix_labels`` reads it."""
    with open_atomic(path, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(COLUMNS), lineterminator="\n")
        writer.writeheader()
        writer.writerows(lines)
