"""The model-free checks of the suspects queue: labels that break physics or their own track.

Each check takes the prepared objects (``prepare_objects(...).objects``: the curated objects sorted by track and
frame, with ``track``, ``focal_px``, ``clipped`` and ``rules``) and returns suspect rows (``CHECK_COLUMNS``) with a
``ratio``: how many times past the check's threshold the evidence lies (>= 1 for every row returned). The queue
(pipeline.review.suspects) turns the ratio into the score. Everything is vectorised polars (5 M objects in seconds).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, NamedTuple

import polars as pl

from pipeline.aot.classes import CLASSES
from pipeline.aot.facts import AOT_HFOV_DEG   # AOT's camera: 2448 px over 67.8 degrees
from pipeline.core.errors import AOTFormatError

TRACK = ["part", "flight_id", "object_id"]
# The rows every check returns (keyed by track; ``with_names`` adds part, flight_id, object_id, split); ``ratio``
# >= 1 (past the threshold), turned into ``score`` by the queue.
CHECK_COLUMNS = ["track", "frame", "class", "source", "check", "ratio", "evidence", "suggested_action",
                 "suggested_value", "decisions"]
SUSPECT_COLUMNS = ["part", "flight_id", "frame", "object_id", "class", "split", "source", "check", "ratio",
                   "evidence", "suggested_action", "suggested_value", "decisions"]
# A row's suggested decisions, one per frame it would change (frame null: the whole track); most rows have one,
# equal to (frame, suggested_action, suggested_value). A whole track's range or a stretch needs one per frame.
DECISION = pl.Struct({"frame": pl.Int64, "action": pl.String, "value": pl.String})
ROW_SCHEMA = {"part": pl.String, "flight_id": pl.String, "frame": pl.Int64, "object_id": pl.String,
              "class": pl.String, "split": pl.String, "source": pl.String, "check": pl.String, "ratio": pl.Float64,
              "evidence": pl.String, "suggested_action": pl.String, "suggested_value": pl.String,
              "decisions": pl.List(DECISION)}
CHECK_SCHEMA = {"track": pl.UInt32, **{c: ROW_SCHEMA[c] for c in CHECK_COLUMNS[1:]}}
MAD_TO_SIGMA = 1.4826        # MAD of a normal sample x this = its standard deviation


@dataclass(frozen=True)
class PhysicsOptions:
    """The model-free thresholds (params.yaml ``suspects``; documented there and in docs/REVIEW.md)."""
    size_min_factor: float = 2.0
    size_min_z: float = 4.0
    size_min_objects: int = 20
    box_max_rate_deg_s: float = 20.0
    box_object_speed_mps: float = 100.0
    box_noise_px: float = 8.0
    range_window: int = 3
    range_min_factor: float = 1.5
    range_max_rate_mps: float = 100.0
    range_noise_m: float = 5.0


class Labels(NamedTuple):
    """The prepared labels: ``objects`` (one row per object-frame, sorted by track and frame), ``tracks``
    (track -> part, flight_id, object_id, split) and ``frames`` (every curated frame, empty ones included: key,
    part, flight_id, frame, time_ns, split, and ``flight``, the code the objects carry, null for a flight without
    objects)."""
    objects: pl.DataFrame
    tracks: pl.DataFrame
    frames: pl.DataFrame | None = None


def with_names(rows: pl.DataFrame, tracks: pl.DataFrame) -> pl.DataFrame:
    """Check rows (keyed by ``track``) -> the queue's columns (part, flight_id, object_id, split by name)."""
    return rows.join(tracks, on="track", how="left").select(SUSPECT_COLUMNS).cast(ROW_SCHEMA)


def camera_hfov_deg(hfov_deg: float | None, download: Mapping[str, Any]) -> float:
    """The horizontal field of view the focal length comes from: ``hfov_deg`` when given, else the data's camera
    (the synthetic source's ``hfov_deg``, AOT's 67.8 degrees for s3/local copies of the real dataset)."""
    if hfov_deg is not None:
        return float(hfov_deg)
    if download.get("source") == "synthetic":
        return float((download.get("synthetic") or {}).get("hfov_deg", AOT_HFOV_DEG))
    return AOT_HFOV_DEG


def focal_px(width: pl.Expr, hfov_deg: float) -> pl.Expr:
    """Pinhole focal length in pixels of a frame ``width`` px wide over ``hfov_deg``."""
    return (width / 2) / math.tan(math.radians(hfov_deg) / 2)


def frame_key() -> pl.Expr:
    """The sample key ``<part>_<flight_id>_<frame:06d>`` (pipeline.aot.sample_key) as an expression."""
    return pl.format("{}_{}_{}", "part", "flight_id", pl.col("frame").cast(pl.String).str.zfill(6))


def prepare_objects(objects: pl.DataFrame | pl.LazyFrame, frames: pl.DataFrame | pl.LazyFrame,
                    splits: pl.DataFrame, fixes: pl.DataFrame | pl.LazyFrame, hfov_deg: float, *,
                    file: str = "data/curated/objects.parquet") -> Labels:
    """The curated objects as the checks read them, sorted by track and frame: ``track`` (an int id of (part,
    flight_id, object_id); ``tracks(obj)`` gives the names back), ``class`` (an Enum of pipeline.aot.CLASSES),
    frame, time_ns, the box, range_m, placeholder_box, ``focal_px`` (from the frame's width), ``clipped`` (the rule
    ``box_clipped`` fired: the box is cut by the border, its size is no range cue) and ``rules`` (the rules fired on
    that object-frame, comma-separated, or null). The string keys are encoded once (small lookup tables), so 5 M
    objects fit in a few hundred MB; ``split`` (null for a flight not in splits.csv) lives in the track table."""
    if not 0.5 <= hfov_deg <= 179.0:
        raise AOTFormatError(f"hfov_deg {hfov_deg}: must lie in [0.5, 179] degrees", file="params.yaml",
                             record="suspects.hfov_deg")
    lf = objects.lazy().select("part", "flight_id", "frame", "time_ns", "object_id", "class", "x", "y", "w", "h",
                               "range_m", "placeholder_box")
    # Enums with sorted categories: 4-byte codes whose order is the names' order (no joins on strings at 5 M rows).
    enums = {c: pl.Enum(lf.select(pl.col(c).unique().sort()).collect()[c].to_list())
             for c in ("part", "flight_id", "object_id")}

    def encoded(table: pl.LazyFrame, names: tuple[str, ...]) -> pl.LazyFrame:
        # strict=False: a frame or audit row of a flight without objects has no code, and is not needed
        return table.with_columns(pl.col(c).cast(enums[c], strict=False) for c in names).drop_nulls(list(names))

    try:
        work = encoded(lf, ("part", "flight_id", "object_id")).with_columns(
            pl.col("class").cast(pl.Enum(CLASSES))).collect(engine="streaming")
    except pl.exceptions.InvalidOperationError as exc:
        raise AOTFormatError(f"a class outside {', '.join(CLASSES)}: {str(exc).splitlines()[0]}", file=file) from None
    key = ["part", "flight_id", "frame"]
    widths = (encoded(frames.lazy().select(*key, "width"), ("part", "flight_id")).unique(key, keep="first")
              .collect(engine="streaming"))
    fired = (encoded(fixes.lazy().select(*key, "object_id", "rule"), ("part", "flight_id", "object_id"))
             .group_by(*key, "object_id")
             .agg(pl.col("rule").unique().sort().str.join(",").alias("rules"),
                  (pl.col("rule") == "box_clipped").any().alias("clipped")).collect())
    # One uint64 per frame / object-frame (when it fits) makes the two lookups single-column integer joins.
    sizes = {c: len(enums[c].categories) for c in TRACK}
    frame_code = _code(work, ["part", "flight_id"], sizes)
    object_code = _code(work, ["part", "flight_id", "object_id"], sizes)
    fkey, okey = (["_f"], ["_o"]) if frame_code is not None else (key, [*key, "object_id"])
    if frame_code is not None:
        work = work.with_columns(frame_code.alias("_f"), object_code.alias("_o"))
        widths = widths.select(frame_code.alias("_f"), "width")
        fired = fired.select(object_code.alias("_o"), "rules", "clipped")
    work = _lookup(_lookup(work, widths, fkey), fired, okey).with_columns(pl.col("clipped").fill_null(False))
    work = work.drop("_f", "_o", strict=False)
    work = work.sort(_track_order(work, [len(enums[c].categories) for c in TRACK]))
    missing = work.filter(pl.col("width").is_null())
    if missing.height:
        row = missing.row(0, named=True)
        raise AOTFormatError(f"object of a frame not in frames.parquet: {row['part']}/{row['flight_id']} frame "
                             f"{row['frame']} {row['object_id']}", file=file)
    new_track = pl.any_horizontal(pl.col(c).ne(pl.col(c).shift()) for c in TRACK).fill_null(True)
    new_flight = pl.any_horizontal(pl.col(c).ne(pl.col(c).shift()) for c in TRACK[:2]).fill_null(True)
    work = work.with_columns((new_track.cum_sum() - 1).cast(pl.UInt32).alias("track"),
                             (new_flight.cum_sum() - 1).cast(pl.UInt32).alias("flight"),
                             focal_px(pl.col("width"), hfov_deg).alias("focal_px")).drop("width")
    names = (work.select("track", *TRACK).unique("track", keep="first").sort("track")
             .with_columns(pl.col(c).cast(pl.String) for c in TRACK)
             .join(splits.select("part", "flight_id", "split"), on=["part", "flight_id"], how="left")
             .select("track", *TRACK, "split").sort("track"))
    flights = (work.select("flight", "part", "flight_id").unique("flight", keep="first")
               .with_columns(pl.col(c).cast(pl.String) for c in TRACK[:2]))
    curated = (frames.lazy().select(*key, "time_ns").unique(key, keep="first").collect()
               .with_columns(pl.col(c).cast(pl.String) for c in TRACK[:2])
               .join(flights, on=["part", "flight_id"], how="left")
               .join(splits.select("part", "flight_id", "split"), on=["part", "flight_id"], how="left")
               .with_columns(frame_key().alias("key")).sort(*key)
               .select("key", *key, "time_ns", "split", "flight"))
    return Labels(work.drop(TRACK), names, curated)


def _code(work: pl.DataFrame, names: list[str], sizes: dict[str, int]) -> pl.Expr | None:
    """(names..., frame) as one uint64 (frame >= 0 below 2**31), or None when it could not fit in 63 bits."""
    span = 2**31
    if math.prod(sizes[c] for c in names) * span >= 2**63 or (work.height and not (
            0 <= work["frame"].min() and work["frame"].max() < span)):
        return None
    code = pl.lit(0, pl.UInt64)
    for c in names:
        code = code * sizes[c] + pl.col(c).to_physical().cast(pl.UInt64)
    return code * span + pl.col("frame").cast(pl.UInt64)


def _lookup(work: pl.DataFrame, table: pl.DataFrame, on: list[str]) -> pl.DataFrame:
    """``work`` with ``table``'s other columns, looked up by ``on`` (unique in ``table``; null where absent). Only
    the key columns go through the join, so the wide table is not copied."""
    found = work.select(on).join(table, on=on, how="left", maintain_order="left")
    return work.with_columns(found.drop(on))


def _track_order(work: pl.DataFrame, sizes: list[int]) -> pl.Expr | list[str]:
    """Sort key of (part, flight_id, object_id, frame) as one uint64 when it fits: a multi-column sort of 5 M rows
    row-encodes them and takes twice the memory."""
    low, high = work["frame"].min(), work["frame"].max()
    span = (high - low + 1) if work.height else 1
    if work.height and low >= 0 and math.prod(sizes) * span < 2**63:
        code = pl.lit(0, pl.UInt64)
        for c, size in zip(TRACK, sizes):
            code = code * size + pl.col(c).to_physical().cast(pl.UInt64)
        return code * span + (pl.col("frame") - low).cast(pl.UInt64)
    return [*TRACK, "frame"]


def _num(expr: pl.Expr | str, decimals: int = 1) -> pl.Expr:
    expr = pl.col(expr) if isinstance(expr, str) else expr
    return expr.round(decimals).cast(pl.String)


def _box(x: pl.Expr, y: pl.Expr, w: pl.Expr, h: pl.Expr) -> pl.Expr:
    """A decision's box value ``x y w h`` (px, two decimals)."""
    return pl.concat_str([_num(v, 2) for v in (x, y, w, h)], separator=" ")


def _rules_note() -> pl.Expr:
    return pl.when(pl.col("rules").is_not_null()).then(pl.format("; rules fired: {}", "rules")).otherwise(pl.lit(""))


def one_decision() -> pl.Expr:
    """The decisions of a row that suggests one: [(frame, suggested_action, suggested_value)] (none without an
    action)."""
    one = pl.concat_list(pl.struct(pl.col("frame").cast(pl.Int64), pl.col("suggested_action").alias("action"),
                                   pl.col("suggested_value").alias("value")))
    return pl.when(pl.col("suggested_action").is_not_null()).then(one).otherwise(pl.lit([], pl.List(DECISION)))


def finish_rows(df: pl.DataFrame, check: str, source: str = "physics") -> pl.DataFrame:
    """A check's rows in CHECK_COLUMNS (``decisions`` from the suggestion where the check gave none)."""
    df = df.with_columns(pl.lit(source).alias("source"), pl.lit(check).alias("check"))
    if "decisions" not in df.columns:
        df = df.with_columns(pl.col("suggested_value").cast(pl.String), pl.col("frame").cast(pl.Int64))
        df = df.with_columns(one_decision().alias("decisions"))
    return df.select(CHECK_COLUMNS).cast(CHECK_SCHEMA)



def size_vs_range(obj: pl.DataFrame, opts: PhysicsOptions) -> pl.DataFrame:
    """Implied size = range_m x max(w, h) / focal_px against the class's robust median in log space.

    Suspect when both |log(size / median)| >= log(size_min_factor) and the robust z (MAD x 1.4826) >= size_min_z;
    ratio = the smaller of the two excesses. Placeholder boxes (their size says nothing), clipped boxes, null
    ranges and classes with fewer than size_min_objects such labels are left out. The suggestion: when the box
    agrees with its track's neighbours the range is the odd one (set_range to the range the class median size
    implies), otherwise the box (set_box scaled about its centre to the class median size)."""
    base = (obj.filter(pl.col("range_m").is_not_null() & (pl.col("range_m") > 0) & ~pl.col("placeholder_box")
                       & ~pl.col("clipped") & (pl.col("w") > 0) & (pl.col("h") > 0))
            .with_columns(pl.max_horizontal("w", "h").alias("side"))
            .with_columns((pl.col("range_m") * pl.col("side") / pl.col("focal_px")).log().alias("log_size"),
                          pl.col("side").rolling_median(window_size=5, center=True, min_samples=1)
                          .over("track").alias("track_side")))
    stats = base.group_by("class").agg(pl.len().alias("n"), pl.col("log_size").median().alias("med"))
    base = base.join(stats, on="class")
    mad = base.group_by("class").agg((pl.col("log_size") - pl.col("med")).abs().median().alias("mad"))
    dev = (pl.col("log_size") - pl.col("med")).abs()
    sigma = pl.max_horizontal(pl.col("mad") * MAD_TO_SIGMA, pl.lit(1e-9))
    out = (base.join(mad, on="class")
           .filter(pl.col("n") >= opts.size_min_objects)
           .with_columns(dev.alias("dev"), (dev / sigma).alias("z"))
           .with_columns(pl.min_horizontal(pl.col("z") / opts.size_min_z,
                                           pl.col("dev") / math.log(opts.size_min_factor)).alias("ratio"))
           .filter(pl.col("ratio") >= 1))
    median_m = pl.col("med").exp()
    k = (pl.col("med") - pl.col("log_size")).exp()          # the box scale that gives the class median size
    box_ok = (pl.col("side") / pl.col("track_side")).log().abs() < math.log(1.5)
    cx, cy = pl.col("x") + pl.col("w") / 2, pl.col("y") + pl.col("h") / 2
    return finish_rows(out.with_columns(
        pl.format("implied size {} m (range {} m x {} px / focal {} px) vs {} median {} m: {}x, robust z {} "
                  "(n={}); box {} px vs its track's {} px{}",
                  _num(pl.col("log_size").exp(), 2), _num("range_m"), _num("side"), _num("focal_px"), "class",
                  _num(median_m, 2), _num((pl.col("log_size") - pl.col("med")).exp(), 2), _num("z"), "n",
                  _num("side"), _num("track_side"), _rules_note()).alias("evidence"),
        pl.when(box_ok).then(pl.lit("set_range")).otherwise(pl.lit("set_box")).alias("suggested_action"),
        pl.when(box_ok).then(_num(pl.col("range_m") * k))
        .otherwise(_box(cx - pl.col("w") * k / 2, cy - pl.col("h") * k / 2, pl.col("w") * k, pl.col("h") * k))
        .alias("suggested_value")), "size_vs_range")


def class_change(obj: pl.DataFrame, opts: PhysicsOptions) -> pl.DataFrame:
    """A track whose class changes: each frame of a minority class, ratio = majority frames / its class's frames
    (the majority is the class with most frames, ties to the first name); the suggestion is the majority class."""
    # Only the tracks that change class (usually none) go through the joins below.
    mixed = obj.group_by("track").agg(pl.col("class").n_unique().alias("k")).filter(pl.col("k") > 1)["track"]
    obj = obj.filter(pl.col("track").is_in(mixed.implode())).select("track", "frame", "class", "rules")
    counts = obj.group_by("track", "class").agg(pl.len().alias("n_class"))
    major = (counts.sort(["track", "n_class", "class"], descending=[False, True, False])
             .group_by("track", maintain_order=True).first()
             .select("track", pl.col("class").alias("major"), pl.col("n_class").alias("n_major")))
    total = counts.group_by("track").agg(pl.col("n_class").sum().alias("n_track"))
    out = (obj.join(counts, on=["track", "class"]).join(major, on="track").join(total, on="track")
           .filter(pl.col("class") != pl.col("major"))
           .with_columns((pl.col("n_major") / pl.col("n_class")).alias("ratio")))
    return finish_rows(out.with_columns(
        pl.format("the track is {} in {} of {} frames; this frame says {} ({} frames){}", "major",
                  "n_major", "n_track", "class", "n_class", _rules_note()).alias("evidence"),
        pl.lit("set_class").alias("suggested_action"), pl.col("major").cast(pl.String).alias("suggested_value")),
        "class_change")


def box_jump(obj: pl.DataFrame, opts: PhysicsOptions) -> pl.DataFrame:
    """Box centre moves faster than the object can, between consecutive labelled frames of a track.

    Allowed displacement = focal_px x (box_max_rate_deg_s in rad/s + box_object_speed_mps / range, the range term
    when both frames have one) x dt + box_noise_px, dt from time_ns. ratio = displacement / allowed. A frame
    reached and left too fast is a spike (ratio the smaller of the two steps; suggestion: set_box to the box
    interpolated in time between its neighbours); any other step too fast marks the frame it lands on (a track
    that continues elsewhere: an identity switch; suggestion: drop_object for that frame)."""
    prev = lambda c: pl.col(c).shift(1).over("track")      # noqa: E731
    nxt = lambda c: pl.col(c).shift(-1).over("track")      # noqa: E731
    cx, cy = pl.col("x") + pl.col("w") / 2, pl.col("y") + pl.col("h") / 2
    rate = math.radians(opts.box_max_rate_deg_s) + pl.when(
        pl.col("range_pair") > 0).then(opts.box_object_speed_mps / pl.col("range_pair")).otherwise(0.0)
    df = (obj.select("track", "frame", "time_ns", "class", "x", "y", "w", "h", "range_m", "focal_px", "rules")
          .with_columns(cx.alias("cx"), cy.alias("cy"))
          .with_columns(((pl.col("time_ns") - prev("time_ns")) / 1e9).clip(lower_bound=0).alias("dt"),
                        ((pl.col("cx") - prev("cx")) ** 2 + (pl.col("cy") - prev("cy")) ** 2).sqrt().alias("disp"),
                        pl.min_horizontal("range_m", prev("range_m")).alias("range_pair"))
          .with_columns((pl.col("focal_px") * rate * pl.col("dt") + opts.box_noise_px).alias("allowed"))
          .with_columns((pl.col("disp") / pl.col("allowed")).alias("ratio_in"))
          .with_columns(nxt("ratio_in").alias("ratio_out"))
          .with_columns(((pl.col("ratio_in") >= 1) & (pl.col("ratio_out") >= 1)).fill_null(False).alias("spike"))
          .with_columns(prev("spike").fill_null(False).alias("after_spike")))
    t0, t1, t2 = prev("time_ns"), pl.col("time_ns"), nxt("time_ns")
    a = ((t1 - t0) / (t2 - t0)).fill_nan(0.5)
    lerp = lambda c: prev(c) + (nxt(c) - prev(c)) * a     # noqa: E731
    df = df.with_columns(prev("cx").alias("pcx"), prev("cy").alias("pcy"),
                         *[pl.when(pl.col("spike")).then(lerp(c)).alias(f"i{c}") for c in ("x", "y", "w", "h")])
    spikes = df.filter(pl.col("spike")).with_columns(
        pl.min_horizontal("ratio_in", "ratio_out").alias("ratio"),
        pl.format("box centre ({}, {}) px jumps {} px from ({}, {}) in {} s and back ({}x and {}x the {} px "
                  "allowed){}", _num("cx"), _num("cy"), _num("disp"), _num("pcx"), _num("pcy"), _num("dt", 3),
                  _num("ratio_in"), _num("ratio_out"), _num("allowed"), _rules_note()).alias("evidence"),
        pl.lit("set_box").alias("suggested_action"),
        _box(pl.col("ix"), pl.col("iy"), pl.col("iw"), pl.col("ih")).alias("suggested_value"))
    steps = df.filter((pl.col("ratio_in") >= 1) & ~pl.col("spike") & ~pl.col("after_spike")).with_columns(
        pl.col("ratio_in").alias("ratio"),
        pl.format("box centre moves {} px from ({}, {}) to ({}, {}) in {} s ({}x the {} px allowed) and stays{}",
                  _num("disp"), _num("pcx"), _num("pcy"), _num("cx"), _num("cy"), _num("dt", 3), _num("ratio_in"),
                  _num("allowed"), _rules_note()).alias("evidence"),
        pl.lit("drop_object").alias("suggested_action"), pl.lit(None, pl.String).alias("suggested_value"))
    return finish_rows(pl.concat([spikes, steps]), "box_jump")


def range_outlier(obj: pl.DataFrame, opts: PhysicsOptions) -> pl.DataFrame:
    """A range far from the rolling median of its track (the frame and range_window ranged frames each side, in
    log space; frames without a full window, near a track's ends, are not judged).

    ratio = the smaller of |log(range / median)| / log(range_min_factor) and |range - median| / (range_max_rate_mps
    x half the window's time span + range_noise_m): a closest approach (a smooth V) stays within what the object
    can fly, a spike does not. The suggestion: set_range to the median."""
    k = opts.range_window
    ranged = obj.filter(pl.col("range_m").is_not_null() & (pl.col("range_m") > 0))
    half_span = (pl.col("time_ns").shift(-k).over("track") - pl.col("time_ns").shift(k).over("track")) / 2e9
    df = (ranged.with_columns(pl.col("range_m").log().alias("lr"))
          .with_columns(pl.col("lr").rolling_median(window_size=2 * k + 1, center=True).over("track").alias("med"),
                        half_span.alias("half_span"))
          .filter(pl.col("med").is_not_null() & pl.col("half_span").is_not_null())
          .with_columns(pl.col("med").exp().alias("ref"))
          .with_columns((opts.range_max_rate_mps * pl.col("half_span") + opts.range_noise_m).alias("allowed_m"))
          .with_columns(pl.min_horizontal((pl.col("lr") - pl.col("med")).abs() / math.log(opts.range_min_factor),
                                          (pl.col("range_m") - pl.col("ref")).abs() / pl.col("allowed_m"))
                        .alias("ratio"))
          .filter(pl.col("ratio") >= 1))
    return finish_rows(df.with_columns(
        pl.format("range {} m vs {} m, the median of its track's {} ranged frames around it ({}x; {} m off, {} m "
                  "possible in {} s){}", _num("range_m"), _num("ref"), pl.lit(2 * k + 1), _num(pl.col("range_m")
                  / pl.col("ref"), 2), _num((pl.col("range_m") - pl.col("ref")).abs()), _num("allowed_m"),
                  _num("half_span", 2), _rules_note()).alias("evidence"),
        pl.lit("set_range").alias("suggested_action"), _num("ref").alias("suggested_value")), "range_outlier")


PHYSICS_CHECKS = {"size_vs_range": size_vs_range, "class_change": class_change, "box_jump": box_jump,
                  "range_outlier": range_outlier}
