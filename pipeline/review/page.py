"""The review page: one static HTML file (``index.html`` + ``crops/*.png``) that a reviewer opens from disk.

Items are the audit's row groups (one rule or decision on one object: a glitch run over 56 frames is one item
with its frames) and the suspects queue's rows. Each item carries the crops (box drawn on the raw image; old and
new box where a box changed), the object's range track, the evidence and the decisions-file rows
(docs/CONTRACTS.md, ``review/decisions.csv``) that would accept or overrule it; the page's script renders them
from the JSON embedded in the page, filters them, copies a row and downloads the selected ones as a decisions CSV.

Nothing on the page is fetched: CSS and script are inlined, crops are relative files, so the folder can be zipped.
Same inputs -> same bytes (sorted items, no clock, no absolute paths, cv2's PNG encoder is deterministic).
"""

from __future__ import annotations

import hashlib
import html
import json
import re
import shutil
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import cv2
import polars as pl

from pipeline.core.atomic import write_bytes_atomic, write_text_atomic
from pipeline.aot import image_key
from pipeline.curation.audit import _crop
from pipeline.curation.decisions import COLUMNS as DECISION_HEADER
from pipeline.curation.rules import RULE_BY_NAME
from pipeline.core.errors import AOTFormatError
from pipeline.core.params import ParamsError, config_from_section

AUDIT_COLUMNS = ("part", "flight_id", "frame", "object_id", "class", "rule", "action", "field", "before", "after")
DECISION_COLUMNS = ("reviewer", "reason", "decision_line")   # added by the decisions; absent in older audits
KINDS = ("fix", "suspect", "flag", "decision")   # the page's order: fixes first, then suspects by rank, ...
REVIEW_PREFIX = "review:"
RANGE_RULES = ("range_jump", "glitch_run")        # flags whose frames a reviewer may want without a range


@dataclass(frozen=True)
class ReviewOptions:
    """The ``review`` section of params.yaml; the defaults are the file's (a test compares them)."""

    max_items: int = 300

    def __post_init__(self):
        if self.max_items < 1:
            raise ParamsError(f"review.max_items: must be at least 1 (got {self.max_items})")


def review_options(cfg: Mapping[str, Any] | None, file: str = "params.yaml") -> ReviewOptions:
    return config_from_section(ReviewOptions, cfg, "review", file=file)


# ------------------------------------------------------------------------------------------------------ inputs

def _need(df: pl.DataFrame, columns: tuple[str, ...], file: str) -> None:
    missing = [c for c in columns if c not in df.columns]
    if missing:
        raise AOTFormatError(f"missing column(s) {missing} (has {df.columns})", file=file)


def read_audit(path: str | Path) -> pl.DataFrame:
    """``label_fixes.parquet``; the decisions' columns are added as nulls where the audit predates them."""
    path = Path(path)
    if not path.is_file():
        raise AOTFormatError("not found (run `dvc repro fix_labels` first)", file=str(path))
    df = pl.read_parquet(path)
    _need(df, AUDIT_COLUMNS, str(path))
    for name, dtype in zip(DECISION_COLUMNS, (pl.String, pl.String, pl.Int64)):
        if name not in df.columns:
            df = df.with_columns(pl.lit(None, dtype).alias(name))
    return df.select(*AUDIT_COLUMNS, *DECISION_COLUMNS)


def decision_lines(path: str | Path | None) -> dict[int, str]:
    """The decisions file's physical lines (1 = header), to show a decision's own row; {} when there is none."""
    if path is None or not Path(path).is_file():
        return {}
    text = Path(path).read_text(encoding="utf-8")
    return {i: line for i, line in enumerate(text.splitlines(), start=1)}


# ------------------------------------------------------------------------------------------------------ items

def item_fields() -> tuple[str, ...]:
    """The fields of a page item, in order (items.json: the one list page.js also checks)."""
    return tuple(json.loads(_asset("items.json"))["fields"])


SET_WHEN_SHOWN = {"crops": None, "id": None}   # items.json fields that write_crops and build_page fill in


def item(**values: Any) -> dict[str, Any]:
    """One page item with exactly the fields of items.json (a missing or unknown one is a programming error)."""
    values = {**SET_WHEN_SHOWN, **values}
    fields = item_fields()
    if set(values) != set(fields):
        raise AssertionError(f"page item fields {sorted(values)} are not items.json's {sorted(fields)}")
    return {name: values[name] for name in fields}


def _key(part: str, flight_id: str, object_id: str) -> str:
    return f"{part}/{flight_id}/{object_id}"


def _track_frames(objects: pl.DataFrame) -> dict[str, list[int]]:
    rows = objects.group_by("part", "flight_id", "object_id").agg(pl.col("frame").sort())
    return {_key(p, f, o): list(fr) for p, f, o, fr in rows.iter_rows()}


def _rule_rows(rule: str, action: str, frames: list[int], whole_track: bool) -> list[dict[str, Any]]:
    """Row groups for one audit group: per action the frames it applies to (the page adds the keys, the
    reviewer and the reviewer's reason, and writes one CSV row per frame; null = an empty frame cell).

    An accept/reject with an empty frame applies to every frame where its rule fired on the object (the
    decisions' contract), which is exactly the group: one row. A range removal applies to every frame it
    names, so it lists the flagged frames unless they are the object's whole track.
    """
    what = "fix" if action == "fixed" else "flag"
    groups = [{"frames": [None], "action": "accept", "rule": rule, "value": "", "reason": f"checked: the {what} is right"},
              {"frames": [None], "action": "reject", "rule": rule, "value": "", "reason": f"checked: the {what} is wrong"}]
    if action == "flagged" and rule in RANGE_RULES:
        groups.append({"frames": [None] if whole_track else frames, "action": "remove_range", "rule": "",
                       "value": "", "reason": "checked: the range is wrong"})
    return groups


def audit_items(audit: pl.DataFrame, tracks: Mapping[str, list[int]], lines: Mapping[int, str]) -> list[dict]:
    """One item per (object, rule, action[, decision line]): a rule that fires on many frames is one item."""
    items = []
    keys = ["part", "flight_id", "object_id", "rule", "action", "decision_line"]
    groups = audit.sort([*keys, "frame"], nulls_last=True).group_by(keys, maintain_order=True)
    for (part, flight_id, object_id, rule, action, line), g in groups:
        frames = [int(f) for f in g["frame"]]
        key = _key(part, flight_id, object_id)
        decided = rule.startswith(REVIEW_PREFIX)
        if decided:
            kind = "fix" if action == "fixed" else "decision"
            rows = ([{"text": lines[line], "line": int(line)}] if line is not None and line in lines else [])
        else:
            if rule not in RULE_BY_NAME:
                raise AOTFormatError(f"unknown rule {rule!r}", record=key)
            kind = "fix" if action == "fixed" else "flag"
            rows = _rule_rows(rule, action, frames, sorted(frames) == tracks.get(key))
        changes = [{"frame": int(f), "before": b, "after": a}
                   for f, b, a in zip(g["frame"], g["before"], g["after"])]
        first = g.row(0, named=True)
        evidence = RULE_BY_NAME[rule].description if rule in RULE_BY_NAME else f"decision {rule[len(REVIEW_PREFIX):]}"
        if decided:
            evidence += f" by {first['reviewer']}: {first['reason']}" if first["reviewer"] else ""
            evidence += f" (decisions line {line})" if line is not None else ""
        items.append(item(
            kind=kind, part=part, flight_id=flight_id, object_id=object_id, split=None, rule=rule,
            source="decision" if decided else "rule", check=rule, action=action, field=first["field"],
            frames=frames, changes=changes, evidence=evidence, rank=None, score=None, rows=rows, track=key,
            **{"class": first["class"]}))
    return items


def suspect_items(suspects: pl.DataFrame) -> list[dict]:
    items = []
    for r in suspects.iter_rows(named=True):
        frame = None if r["frame"] is None else int(r["frame"])
        action, value = r["suggested_action"], r["suggested_value"] or ""
        rows = []
        if action in ("accept", "reject"):
            if r["check"] in RULE_BY_NAME:   # accept/reject name a rule; a check that is none has no such row
                rows.append({"frames": [frame], "action": action, "rule": r["check"], "value": value,
                             "reason": f"suspect {r['check']}: confirmed"})
        elif action is not None:
            # one row per suggested value, with the frames it applies to (a whole track's range: one per frame)
            grouped: dict[tuple, list] = {}
            for d in r.get("decisions") or [{"frame": frame, "action": action, "value": r["suggested_value"]}]:
                grouped.setdefault((d["action"], d["value"] or ""), []).append(d["frame"])
            rows += [{"frames": frames, "action": a, "rule": "", "value": v,
                      "reason": f"suspect {r['check']}: confirmed"} for (a, v), frames in grouped.items()]
        key = _key(r["part"], r["flight_id"], r["object_id"])
        items.append(item(
            kind="suspect", part=r["part"], flight_id=r["flight_id"], object_id=r["object_id"], split=r["split"],
            rule="", source=r["source"], check=r["check"], action="suspect", field="",
            frames=[] if frame is None else [frame], changes=[], evidence=r["evidence"], rank=int(r["rank"]),
            score=float(r["score"]), rows=rows, track=key, **{"class": r["class"]}))
    return items


def order_items(items: list[dict]) -> list[dict]:
    """Fixes, then suspects by rank, then flags, then decisions that changed nothing; keys break ties."""
    def key(it):
        first = it["frames"][0] if it["frames"] else -1
        return (KINDS.index(it["kind"]), it["rank"] or 0, it["part"], it["flight_id"], it["object_id"], first,
                it["rule"], it["check"])
    return sorted(items, key=key)


# ------------------------------------------------------------------------------------------------------ crops

def _box(text: str | None) -> tuple[float, float, float, float] | None:
    try:
        x, y, w, h = (float(v) for v in str(text).split(","))
    except ValueError:
        return None
    return x, y, w, h


def _safe(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_-]", "_", text)


def _crop_name(part: str, flight_id: str, frame: int, object_id: str, box: tuple) -> str:
    digest = hashlib.sha1(repr(box).encode()).hexdigest()[:8]
    return f"{_safe(part)}_{_safe(flight_id)[:16]}_{frame:06d}_{_safe(object_id)}_{digest}.png"


def _crop_frame(item: dict, tracks: Mapping[str, list[int]]) -> int | None:
    """The frame shown: the item's first, or the middle of the track for a whole-track suspect."""
    if item["frames"]:
        return item["frames"][0]
    track = tracks.get(item["track"])
    return track[len(track) // 2] if track else None


def _crop_requests(item: dict, frame: int, box_of: Mapping[tuple, tuple]) -> list[tuple[str, tuple | None]]:
    change = next((c for c in item["changes"] if c["frame"] == frame), None)
    if item["field"] == "bb" and change and change["before"] != change["after"]:
        return [("before", _box(change["before"])), ("after", _box(change["after"]))]
    return [(f"frame {frame}", box_of.get((item["track"], frame)))]


def write_crops(items: list[dict], objects: pl.DataFrame, frames: pl.DataFrame, raw_root: str | Path,
                crops_dir: Path) -> dict[str, int]:
    """Sets each item's ``crops`` (label, relative src or null, note) and writes the PNGs (one per distinct
    object-frame-box); a missing image or box is said on the page, never dropped."""
    tracks = _track_frames(objects)
    box_of = {(_key(p, f, o), fr): (x, y, w, h) for p, f, o, fr, x, y, w, h in
              objects.select("part", "flight_id", "object_id", "frame", "x", "y", "w", "h").iter_rows()}
    time_of = {(p, f, fr): t for p, f, fr, t in frames.select("part", "flight_id", "frame", "time_ns").iter_rows()}
    crops_dir.mkdir(parents=True, exist_ok=True)
    written, missing, cache = 0, 0, {}
    for item in items:
        item["crops"] = []
        frame = _crop_frame(item, tracks)
        if frame is None:
            item["crops"].append({"label": "no frame", "src": None, "note": "the object has no labelled frame"})
            missing += 1
            continue
        for label, box in _crop_requests(item, frame, box_of):
            t = time_of.get((item["part"], item["flight_id"], frame))
            key = image_key(item["part"], item["flight_id"], t) if t is not None else None
            if box is None or key is None:
                note = "no box for this frame" if box is None else "frame not in frames.parquet"
                item["crops"].append({"label": label, "src": None, "note": note})
                missing += 1
                continue
            name = _crop_name(item["part"], item["flight_id"], frame, item["object_id"], box)
            if name not in cache:
                path = Path(raw_root) / key
                image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE) if path.is_file() else None
                if image is None:
                    cache[name] = f"image missing: {key}"
                else:
                    ok, png = cv2.imencode(".png", _crop(image, *box))
                    if not ok:
                        raise OSError(f"could not encode the crop {name}")
                    write_bytes_atomic(crops_dir / name, png.tobytes())
                    written += 1
                    cache[name] = None
            note = cache[name]
            missing += note is not None
            item["crops"].append({"label": label, "src": None if note else f"crops/{name}", "note": note})
    return {"crops": written, "crops_missing": missing}


# ------------------------------------------------------------------------------------------------------ page

def _finite(values: pl.Series) -> list[float | None]:
    """NaN as null: JSON has no NaN, and a NaN range is no range."""
    return values.cast(pl.Float64).fill_nan(None).to_list()


def track_data(objects: pl.DataFrame, audit: pl.DataFrame, items: list[dict]) -> dict[str, dict]:
    """Per object of a shown item: frames, raw and fixed range, and the frames a rule or a decision touched."""
    wanted = sorted({it["track"] for it in items})
    df = (objects.with_columns(pl.concat_str("part", "flight_id", "object_id", separator="/").alias("key"))
          .filter(pl.col("key").is_in(wanted)).sort("key", "frame"))
    marks = (audit.with_columns(pl.concat_str("part", "flight_id", "object_id", separator="/").alias("key"),
                                pl.col("rule").str.starts_with(REVIEW_PREFIX).alias("decided"))
             .filter(pl.col("key").is_in(wanted)))
    out = {}
    for (key,), g in df.group_by("key", maintain_order=True):
        m = marks.filter(pl.col("key") == key)
        out[key] = {
            "f": g["frame"].to_list(), "raw": _finite(g["range_m_raw"]), "fixed": _finite(g["range_m"]),
            "ruled": sorted(set(m.filter(~pl.col("decided"))["frame"].to_list())),
            "decided": sorted(set(m.filter(pl.col("decided"))["frame"].to_list())),
        }
    return out


def _asset(name: str) -> str:
    return resources.files("pipeline.review").joinpath(name).read_text(encoding="utf-8")


def _options(items: list[dict]) -> dict[str, list[str]]:
    return {
        "rule": sorted({it["rule"] for it in items if it["rule"]}),
        "class": sorted({it["class"] for it in items if it["class"]}),
        "flight": sorted({f"{it['part']}/{it['flight_id']}" for it in items}),
        "source": sorted({f"{it['source']}/{it['check']}" for it in items}),
    }


def render(data: dict) -> str:
    """The page: the template with the CSS, the script and the data inlined (``</`` escaped inside JSON)."""
    payload = json.dumps(data, sort_keys=True, ensure_ascii=True, separators=(",", ":")).replace("</", "<\\/")
    page = _asset("page.html")
    for slot, text in (("/*CSS*/", _asset("page.css")), ("/*JS*/", _asset("page.js")), ("/*DATA*/", payload),
                       ("<!--SUMMARY-->", html.escape(data["summary"]))):
        if slot not in page:
            raise AssertionError(f"page.html lacks the slot {slot}")
        page = page.replace(slot, text, 1)
    return page


def build_page(audit: pl.DataFrame, suspects: pl.DataFrame | None, objects: pl.DataFrame, frames: pl.DataFrame,
               raw_root: str | Path, out: str | Path, opts: ReviewOptions | None = None,
               decisions: str | Path | None = None) -> dict[str, int]:
    """Writes ``out/index.html`` and ``out/crops/``; returns the counts (items shown and left out, crops)."""
    opts = opts or ReviewOptions()
    out = Path(out)
    tracks = _track_frames(objects)
    items = audit_items(audit, tracks, decision_lines(decisions))
    if suspects is not None:
        items += suspect_items(suspects)
    items = order_items(items)
    shown, left_out = items[:opts.max_items], len(items) - min(len(items), opts.max_items)
    for i, item in enumerate(shown):
        item["id"] = i
    if (out / "crops").exists():
        shutil.rmtree(out / "crops")   # the folder is this function's: stale crops must not survive a rebuild
    counts = write_crops(shown, objects, frames, raw_root, out / "crops")
    by_kind = {k: sum(it["kind"] == k for it in items) for k in KINDS}
    summary = (f"{len(items)} items ({', '.join(f'{n} {k}' for k, n in by_kind.items())}); {len(shown)} shown"
               + (f", {left_out} left out (review.max_items = {opts.max_items}; fixes first, then suspects by rank)"
                  if left_out else ""))
    data = {"header": list(DECISION_HEADER), "fields": list(item_fields()), "items": shown,
            "tracks": track_data(objects, audit, shown),
            "options": _options(shown), "summary": summary, "left_out": left_out, "total": len(items)}
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / "index.html", render(data))
    return {"items": len(items), "shown": len(shown), "left_out": left_out, **counts}
