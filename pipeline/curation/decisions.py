"""Reviewers' decisions kept as data: ``review/decisions.csv`` read, checked and applied after the label rules.

One row per decision on one object of one frame (``frame`` empty: every frame of the object's track in that
flight). The format and the meaning of each action are in docs/CONTRACTS.md (fix_labels); in short:

- ``accept`` / ``reject`` a rule's fix or flag (``rule`` names it; it must have fired there). A rejected fix is
  undone exactly (``range_m`` back to ``range_m_raw``, unless another fix of that frame that is not rejected still
  removes it); a rejected ``placeholder_box`` sets the column to false; other rejected flags are only recorded.
  On a whole track they apply to the frames where the rule fired.
- ``remove_range``, ``set_range``, ``set_class``, ``set_box`` (the box is then no placeholder), ``drop_object``.

Nothing is silently ignored: a decision that matches no object, an accept/reject of a rule that did not fire, two
decisions on the same field of the same object and frame (a whole-track decision covers every frame), an unknown
column, action, rule or class, or a bad value is one :class:`AOTFormatError` naming the file and the line.

Each decided object-frame gets one audit row: ``rule = review:<action>``, ``action`` fixed (a value changed) or
reviewed, ``field``/``before``/``after`` as for the rules, plus ``reviewer``, ``reason`` and ``decision_line``.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import polars as pl
import pyarrow as pa

from pipeline.aot.classes import CLASSES
from pipeline.aot.layout import FLIGHT_ID_RE, PART_RE
from pipeline.curation.rules import NULL, RULE_BY_NAME, fmt, fmt_box
from pipeline.curation.schemas import LABEL_FIXES, conform
from pipeline.core.errors import AOTFormatError

COLUMNS = ("part", "flight_id", "frame", "object_id", "action", "rule", "value", "reason", "reviewer")
ACTIONS = ("accept", "reject", "remove_range", "set_range", "set_class", "set_box", "drop_object")
# The field each action decides (accept/reject: the rule's own field); two decisions on one field of one
# object-frame contradict each other. drop_object decides the whole object.
FIELD_OF_ACTION = {"remove_range": "range_m", "set_range": "range_m", "set_class": "class", "set_box": "bb",
                   "drop_object": "object"}
OBJECT_KEY = ("part", "flight_id", "object_id")


@dataclass(frozen=True)
class Decision:
    line: int               # physical line of the file (1 = header)
    part: str
    flight_id: str
    frame: int | None       # None: the object's whole track in the flight
    object_id: str
    action: str
    rule: str | None
    value: str | None
    reason: str
    reviewer: str

    @property
    def field(self) -> str:
        return RULE_BY_NAME[self.rule].field if self.rule else FIELD_OF_ACTION[self.action]

    def where(self) -> str:
        frame = "every frame" if self.frame is None else f"frame {self.frame}"
        return f"{self.part}/{self.flight_id}/{self.object_id} ({frame})"


def _error(file: str, line: int, problem: str) -> AOTFormatError:
    return AOTFormatError(problem, file=file, record=f"line {line}")


def parse_range(text: str) -> float | None:
    """A positive finite number of metres, or None."""
    try:
        v = float(text)
    except ValueError:
        return None
    return v if math.isfinite(v) and v > 0 else None


def parse_box(text: str) -> tuple[float, float, float, float] | None:
    """``x y w h`` (single spaces, finite, w and h positive), or None."""
    parts = text.split(" ")
    if len(parts) != 4:
        return None
    try:
        x, y, w, h = (float(p) for p in parts)
    except ValueError:
        return None
    if not all(math.isfinite(v) for v in (x, y, w, h)) or w <= 0 or h <= 0:
        return None
    return x, y, w, h


def _check_value(d: dict[str, str], file: str, line: int) -> None:
    action, value = d["action"], d["value"]
    if action in ("accept", "reject", "remove_range", "drop_object"):
        if value:
            raise _error(file, line, f"action {action} takes no value (got {value!r})")
    elif not value:
        raise _error(file, line, f"action {action} needs a value")
    elif action == "set_range" and parse_range(value) is None:
        raise _error(file, line, f"set_range value {value!r} is not a positive finite number of metres")
    elif action == "set_class" and value not in CLASSES:
        raise _error(file, line, f"set_class value {value!r} is not a class (one of {', '.join(CLASSES)})")
    elif action == "set_box" and parse_box(value) is None:
        raise _error(file, line, f"set_box value {value!r} is not 'x y w h' (four finite numbers separated by "
                                 "single spaces, w and h positive)")


def _decision(cells: list[str], file: str, line: int) -> Decision:
    if len(cells) != len(COLUMNS):
        raise _error(file, line, f"{len(cells)} cells, expected {len(COLUMNS)} ({','.join(COLUMNS)})")
    d = dict(zip(COLUMNS, (c.strip() for c in cells)))
    for name in ("part", "flight_id", "object_id", "action", "reason", "reviewer"):
        if not d[name]:
            raise _error(file, line, f"{name} is required")
    if not PART_RE.fullmatch(d["part"]):
        raise _error(file, line, f"part {d['part']!r} is not part<N>")
    if not FLIGHT_ID_RE.fullmatch(d["flight_id"]):
        raise _error(file, line, f"flight_id {d['flight_id']!r} is not 32 lowercase hex characters")
    frame = None
    if d["frame"]:
        if not d["frame"].isdigit():
            raise _error(file, line, f"frame {d['frame']!r} is not a frame number (an integer >= 0) or empty")
        frame = int(d["frame"])
    if d["action"] not in ACTIONS:
        raise _error(file, line, f"unknown action {d['action']!r} (one of {', '.join(ACTIONS)})")
    if d["action"] in ("accept", "reject"):
        if d["rule"] not in RULE_BY_NAME:
            raise _error(file, line, f"{d['action']} needs the rule it decides; {d['rule']!r} is not a rule "
                                     f"(one of {', '.join(RULE_BY_NAME)})")
    elif d["rule"]:
        raise _error(file, line, f"action {d['action']} takes no rule (got {d['rule']!r})")
    _check_value(d, file, line)
    return Decision(line, d["part"], d["flight_id"], frame, d["object_id"], d["action"], d["rule"] or None,
                    d["value"] or None, d["reason"], d["reviewer"])


def read_decisions(path: str | Path) -> list[Decision]:
    """The file's decisions in line order (comments and blank lines skipped); checks everything but the match
    against the objects (:func:`apply_decisions` does that)."""
    file = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise AOTFormatError("decisions file not found (params fix_labels.decisions)", file=file) from None
    except UnicodeDecodeError as exc:
        raise AOTFormatError(f"not UTF-8 ({exc.reason} at byte {exc.start})", file=file) from None
    reader = csv.reader(text.splitlines(keepends=True), strict=True)
    decisions: list[Decision] = []
    header_seen, last = False, 0
    try:
        for cells in reader:
            line, last = last + 1, reader.line_num  # a quoted cell may span lines: the record starts here
            if not cells or not any(c.strip() for c in cells) or cells[0].lstrip().startswith("#"):
                continue
            if not header_seen:
                _check_header(cells, file, line)
                header_seen = True
                continue
            decisions.append(_decision(cells, file, line))
    except csv.Error as exc:
        raise _error(file, last + 1, f"not CSV: {exc}") from None
    if not header_seen:
        raise _error(file, 1, f"no header (expected {','.join(COLUMNS)})")
    return decisions


def _check_header(cells: list[str], file: str, line: int) -> None:
    names = [c.strip() for c in cells]
    if line != 1:
        raise _error(file, line, "the header must be the first line")
    unknown = [n for n in names if n not in COLUMNS]
    if unknown:
        raise _error(file, line, f"unknown column {unknown[0]!r} (the columns: {','.join(COLUMNS)})")
    if tuple(names) != COLUMNS:
        raise _error(file, line, f"header is {','.join(names)}, expected {','.join(COLUMNS)}")


def contradict(a: Decision, b: Decision) -> bool:
    """Two decisions on overlapping frames of one object: one accept or reject per rule; one manual fix per field,
    and none beside a reject that restores that field; a dropped object takes no other decision."""
    if "drop_object" in (a.action, b.action):
        return True
    if a.rule is not None and b.rule is not None:
        return a.rule == b.rule
    if "accept" in (a.action, b.action):  # confirming a rule and correcting the label go together
        return False
    return a.field == b.field


def check_contradictions(decisions: Iterable[Decision], file: str) -> None:
    """Two contradicting decisions (:func:`contradict`) are an error naming the later line."""
    seen: dict[tuple, list[Decision]] = {}
    for d in decisions:
        key = (d.part, d.flight_id, d.object_id)
        for other in seen.get(key, []):
            if not (d.frame is None or other.frame is None or d.frame == other.frame):
                continue
            if contradict(d, other):
                raise _error(file, d.line, f"{d.action}{' ' + d.rule if d.rule else ''} on {d.where()} contradicts "
                                           f"line {other.line} ({other.action}{' ' + other.rule if other.rule else ''}"
                                           f", field {other.field})")
        seen.setdefault(key, []).append(d)


def _matches(decisions: list[Decision], df: pl.DataFrame) -> dict[int, np.ndarray]:
    """``{line: positions of the rows of df}`` each decision names (its object; its frame or the whole track)."""
    keys = pl.DataFrame({"line": [d.line for d in decisions], "part": [d.part for d in decisions],
                         "flight_id": [d.flight_id for d in decisions], "object_id": [d.object_id for d in decisions],
                         "d_frame": [d.frame for d in decisions]},
                        schema={"line": pl.Int64, "part": pl.String, "flight_id": pl.String, "object_id": pl.String,
                                "d_frame": pl.Int64})
    hits = (df.lazy().with_row_index("_row").select("_row", *OBJECT_KEY, "frame")
            .filter(pl.col("flight_id").is_in(keys["flight_id"].unique().implode()))
            .with_columns(pl.col(c).cast(pl.String) for c in OBJECT_KEY)
            .join(keys.lazy(), on=list(OBJECT_KEY), how="inner")
            .filter(pl.col("d_frame").is_null() | (pl.col("d_frame") == pl.col("frame")))
            .sort(["line", "frame", "_row"]).select("line", "_row").collect())
    return {line: group["_row"].to_numpy() for (line,), group in hits.group_by("line")}


def _rule_hits(decisions: list[Decision], audit: pl.DataFrame) -> dict[int, dict[int, str]]:
    """``{line: {frame: the rule's audit action (fixed | flagged)}}`` for each accept/reject."""
    judged = [d for d in decisions if d.rule is not None]
    if not judged:
        return {}
    narrowed = audit.filter(pl.col("rule").is_in([d.rule for d in judged]))
    rows = _matches(judged, narrowed)
    out: dict[int, dict[int, str]] = {}
    for d in judged:
        sub = narrowed[rows.get(d.line, np.zeros(0, np.int64))].filter(pl.col("rule") == d.rule)
        out[d.line] = dict(zip(sub["frame"].to_list(), sub["action"].to_list()))
    return out


def apply_decisions(objects: pa.Table, audit: pa.Table, decisions: list[Decision], file: str
                    ) -> tuple[pa.Table, pa.Table]:
    """(curated objects, rule audit) -> the same with every decision applied and one review row per decided
    object-frame; the audit comes back sorted like the rules' (review rows after a frame's rule rows)."""
    if not decisions:
        return objects, audit
    check_contradictions(decisions, file)
    df = pl.from_arrow(objects)
    rule_audit = pl.from_arrow(audit)
    rows_of = _matches(decisions, df)
    fired = _rule_hits(decisions, rule_audit)
    for d in decisions:
        if d.line not in rows_of:
            raise _error(file, d.line, f"{d.action} matches no object: no {d.where()} among the fixed objects")
        if d.rule is not None and not fired[d.line]:
            raise _error(file, d.line, f"{d.action} {d.rule}: the rule did not fire on {d.where()}")
    # Range fixes per object-frame, to restore a range only once no fix that still stands removes it.
    fixes = rule_audit.filter((pl.col("action") == "fixed") & (pl.col("field") == "range_m"))
    range_fixes: dict[tuple, set[str]] = {}
    for r in fixes.select(*OBJECT_KEY, "frame", "rule").iter_rows():
        range_fixes.setdefault(r[:4], set()).add(r[4])
    rejected = {(d.part, d.flight_id, d.object_id, d.rule) for d in decisions if d.action == "reject"}

    state = _Columns(df)
    review: list[dict] = []
    for d in decisions:
        rows = rows_of[d.line]
        if d.rule is not None:  # accept/reject: the frames where the rule fired
            frames = fired[d.line]
            rows = [r for r in rows if state.frame[r] in frames]
        for r in rows:
            review.append(state.decide(d, int(r), fired.get(d.line, {}), range_fixes, rejected))
    new_objects = state.table(objects)
    rows = pl.DataFrame(review, schema={n: pl.String if t == pa.string() else pl.Int64
                                        for n, t in zip(LABEL_FIXES.names, LABEL_FIXES.types)})
    merged = (pl.concat([rule_audit, rows], how="vertical_relaxed")
              .sort(["part", "flight_id", "frame", "object_id", "rule", "decision_line"], nulls_last=False))
    return new_objects, conform(merged.to_arrow(), LABEL_FIXES)


class _Columns:
    """The decided columns of the objects as Python lists of the touched rows only (few), applied at the end."""

    def __init__(self, df: pl.DataFrame):
        self.df = df
        self.frame = df["frame"].to_numpy()
        self.range: dict[int, float | None] = {}
        self.cls: dict[int, str] = {}
        self.box: dict[int, tuple[float, float, float, float]] = {}
        self.placeholder: dict[int, bool] = {}
        self.dropped: set[int] = set()

    def _get(self, column: str, r: int, changed: dict):
        return changed[r] if r in changed else self.df[column][r]

    def decide(self, d: Decision, r: int, fired: dict[int, str], range_fixes: dict[tuple, set[str]],
               rejected: set[tuple]) -> dict:
        frame = int(self.frame[r])
        cls = self.df["class"][r]
        rng = self._get("range_m", r, self.range)
        box = self.box.get(r) or tuple(self.df[c][r] for c in ("x", "y", "w", "h"))
        field, before, after = d.field, None, None
        if field == "range_m":
            before = after = fmt(rng)
            if d.action == "remove_range":
                self.range[r] = None
            elif d.action == "set_range":
                self.range[r] = float(d.value)
            elif d.action == "reject" and fired[frame] == "fixed":
                standing = {rule for rule in range_fixes.get((d.part, d.flight_id, d.object_id, frame), set())
                            if (d.part, d.flight_id, d.object_id, rule) not in rejected}
                if not standing:
                    self.range[r] = self.df["range_m_raw"][r]
            after = fmt(self.range.get(r, rng))
        elif d.action == "reject" and d.rule == "placeholder_box":
            field, before, after = "placeholder_box", "true", "false"
            self.placeholder[r] = False
        elif field == "bb":
            before = after = fmt_box(*box)
            if d.action == "set_box":
                self.box[r] = tuple(float(v) for v in d.value.split(" "))
                self.placeholder[r] = False  # the reviewer drew it: no placeholder
                after = fmt_box(*self.box[r])
        elif field == "class":
            before, after = cls, d.value
            self.cls[r] = d.value
        elif field == "object":
            before, after = "kept", "dropped"
            self.dropped.add(r)
        return {"part": d.part, "flight_id": d.flight_id, "frame": frame, "object_id": d.object_id, "class": cls,
                "rule": f"review:{d.action}", "action": "fixed" if before != after else "reviewed", "field": field,
                "before": before if before is not None else NULL, "after": after if after is not None else NULL,
                "reviewer": d.reviewer, "reason": d.reason, "decision_line": d.line}

    def table(self, objects: pa.Table) -> pa.Table:
        df = self.df
        updates = []
        for column, changed, dtype in (("range_m", self.range, pl.Float64), ("class", self.cls, pl.String),
                                       ("placeholder_box", self.placeholder, pl.Boolean)):
            if changed:
                idx = sorted(changed)
                updates.append(df[column].cast(dtype).scatter(idx, pl.Series([changed[i] for i in idx], dtype=dtype)))
        if self.box:
            idx = sorted(self.box)
            for k, c in enumerate(("x", "y", "w", "h")):
                updates.append(df[c].scatter(idx, pl.Series([self.box[i][k] for i in idx], dtype=pl.Float64)))
        if updates:
            df = df.with_columns(updates)
        if self.dropped:
            keep = np.ones(df.height, bool)
            keep[sorted(self.dropped)] = False
            df = df.filter(pl.Series(keep))
        return conform(df.to_arrow(), objects.schema)


def counts_by_action(decisions: Iterable[Decision]) -> dict[str, int]:
    """``{action: decisions}`` for every action (zeros included), for the stage metrics."""
    counts = {a: 0 for a in ACTIONS}
    for d in decisions:
        counts[d.action] += 1
    return counts
