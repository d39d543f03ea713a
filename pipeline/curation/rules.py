"""Every label rule in one place: what is fixed (the paper's rule) and what is only flagged for a reviewer.

- ``range_below_min`` (fixed): a range below ``min_range_m`` (10 m in the paper) is a mislabel; the range becomes
  null, box and class stay (they still train the detector). ``range_m_raw`` keeps the value.
- ``range_jump`` (flagged): between two consecutive labelled frames of one object (both with a raw range), the
  range changes faster than an aircraft can close: ``|dr| > max_range_rate_mps * dt + range_noise_m``, with
  ``dt`` from the timestamps (so frame gaps are allowed for). ``before``/``after`` hold the two ranges.
- ``box_clipped`` (flagged): the box touches the image border (within ``clip_margin_px``): the object is
  probably cut off, so the box understates it. ``before`` = ``after`` = the box ``x,y,w,h``.

Audit rows: one per (object, rule) that fires: part, flight_id, frame, object_id, class, rule, action, field,
before, after. Flagged rows change nothing.
"""

from __future__ import annotations

from dataclasses import dataclass

import polars as pl
import pyarrow as pa

from pipeline.curation.tables import CURATED_OBJECTS, LABEL_FIXES, conform


@dataclass(frozen=True)
class Rule:
    name: str
    action: str  # fixed | flagged
    field: str
    description: str


RULES = (
    Rule("range_below_min", "fixed", "range_m", "range below min_range_m: range removed, box and class kept"),
    Rule("range_jump", "flagged", "range_m", "range changes faster than max_range_rate_mps between labelled frames"),
    Rule("box_clipped", "flagged", "bb", "box touches the image border"),
)
RULE_BY_NAME = {r.name: r for r in RULES}
NULL = "null"


def fmt(value: float | None) -> str:
    """Numbers in the audit table: Python's shortest round-trip repr, so before/after are exact."""
    return NULL if value is None else repr(float(value))


def fmt_box(x: float, y: float, w: float, h: float) -> str:
    return ",".join(fmt(v) for v in (x, y, w, h))


def _audit(df: pl.DataFrame, rule: Rule, before: list[str], after: list[str]) -> pl.DataFrame:
    return pl.DataFrame({
        "part": df["part"], "flight_id": df["flight_id"], "frame": df["frame"], "object_id": df["object_id"],
        "class": df["class"], "rule": [rule.name] * df.height, "action": [rule.action] * df.height,
        "field": [rule.field] * df.height, "before": before, "after": after,
    }, schema={"part": pl.String, "flight_id": pl.String, "frame": pl.Int64, "object_id": pl.String,
               "class": pl.String, "rule": pl.String, "action": pl.String, "field": pl.String,
               "before": pl.String, "after": pl.String})


def strip_short_ranges(objects: pl.DataFrame, min_range_m: float) -> tuple[pl.DataFrame, pl.DataFrame]:
    """The paper's fix. ``objects`` has ``range_m_raw``; returns (objects with range_m fixed, audit rows)."""
    short = pl.col("range_m_raw").is_not_null() & (pl.col("range_m_raw") < min_range_m)
    fixed = objects.with_columns(pl.when(short).then(None).otherwise(pl.col("range_m")).alias("range_m"))
    hits = objects.filter(short)
    rule = RULE_BY_NAME["range_below_min"]
    return fixed, _audit(hits, rule, [fmt(v) for v in hits["range_m_raw"].to_list()], [NULL] * hits.height)


def flag_range_jumps(objects: pl.DataFrame, max_range_rate_mps: float, range_noise_m: float) -> pl.DataFrame:
    obj = ["part", "flight_id", "object_id"]
    known = (objects.filter(pl.col("range_m_raw").is_not_null())
             .sort([*obj, "frame"])
             .with_columns(pl.col("range_m_raw").shift(1).over(obj).alias("prev_range"),
                           pl.col("time_ns").shift(1).over(obj).alias("prev_time")))
    dt = (pl.col("time_ns") - pl.col("prev_time")).cast(pl.Float64) / 1e9
    hits = known.filter(pl.col("prev_range").is_not_null()
                        & ((pl.col("range_m_raw") - pl.col("prev_range")).abs()
                           > max_range_rate_mps * dt + range_noise_m))
    rule = RULE_BY_NAME["range_jump"]
    return _audit(hits, rule, [fmt(v) for v in hits["prev_range"].to_list()],
                  [fmt(v) for v in hits["range_m_raw"].to_list()])


def flag_clipped_boxes(objects: pl.DataFrame, frames: pl.DataFrame, clip_margin_px: float) -> pl.DataFrame:
    sizes = frames.select("part", "flight_id", "frame", "width", "height")
    m = clip_margin_px
    hits = objects.join(sizes, on=["part", "flight_id", "frame"], how="left").filter(
        (pl.col("x") <= m) | (pl.col("y") <= m)
        | (pl.col("x") + pl.col("w") >= pl.col("width") - m) | (pl.col("y") + pl.col("h") >= pl.col("height") - m))
    boxes = [fmt_box(*b) for b in hits.select("x", "y", "w", "h").iter_rows()]
    return _audit(hits, RULE_BY_NAME["box_clipped"], boxes, boxes)


def apply_rules(
    objects: pa.Table, frames: pa.Table, *, min_range_m: float, max_range_rate_mps: float, range_noise_m: float,
    clip_margin_px: float,
) -> tuple[pa.Table, pa.Table]:
    """Interim objects (+ frames for image sizes) -> (curated objects with ``range_m_raw``, audit table).

    Row order and every column but ``range_m`` are left as they are; the audit is sorted by object then rule.
    """
    df = pl.from_arrow(objects).with_columns(pl.col("range_m").alias("range_m_raw"))
    fr = pl.from_arrow(frames)
    fixed, fixes = strip_short_ranges(df, min_range_m)
    audit = pl.concat([
        fixes,
        flag_range_jumps(df, max_range_rate_mps, range_noise_m),
        flag_clipped_boxes(df, fr, clip_margin_px),
    ]).sort(["part", "flight_id", "frame", "object_id", "rule"])
    return conform(fixed.to_arrow(), CURATED_OBJECTS), conform(audit.to_arrow(), LABEL_FIXES)


def counts_by_rule(audit: pa.Table) -> dict[str, int]:
    """``{rule: rows}`` for every rule (zeros included), for the stage metrics."""
    names = audit.column("rule").to_pylist()
    return {r.name: names.count(r.name) for r in RULES}
