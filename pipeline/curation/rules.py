"""Every label rule in one place: what is fixed (the paper's rule) and what is only flagged for a reviewer.

- ``range_below_min`` (fixed): a range below ``min_range_m`` (10 m in the paper) is a mislabel; the range becomes
  null, box and class stay (they still train the detector). ``range_m_raw`` keeps the value.
- ``range_jump`` (flagged): between two consecutive labelled frames of one object (both with a raw range), the
  range changes faster than an aircraft can close: ``|dr| > max_range_rate_mps * dt + range_noise_m``, with
  ``dt`` from the timestamps (so frame gaps are allowed for). ``before``/``after`` hold the two ranges.
- ``box_clipped`` (flagged): the box touches the image border (within ``clip_margin_px``): the object is
  probably cut off, so the box understates it. ``before`` = ``after`` = the box ``x,y,w,h``.
- ``glitch_run`` (flagged, or fixed with ``glitch_runs: drop_range``): in the real AOT every range below 10 m
  sits inside a run of one object whose range jumps between ~0 m and ~1 km, many steps in a row. The runs are
  found on the object's full range track (ingest's ranges table, pipeline.curation.ranges: the frames that the
  partial-set selection leaves out included, as the run's ~1 km ranges split the encounters) and the verdict
  goes to the ingested rows whose time lies inside a run. Per object,
  the range steps between consecutive labelled frames faster than ``glitch_rate_mps`` (``|dr| / dt``, dt from
  the timestamps) are chained while each is within ``glitch_max_gap_s`` of the previous one; a chain of at
  least ``glitch_min_steps`` such steps is a glitch run, from the frame before its first step to its last. Every
  row of the run is flagged (``before`` = ``after`` = the raw range); ``drop_range`` also removes its ranges
  (box and class kept, ``range_m_raw`` kept, ``after`` = null), like the 10 m rule.
- ``placeholder_box`` (flagged): a box of exactly one of ``placeholder_sizes_px`` (AOT labels most far objects
  with a fixed 6 x 6 or 16 x 16 px box): the ``placeholder_box`` column is true and one audit row says so
  (``before`` = ``after`` = the box). The detector still trains on these boxes; an IoU against them is weak.

Audit rows: one per (object, rule) that fires: part, flight_id, frame, object_id, class, rule, action, field,
before, after. Flagged rows change nothing.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import polars as pl
import pyarrow as pa
import pyarrow.compute as pc

from pipeline.curation.schemas import CURATED_OBJECTS, LABEL_FIXES, conform
from pipeline.core.params import ParamsError, config_from_section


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
    Rule("glitch_run", "flagged", "range_m",
         "inside a run of range steps faster than glitch_rate_mps (fixed: ranges removed with drop_range)"),
    Rule("placeholder_box", "flagged", "bb", "box of a fixed placeholder size (6 x 6 or 16 x 16 px)"),
)
GLITCH_MODES = ("flag", "drop_range")


@dataclass(frozen=True)
class FixLabelsOptions:
    """The ``fix_labels`` section of params.yaml; the defaults are the file's (a test compares them)."""

    min_range_m: float = 10.0
    max_range_rate_mps: float = 100.0
    range_noise_m: float = 5.0
    clip_margin_px: float = 0.5
    glitch_rate_mps: float = 300.0
    glitch_min_steps: int = 20
    glitch_max_gap_s: float = 2.0
    glitch_runs: str = "drop_range"
    placeholder_sizes_px: tuple[tuple[float, float], ...] = ((6.0, 6.0), (16.0, 16.0))
    decisions: str = "review/decisions.csv"  # the reviewers' decisions (pipeline.curation.decisions)

    def __post_init__(self):
        if self.glitch_runs not in GLITCH_MODES:
            raise ParamsError(f"fix_labels.glitch_runs: {self.glitch_runs!r} is not one of {', '.join(GLITCH_MODES)}")
        for name in ("min_range_m", "max_range_rate_mps", "range_noise_m", "clip_margin_px", "glitch_max_gap_s"):
            if getattr(self, name) < 0:
                raise ParamsError(f"fix_labels.{name}: must not be negative (got {getattr(self, name)})")
        if self.glitch_rate_mps <= 0 or self.glitch_min_steps < 1:
            raise ParamsError("fix_labels: glitch_rate_mps must be positive and glitch_min_steps at least 1 "
                              f"(got {self.glitch_rate_mps}, {self.glitch_min_steps})")


def _sizes(value: Any, file: str) -> tuple[tuple[float, float], ...]:
    if value is None:
        return FixLabelsOptions.placeholder_sizes_px
    bad = ParamsError(f"{file}: fix_labels.placeholder_sizes_px: expected a list of [w, h] pairs in px, got {value!r}")
    if not isinstance(value, (list, tuple)):
        raise bad
    out = []
    for pair in value:
        if (not isinstance(pair, (list, tuple)) or len(pair) != 2
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and v > 0 for v in pair)):
            raise bad
        out.append((float(pair[0]), float(pair[1])))
    return tuple(out)


def fix_labels_options(cfg: Mapping[str, Any] | None, file: str = "params.yaml") -> FixLabelsOptions:
    """The section read strictly (unknown keys refused, numbers checked, never truncated)."""
    return config_from_section(FixLabelsOptions, cfg, "fix_labels", file=file,
                               nested={"placeholder_sizes_px": lambda v: _sizes(v, file)})
RULE_BY_NAME = {r.name: r for r in RULES}
NULL = "null"


def fmt(value: float | None) -> str:
    """Numbers in the audit table: Python's shortest round-trip repr, so before/after are exact."""
    return NULL if value is None else repr(float(value))


def fmt_box(x: float, y: float, w: float, h: float) -> str:
    return ",".join(fmt(v) for v in (x, y, w, h))


def fmt_column(values: pl.Series) -> pl.Series:
    """:func:`fmt` of every value, as a column: ``repr`` runs once per distinct value (labels repeat a few
    thousand values over millions of rows), so the result is fmt's exactly without a Python string per row."""
    values = values.cast(pl.Float64)
    distinct = values.drop_nulls().unique().sort()
    zeros = values.filter(values == 0.0).to_numpy()
    if distinct.is_nan().any() or np.signbit(zeros).any():  # NaN never joins equal, -0.0 joins 0.0: plain path
        return pl.Series(values.name, [fmt(v) for v in values.to_list()], dtype=pl.String)
    table = pl.DataFrame({"v": distinct, "s": [fmt(v) for v in distinct.to_list()]},
                         schema={"v": pl.Float64, "s": pl.String})
    out = pl.DataFrame({"v": values}).join(table, on="v", how="left", maintain_order="left")["s"]
    return out.fill_null(NULL).alias(values.name)


def fmt_box_column(df: pl.DataFrame) -> pl.Series:
    """:func:`fmt_box` of every row's ``x, y, w, h``."""
    parts = pl.DataFrame([fmt_column(df[c]).alias(c) for c in ("x", "y", "w", "h")])
    return parts.select(pl.concat_str("x", "y", "w", "h", separator=",").alias("box"))["box"]


def _text(values: list[str] | pl.Series, n: int) -> pl.Series:
    if isinstance(values, pl.Series):
        return values
    return pl.Series(values, dtype=pl.String) if len(values) == n else pl.Series([NULL] * n, dtype=pl.String)


def _audit(df: pl.DataFrame, rule: Rule, before: list[str] | pl.Series, after: list[str] | pl.Series) -> pl.DataFrame:
    """Audit rows for the rows of ``df``; the key columns are taken, the constant ones broadcast."""
    return df.select(
        pl.col("part").cast(pl.String), pl.col("flight_id").cast(pl.String), pl.col("frame").cast(pl.Int64),
        pl.col("object_id").cast(pl.String), pl.col("class").cast(pl.String),
        pl.lit(rule.name, pl.String).alias("rule"), pl.lit(rule.action, pl.String).alias("action"),
        pl.lit(rule.field, pl.String).alias("field"),
        _text(before, df.height).alias("before"), _text(after, df.height).alias("after"),
        pl.lit(None, pl.String).alias("reviewer"), pl.lit(None, pl.String).alias("reason"),
        pl.lit(None, pl.Int64).alias("decision_line"),
    )


def strip_short_ranges(objects: pl.DataFrame, min_range_m: float) -> tuple[pl.DataFrame, pl.DataFrame]:
    """The paper's fix. ``objects`` has ``range_m_raw``; returns (objects with range_m fixed, audit rows)."""
    short = pl.col("range_m_raw").is_not_null() & (pl.col("range_m_raw") < min_range_m)
    fixed = objects.with_columns(pl.when(short).then(None).otherwise(pl.col("range_m")).alias("range_m"))
    hits = objects.filter(short)
    rule = RULE_BY_NAME["range_below_min"]
    return fixed, _audit(hits, rule, fmt_column(hits["range_m_raw"]), pl.repeat(NULL, hits.height, dtype=pl.String,
                                                                                  eager=True))


def flag_range_jumps(objects: pl.DataFrame, max_range_rate_mps: float, range_noise_m: float) -> pl.DataFrame:
    obj = ["part", "flight_id", "object_id"]
    known = (objects.lazy().filter(pl.col("range_m_raw").is_not_null())
             .select(*obj, "frame", "class", "time_ns", "range_m_raw")   # only what it reads: the sort copies
             .sort([*obj, "frame"])
             .with_columns(pl.col("range_m_raw").shift(1).over(obj).alias("prev_range"),
                           pl.col("time_ns").shift(1).over(obj).alias("prev_time")))
    dt = (pl.col("time_ns") - pl.col("prev_time")).cast(pl.Float64) / 1e9
    hits = known.filter(pl.col("prev_range").is_not_null()
                        & ((pl.col("range_m_raw") - pl.col("prev_range")).abs()
                           > max_range_rate_mps * dt + range_noise_m)).collect()
    rule = RULE_BY_NAME["range_jump"]
    return _audit(hits, rule, fmt_column(hits["prev_range"]), fmt_column(hits["range_m_raw"]))


def flag_clipped_boxes(objects: pl.DataFrame, frames: pl.DataFrame, clip_margin_px: float) -> pl.DataFrame:
    sizes = frames.lazy().select("part", "flight_id", "frame", "width", "height")
    m = clip_margin_px
    # Only the columns the rule and its audit read go through the join (a join materialises what it carries).
    hits = (objects.lazy().select("part", "flight_id", "frame", "object_id", "class", "x", "y", "w", "h")
            .join(sizes, on=["part", "flight_id", "frame"], how="left", maintain_order="left").filter(
        (pl.col("x") <= m) | (pl.col("y") <= m)
        | (pl.col("x") + pl.col("w") >= pl.col("width") - m) | (pl.col("y") + pl.col("h") >= pl.col("height") - m))
            .collect())
    boxes = fmt_box_column(hits)
    return _audit(hits, RULE_BY_NAME["box_clipped"], boxes, boxes)


def glitch_runs(objects: pl.DataFrame, rate_mps: float, min_steps: int, max_gap_s: float) -> pl.DataFrame:
    """One row per glitch run: the object's key, the run's first and last time (ns) and its fast steps."""
    obj = ["part", "flight_id", "object_id"]
    steps = (objects.lazy().filter(pl.col("range_m_raw").is_not_null())
             .select(*obj, "frame", "time_ns", "range_m_raw")   # only what it reads: the sort copies
             .sort([*obj, "frame"])
             .with_columns(pl.col("range_m_raw").shift(1).over(obj).alias("prev_range"),
                           pl.col("time_ns").shift(1).over(obj).alias("prev_time")))
    dt = (pl.col("time_ns") - pl.col("prev_time")).cast(pl.Float64) / 1e9
    fast = (steps.filter(pl.col("prev_range").is_not_null() & (dt > 0)
                         & ((pl.col("range_m_raw") - pl.col("prev_range")).abs() > rate_mps * dt))
            .select(*obj, "time_ns", "prev_time").collect())
    gap = (pl.col("time_ns") - pl.col("time_ns").shift(1).over(obj)).cast(pl.Float64) / 1e9
    chained = fast.with_columns((gap.is_null() | (gap > max_gap_s)).cum_sum().over(obj).alias("run"))
    return (chained.group_by(*obj, "run")
            .agg(pl.col("prev_time").min().alias("t_start"), pl.col("time_ns").max().alias("t_end"),
                 pl.len().alias("steps"))
            .filter(pl.col("steps") >= min_steps)
            .with_columns(pl.col(obj).cast(pl.String))   # the keys may come as codes (ranges.read_ranges)
            .sort([*obj, "t_start"]))


def glitch_rows(objects: pl.DataFrame, runs: pl.DataFrame) -> pl.Series:
    """Boolean mask over ``objects``: the row lies inside a glitch run of its object."""
    obj = ["part", "flight_id", "object_id"]
    if not runs.height:
        return pl.Series("glitch", [False] * objects.height, dtype=pl.Boolean)
    # Runs sit in few flights: narrow to those on one column before the join on the three string keys.
    inside = (objects.lazy().with_row_index("_row").select("_row", *obj, "time_ns")
              .filter(pl.col("flight_id").is_in(runs["flight_id"].unique().implode()))
              .join(runs.lazy().select(*obj, "t_start", "t_end"), on=obj, how="inner")
              .filter((pl.col("time_ns") >= pl.col("t_start")) & (pl.col("time_ns") <= pl.col("t_end")))
              .collect()["_row"])
    mask = np.zeros(objects.height, dtype=bool)
    mask[inside.to_numpy()] = True
    return pl.Series("glitch", mask)


def mark_glitch_runs(objects: pl.DataFrame, opts: FixLabelsOptions, tracks: pl.DataFrame | None = None
                     ) -> tuple[pl.DataFrame, pl.DataFrame]:
    """(objects, with the runs' ranges removed under ``drop_range``; one audit row per row of a run).

    ``tracks``: the full range tracks (ingest's ranges table, ``range_m`` renamed ``range_m_raw``) the runs are
    detected on; the verdict goes to the rows of ``objects`` whose time lies inside a run. None: ``objects``' own."""
    runs = glitch_runs(objects if tracks is None else tracks, opts.glitch_rate_mps, opts.glitch_min_steps,
                       opts.glitch_max_gap_s)
    mask = glitch_rows(objects, runs)
    hits = objects.filter(mask)
    raw = fmt_column(hits["range_m_raw"])
    rule = RULE_BY_NAME["glitch_run"]
    if opts.glitch_runs == "drop_range":
        objects = objects.with_columns(pl.when(mask).then(None).otherwise(pl.col("range_m")).alias("range_m"))
        return objects, _audit(hits, Rule(rule.name, "fixed", rule.field, rule.description), raw,
                               pl.repeat(NULL, hits.height, dtype=pl.String, eager=True))
    return objects, _audit(hits, rule, raw, raw)


def mark_placeholder_boxes(objects: pl.DataFrame, sizes: tuple[tuple[float, float], ...]
                           ) -> tuple[pl.DataFrame, pl.DataFrame]:
    """(objects with the ``placeholder_box`` column, one audit row per placeholder box)."""
    placeholder = pl.lit(False)
    for w, h in sizes:
        placeholder = placeholder | ((pl.col("w") == w) & (pl.col("h") == h))
    objects = objects.with_columns(placeholder.alias("placeholder_box"))
    hits = objects.filter(pl.col("placeholder_box")).select("part", "flight_id", "frame", "object_id", "class",
                                                            "x", "y", "w", "h")
    boxes = fmt_box_column(hits)
    return objects, _audit(hits, RULE_BY_NAME["placeholder_box"], boxes, boxes)


def apply_rules(objects: pa.Table, frames: pa.Table, opts: FixLabelsOptions | None = None, *,
                ranges: pa.Table | pl.DataFrame | None = None, **overrides: Any) -> tuple[pa.Table, pa.Table]:
    """Interim objects (+ frames for image sizes) -> (curated objects with ``range_m_raw`` and
    ``placeholder_box``, audit table). ``overrides`` replace fields of ``opts`` (tests).

    ``ranges``: ingest's full range tracks (tables.RANGES, frames outside the partial set included; as read by
    pipeline.curation.ranges.read_ranges, keys as codes): glitch runs are detected on them. None: on ``objects`` alone (then a run that the selection cut can go unseen).

    Row order and every column but ``range_m`` are left as they are; the audit is sorted by object then rule.
    """
    opts = FixLabelsOptions(**{**(vars(opts) if opts else {}), **overrides})
    df = pl.from_arrow(objects).with_columns(pl.col("range_m").alias("range_m_raw"))
    fr = pl.from_arrow(frames.select(["part", "flight_id", "frame", "width", "height"]))  # img_name is not read
    fixed, fixes = strip_short_ranges(df, opts.min_range_m)
    if ranges is not None and not isinstance(ranges, pl.DataFrame):
        ranges = pl.from_arrow(ranges)
    tracks = None if ranges is None else ranges.rename({"range_m": "range_m_raw"})
    fixed, glitches = mark_glitch_runs(fixed, opts, tracks)
    fixed, placeholders = mark_placeholder_boxes(fixed, opts.placeholder_sizes_px)
    audit = pl.concat([
        fixes,
        glitches,
        flag_range_jumps(df, opts.max_range_rate_mps, opts.range_noise_m),
        flag_clipped_boxes(df, fr, opts.clip_margin_px),
        placeholders,
    ]).sort(["part", "flight_id", "frame", "object_id", "rule"])
    # Only range_m changes and two columns are added: the other columns are the input's own Arrow buffers
    # (no copy of the whole table back out of polars -- at full size that copy was the stage's peak).
    curated = (objects.set_column(objects.schema.get_field_index("range_m"), "range_m",
                                  fixed["range_m"].to_arrow().cast(pa.float64()))
               .append_column("range_m_raw", objects.column("range_m"))
               .append_column("placeholder_box", fixed["placeholder_box"].to_arrow().cast(pa.bool_())))
    return conform(curated, CURATED_OBJECTS), conform(audit.to_arrow(), LABEL_FIXES)


def counts_by_rule(audit: pa.Table) -> dict[str, int]:
    """``{rule: rows}`` for every rule (zeros included), for the stage metrics."""
    counts = _value_counts(audit.column("rule"))
    return {r.name: counts.get(r.name, 0) for r in RULES}


def counts_by_action(audit: pa.Table) -> dict[str, int]:
    """``{"fixed": rows, "flagged": rows}`` of the rules' rows (glitch_run is either, by ``glitch_runs``); the
    reviewers' ``review:*`` rows are counted by pipeline.curation.decisions."""
    counts = _value_counts(audit.filter(pc.is_in(audit.column("rule"), pa.array([r.name for r in RULES]))
                                        ).column("action"))
    return {a: counts.get(a, 0) for a in ("fixed", "flagged")}


def _value_counts(column: pa.ChunkedArray) -> dict[str, int]:
    """``{value: rows}`` without a Python string per row (the audit can hold millions)."""
    counts = pc.value_counts(column)
    return dict(zip(counts.field("values").to_pylist(), counts.field("counts").to_pylist()))
