"""The curated labels of two revisions, row by row: what a change of rules, params or decisions did to them.

``dvc diff`` stops at file hashes; a reviewer about to commit a decisions file wants the labels. A side is a run
folder (a project or scratch copy holding ``data/curated/objects.parquet``) or a git revision of a DVC project,
whose DVC-tracked outputs are read through DVC's own API (``dvc.api.open``: from the cache or the remote, never
by checking the revision out). Rows are keyed by the object-frame (part, flight_id, frame, object_id): each row
added, removed or changed, every changed field with its value before and after, and the cause -- the audit rows
(``data/curated/label_fixes.parquet``) at that object-frame and field that one side has and the other has not: a
rule's fix, or a reviewer's decision with its line of ``review/decisions.csv`` (the line's text where that file
can be read at B). A change no audit row explains came from upstream (the raw labels, ingest, the split of frames).
"""

from __future__ import annotations

import io
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import polars as pl

from pipeline.core import markdown
from pipeline.core.errors import AOTFormatError

OBJECTS = "data/curated/objects.parquet"
FIXES = "data/curated/label_fixes.parquet"
DECISIONS = "review/decisions.csv"
KEY = ["part", "flight_id", "frame", "object_id"]
# The fields compared, as the audit names them (bb: the box x y w h).
FIELDS = {"class": ("class",), "bb": ("x", "y", "w", "h"), "range_m": ("range_m",), "range_m_raw": ("range_m_raw",),
          "placeholder_box": ("placeholder_box",), "planned": ("planned",), "is_above_horizon": ("is_above_horizon",)}
UPSTREAM = "upstream (no audit row)"


@dataclass
class Side:
    """One side of a diff: its name (the revision or folder as given), curated objects, audit and decision lines."""
    name: str
    objects: pl.DataFrame
    fixes: pl.DataFrame
    decisions: dict[int, str] = field(default_factory=dict)   # line number -> the line's text


def _read_bytes(spec: str, path: str, repo: str | Path) -> bytes | None:
    """``path`` at ``spec``: a file under the run folder ``spec``, or ``path`` at git revision ``spec`` of ``repo``
    through dvc.api (DVC-tracked or git-tracked alike); None when absent there."""
    folder = Path(spec)
    if folder.is_dir():
        f = folder / path
        return f.read_bytes() if f.is_file() else None
    import dvc.api
    from dvc.exceptions import DvcException, PathMissingError
    from scmrepo.exceptions import SCMError

    try:
        with dvc.api.open(path, repo=str(repo), rev=spec, mode="rb") as fh:
            return fh.read()
    except (FileNotFoundError, PathMissingError):
        return None
    except (DvcException, SCMError) as exc:  # an unknown revision, a missing cache entry: one line
        raise AOTFormatError(f"cannot read {path} at revision {spec!r}: {str(exc).splitlines()[0]}",
                             file=str(repo)) from None


def read_side(spec: str, *, repo: str | Path = ".", objects: str = OBJECTS, fixes: str = FIXES,
              decisions: str = DECISIONS) -> Side:
    """A side of the diff from a run folder or a git revision (see the module doc)."""
    data = _read_bytes(spec, objects, repo)
    if data is None:
        where = Path(spec) / objects if Path(spec).is_dir() else f"{objects} at revision {spec!r}"
        raise AOTFormatError("no curated objects (run `dvc repro subsample` there, or name another revision)",
                             file=str(where))
    table = pl.read_parquet(io.BytesIO(data))
    missing = [c for c in KEY + [c for cols in FIELDS.values() for c in cols] if c not in table.columns]
    if missing:
        raise AOTFormatError(f"not a curated objects table: column(s) {', '.join(missing)} missing",
                             file=f"{spec}:{objects}")
    audit = _read_bytes(spec, fixes, repo)
    fixes_table = (pl.read_parquet(io.BytesIO(audit)) if audit is not None else
                   pl.DataFrame(schema={**{c: pl.String for c in ("part", "flight_id", "object_id", "rule", "action",
                                                                    "field", "before", "after")},
                                        "frame": pl.Int64, "decision_line": pl.Int64}))
    if "decision_line" not in fixes_table.columns:
        fixes_table = fixes_table.with_columns(pl.lit(None, pl.Int64).alias("decision_line"))
    lines: dict[int, str] = {}
    text = _read_bytes(spec, decisions, repo)
    if text is not None:
        for n, line in enumerate(text.decode("utf-8").splitlines(), start=1):
            lines[n] = line
    return Side(spec, table, fixes_table, lines)


def _value(row: dict, name: str) -> Any:
    cols = FIELDS[name]
    if len(cols) == 1:
        return row[cols[0]]
    values = [row[c] for c in cols]
    return None if any(v is None for v in values) else " ".join(f"{float(v):g}" for v in values)


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return abs(a - b) <= 1e-9 * max(1.0, abs(a), abs(b))
    return a == b


def _audit_index(fixes: pl.DataFrame) -> dict[tuple, set[tuple]]:
    """(part, flight_id, frame, object_id) -> {(field, rule, action, decision_line)} of the audit rows there."""
    out: dict[tuple, set[tuple]] = {}
    for r in fixes.select(*KEY, "field", "rule", "action", "decision_line").iter_rows(named=True):
        out.setdefault(tuple(r[k] for k in KEY), set()).add((r["field"], r["rule"], r["action"], r["decision_line"]))
    return out


def _cause(key: tuple, fields: list[str], a: dict, b: dict, b_side: Side) -> list[dict]:
    """The audit rows at ``key`` for ``fields`` that one side has and the other has not (B's first: they made the
    change; A's: a fix that B no longer applies)."""
    out = []
    for side, rows, other in (("b", b.get(key, set()), a.get(key, set())), ("a", a.get(key, set()),
                                                                            b.get(key, set()))):
        for f, rule, action, line in sorted(rows - other, key=lambda t: (t[0] or "", t[1] or "", t[3] or 0)):
            if f in fields or f == "object" or (f == "bb" and "placeholder_box" in fields):
                cause = {"side": side, "rule": rule, "action": action, "field": f}
                if line is not None:
                    cause["decision_line"] = int(line)
                    if side == "b" and int(line) in b_side.decisions:
                        cause["decision"] = b_side.decisions[int(line)]
                out.append(cause)
    return out


def diff_sides(a: Side, b: Side) -> list[dict]:
    """Every added, removed or changed object-frame from A to B, sorted by key (see the module doc)."""
    for side in (a, b):
        dup = side.objects.filter(pl.struct(KEY).is_duplicated())
        if dup.height:
            r = dup.row(0, named=True)
            raise AOTFormatError(f"object-frame listed twice: {r['part']}/{r['flight_id']}/{r['frame']}/"
                                 f"{r['object_id']}", file=f"{side.name}:{OBJECTS}")
    cols = KEY + sorted({c for cs in FIELDS.values() for c in cs})
    joined = a.objects.select(cols).join(b.objects.select(cols), on=KEY, how="full", coalesce=True, suffix="_b")
    audit_a, audit_b = _audit_index(a.fixes), _audit_index(b.fixes)
    rows = []
    for r in joined.sort(KEY).iter_rows(named=True):
        key = tuple(r[k] for k in KEY)
        before = {c: r[c] for c in cols if c not in KEY}
        after = {c: r[f"{c}_b"] for c in cols if c not in KEY}
        in_a, in_b = before["x"] is not None, after["x"] is not None
        if in_a and in_b:
            changed = {f: {"before": _value(before, f), "after": _value(after, f)} for f in FIELDS
                       if not _same(_value(before, f), _value(after, f))}
            if not changed:
                continue
            change = "changed"
        else:
            change = "added" if in_b else "removed"
            side = after if in_b else before
            changed = {f: ({"before": None, "after": _value(side, f)} if in_b else
                           {"before": _value(side, f), "after": None}) for f in FIELDS}
        causes = _cause(key, list(changed), audit_a, audit_b, b)
        rows.append({**dict(zip(KEY, key)), "change": change, "fields": changed, "causes": causes})
    return rows


def summary(rows: list[dict]) -> dict[str, Any]:
    """Counts per change, per field changed and per cause (rule, or 'upstream' where no audit row explains it)."""
    by_change: dict[str, int] = {}
    by_field: dict[str, int] = {}
    by_cause: dict[str, int] = {}
    for r in rows:
        by_change[r["change"]] = by_change.get(r["change"], 0) + 1
        if r["change"] == "changed":
            for f in r["fields"]:
                by_field[f] = by_field.get(f, 0) + 1
        names = sorted({c["rule"] if c["side"] == "b" else f"{c['rule']} (no longer)" for c in r["causes"]}) \
            or [UPSTREAM]
        for n in names:
            by_cause[n] = by_cause.get(n, 0) + 1
    return {"rows": len(rows), "by_change": dict(sorted(by_change.items())), "by_field": dict(sorted(by_field.items())),
            "by_cause": dict(sorted(by_cause.items()))}


def to_json(a: Side, b: Side, rows: list[dict]) -> str:
    return json.dumps({"a": a.name, "b": b.name, "summary": summary(rows), "rows": rows}, indent=2,
                      sort_keys=True, default=str) + "\n"


def _cell(v: Any) -> str:
    return "" if v is None else str(v).replace("|", "\\|")


def _cause_text(c: dict) -> str:
    text = c["rule"] + ("" if c["side"] == "b" else " (no longer)")
    if "decision_line" in c:
        text += f", decisions line {c['decision_line']}"
        if "decision" in c:
            text += f": `{c['decision']}`"
    return text


def to_markdown(a: Side, b: Side, rows: list[dict], *, limit: int | None = None) -> str:
    s = summary(rows)
    lines = [f"# Curated labels: {a.name} -> {b.name}", "",
             f"{s['rows']} object-frame(s) differ: " + (", ".join(f"{n} {k}" for k, n in s["by_change"].items())
                                                        or "none") + ".", ""]
    if s["by_field"]:
        lines += [*markdown.table(["field changed", "object-frames"], s["by_field"].items(), "lr"), ""]
    if s["by_cause"]:
        lines += [*markdown.table(["cause", "object-frames"], [(_cell(k), n) for k, n in s["by_cause"].items()], "lr"),
                  ""]
    shown = rows if limit is None else rows[:limit]
    if shown:
        table = []
        for r in shown:
            cause = "; ".join(_cause_text(c) for c in r["causes"]) or UPSTREAM
            for i, (f, v) in enumerate(r["fields"].items()):
                if r["change"] != "changed" and f not in ("class", "bb", "range_m"):
                    continue
                head = [r["part"], r["flight_id"], str(r["frame"]), r["object_id"], r["change"]] if i == 0 else \
                    ["", "", "", "", ""]
                table.append([*head, f, _cell(v["before"]), _cell(v["after"]), _cell(cause) if i == 0 else ""])
        lines += markdown.table(["part", "flight_id", "frame", "object_id", "change", "field", "before", "after",
                                 "cause"], table, "llrllllll")
        if limit is not None and len(rows) > limit:
            lines += ["", f"{len(rows) - limit} more row(s) not shown (--limit; the JSON output has them all)."]
    return "\n".join(lines) + "\n"


__all__ = ["Side", "read_side", "diff_sides", "summary", "to_json", "to_markdown"]
