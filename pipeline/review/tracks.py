"""The model-free checks that read a whole track, or two tracks of one flight, rather than one label.

Each takes the prepared labels (pipeline.review.physics.prepare_objects) and returns rows of
``physics.CHECK_COLUMNS`` with a ratio >= 1 (how many times past its threshold the evidence lies):

- ``range_stretch``: 1..``stretch_max_frames`` consecutive ranged frames off the line between the frames that
  bracket them, further than the object could fly, while the brackets agree with each other; one row per stretch,
  a ``set_range`` per frame to that line;
- ``track_range``: a whole track's range against what its boxes imply -- scaled (its implied size off its class's
  median) or offset (range = a / side + b with b far from 0); one row per track, a ``set_range`` per frame;
- ``box_outlier``: a box off the interpolation of its track's neighbours, in place or size (the neighbours agree);
- ``placeholder_small``: a placeholder box on an object its neighbours' real boxes (or its range) say is larger;
- ``id_switch``: two tracks of one flight that, from a frame on, each continue where the other was;
- ``id_fragment``: a short track (a frame or two) that sits where another track of the flight has a gap, under
  another class: one frame of the other track labelled with a confused class;
- ``short_track``: a track of a single labelled frame that continues no other track (a spurious box?);
- ``track_gap``: a curated frame inside a track where its label is missing (the object overlooked, or out of
  view: AOT's empty frames look alike; the model check ``detector_overlooked`` tells them apart).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import polars as pl

from pipeline.review.physics import CHECK_SCHEMA, DECISION, Labels, finish_rows


@dataclass(frozen=True)
class TrackOptions:
    """The thresholds of the track checks (params.yaml ``suspects``; documented there and in docs/REVIEW.md)."""
    stretch_max_frames: int = 8
    spike_accel_mps2: float = 50.0
    track_min_frames: int = 6
    track_min_factor: float = 1.5
    track_offset_min_m: float = 60.0
    track_offset_min_z: float = 4.0
    box_shift_factor: float = 0.75
    box_size_factor: float = 1.6
    box_min_side_px: float = 8.0
    box_max_gap_s: float = 2.0
    placeholder_min_factor: float = 2.5
    switch_factor: float = 3.0
    gap_max_s: float = 3.0


def _num(expr, decimals: int = 1) -> pl.Expr:
    """A number for the evidence text ("--" where there is none)."""
    expr = pl.col(expr) if isinstance(expr, str) else expr
    return expr.round(decimals).cast(pl.String).fill_null("--")


def _box_text(x, y, w, h) -> pl.Expr:
    """A decision's box value ``x y w h`` (px, two decimals)."""
    return pl.concat_str([(pl.col(v) if isinstance(v, str) else v).round(2).cast(pl.String) for v in (x, y, w, h)],
                         separator=" ")


def _empty() -> pl.DataFrame:
    return pl.DataFrame(schema=CHECK_SCHEMA)


# ---------------------------------------------------------------------------------------------------- ranges

def range_stretch(labels: Labels, opts: TrackOptions, rate_mps: float = 100.0, noise_m: float = 5.0,
                  min_factor: float = 1.5) -> pl.DataFrame:
    """Stretches of 1..K ranged frames entered and left by steps the object cannot fly (see the module doc).

    A step between consecutive ranged frames is impossible when the range changes by more than ``rate_mps`` x dt +
    ``noise_m``. A stretch is entered by one and left by one of the opposite sign, while the frames that bracket it
    agree with each other; at a track's first or last frames (one bracket), a stretch of up to K frames left (or
    entered) by one impossible step where the rest of the track is longer than 2K frames. ratio = the smaller
    step's excess; the fix is the line between the brackets (or the rest of the track's line, extended).

    A single frame is also off when it bends its track more than an object can turn: ``min_factor`` x off the
    line between its neighbours and further from it than ``spike_accel_mps2`` x dt_before x dt_after / 2 +
    ``noise_m`` (a range whose second derivative stays below that acceleration deviates less), while the
    neighbours agree; ratio = the smaller excess (the larger of this and the steps' ratio)."""
    obj = labels.objects.filter(pl.col("range_m").is_not_null() & (pl.col("range_m") > 0)).select(
        "track", "frame", "time_ns", "class", "range_m", "rules")
    if obj.height < 3:
        return _empty()
    tr = obj["track"].to_numpy().astype(np.int64)
    t = obj["time_ns"].to_numpy().astype(np.float64) / 1e9
    r = obj["range_m"].to_numpy().astype(np.float64)
    n = len(r)
    first = np.r_[True, tr[1:] != tr[:-1]]
    start = np.maximum.accumulate(np.where(first, np.arange(n), 0))        # each row's track start
    last = np.r_[tr[1:] != tr[:-1], True]
    end = np.minimum.accumulate(np.where(last, np.arange(n), n)[::-1])[::-1]   # each row's track end
    # step excess into row i from row i-1 (0 at a track's first row)
    step = np.zeros(n)
    step[1:] = (r[1:] - r[:-1]) / (rate_mps * np.maximum(t[1:] - t[:-1], 0.0) + noise_m)
    step[first] = 0.0
    K = opts.stretch_max_frames
    found: dict[int, tuple[int, float, list[float]]] = {}   # stretch start row -> (k, ratio, fixed values)

    def line(a: int, b: int, rows: range) -> list[float]:
        """The line through rows a and b, at ``rows`` (extended beyond them where the rows lie outside; an
        extension that leaves half to twice the nearer row's range keeps that range instead)."""
        slope = (r[b] - r[a]) / max(t[b] - t[a], 1e-9)
        out = [float(r[a] + slope * (t[p] - t[a])) for p in rows]
        near = r[a] if abs(t[rows[0]] - t[a]) <= abs(t[rows[0]] - t[b]) else r[b]
        if any(not 0.5 * near <= v <= 2 * near for v in out):
            return [float(near)] * len(out)
        return out

    for i in np.flatnonzero(np.abs(step) >= 1):
        for k in range(1, K + 1):
            j = i + k                                   # the row after the stretch
            if j > end[i]:
                break
            if j <= end[i] and abs(step[j]) >= 1 and np.sign(step[j]) == -np.sign(step[i]):
                b0 = i - 1
                if abs(r[j] - r[b0]) <= rate_mps * (t[j] - t[b0]) + noise_m:
                    ratio = float(min(abs(step[i]), abs(step[j])))
                    found.setdefault(int(i), (k, ratio, line(b0, j, range(i, j))))
                    break
    # a single frame that bends its track more than an object can turn
    i = np.arange(1, n - 1)
    i = i[(tr[i - 1] == tr[i]) & (tr[i + 1] == tr[i])]
    dp, dn = t[i] - t[i - 1], t[i + 1] - t[i]
    chord = r[i - 1] + (r[i + 1] - r[i - 1]) * dp / np.maximum(dp + dn, 1e-9)
    bend = np.minimum(np.abs(np.log(r[i] / np.maximum(chord, 1e-9))) / math.log(min_factor),
                      np.abs(r[i] - chord) / (opts.spike_accel_mps2 * dp * dn / 2 + noise_m))
    agree = np.abs(r[i + 1] - r[i - 1]) <= rate_mps * (dp + dn) + noise_m
    for p, b in zip(i[(bend >= 1) & agree], bend[(bend >= 1) & agree]):
        k, ratio, fixed = found.get(int(p), (1, 0.0, None))
        if k == 1:
            chord_p = float(r[p - 1] + (r[p + 1] - r[p - 1]) * (t[p] - t[p - 1]) / (t[p + 1] - t[p - 1]))
            found[int(p)] = (1, max(ratio, float(b)), fixed or [chord_p])
    # a track's ends: one impossible step, a short stretch beyond it, a long rest of the track
    for i in np.flatnonzero(np.abs(step) >= 1):
        lo, hi = int(start[i]), int(end[i])
        if i - lo <= K and hi - i + 1 > 2 * K and i - lo >= 1 and i + 1 <= hi:     # the first frames are off
            if lo not in found and not any(s < i <= s + v[0] for s, v in found.items()):
                found[lo] = (i - lo, float(abs(step[i])), line(i, i + 1, range(lo, i)))
        if hi - i + 1 <= K and i - lo > 2 * K and i - 2 >= lo:                     # the last frames are off
            if i not in found and not any(s <= i < s + v[0] for s, v in found.items()):
                found[int(i)] = (hi - i + 1, float(abs(step[i])), line(i - 2, i - 1, range(i, hi + 1)))
    if not found:
        return _empty()
    rows, decisions = [], []
    for s in sorted(found):
        k, ratio, fixed = found[s]
        ds = [{"frame": int(obj["frame"][s + m]), "action": "set_range", "value": f"{round(max(v, 1.0), 1):g}"}
              for m, v in enumerate(fixed)]
        rows.append({"row": int(s), "ratio": ratio, "k": k, "first": float(r[s]),
                     "fixed": float(fixed[0]), "value": ds[0]["value"] if k == 1 else None})
        decisions.append(ds)
    table = pl.DataFrame(rows).with_columns(pl.Series("decisions", decisions, dtype=pl.List(DECISION)))
    df = obj.with_row_index("row").with_columns(pl.col("row").cast(pl.Int64)).join(table, on="row")
    return finish_rows(df.with_columns(
        pl.format("{} ranged frame(s) from here entered and left by range steps the object cannot fly ({}x the "
                  "allowed): this frame {} m where its track says about {} m", "k", _num("ratio", 2), _num("first"),
                  _num("fixed")).alias("evidence"),
        pl.lit("set_range").alias("suggested_action"), pl.col("value").alias("suggested_value")), "range_stretch")


def track_range(labels: Labels, opts: TrackOptions, *, size_min_objects: int = 20) -> pl.DataFrame:
    """A whole track's range against its boxes (see the module doc): one row per track, frame null.

    Implied size s = range x max(w, h) / focal_px on the track's usable frames (range, real unclipped box). Scaled:
    the track's median s is ``track_min_factor`` x off its class's median (a class of >= ``size_min_objects``
    such labels); ratio = log-ratio / log(factor). Offset: range = a / side + b fitted by least squares, |b| >=
    ``track_offset_min_m`` and >= ``track_offset_min_z`` standard errors; ratio = the smaller excess. The offset
    reading wins where both fire (it explains the trend); the fix is range - b, or range x median / s."""
    base = (labels.objects.filter(pl.col("range_m").is_not_null() & (pl.col("range_m") > 0)
                                  & ~pl.col("placeholder_box") & ~pl.col("clipped") & (pl.col("w") > 0)
                                  & (pl.col("h") > 0))
            .with_columns(pl.max_horizontal("w", "h").alias("side"))
            .with_columns((pl.col("range_m") * pl.col("side") / pl.col("focal_px")).log().alias("log_size")))
    stats = base.group_by("class").agg(pl.len().alias("n_class"), pl.col("log_size").median().alias("class_med"))
    # a frame whose own size is far off its track's is a one-frame defect (size_vs_range, box_outlier), not the
    # track's: it stays out of the fit
    base = base.filter((pl.col("log_size") - pl.col("log_size").median().over("track")).abs()
                       < math.log(opts.track_min_factor))
    u = 1.0 / pl.col("side")
    per = (base.with_columns(u.alias("u"))
           .group_by("track").agg(
               pl.len().alias("n"), pl.col("class").first(), pl.col("log_size").median().alias("track_med"),
               pl.col("u").mean().alias("mu"), pl.col("range_m").mean().alias("mr"),
               ((pl.col("u") - pl.col("u").mean()) ** 2).sum().alias("suu"),
               ((pl.col("u") - pl.col("u").mean()) * (pl.col("range_m") - pl.col("range_m").mean())).sum()
               .alias("sur"), pl.col("range_m").min().alias("rmin"), pl.col("range_m").max().alias("rmax"),
               pl.col("u").alias("us"), pl.col("range_m").alias("rs"))
           .filter(pl.col("n") >= opts.track_min_frames)
           .join(stats, on="class").filter(pl.col("n_class") >= size_min_objects))
    if not per.height:
        return _empty()
    a = pl.col("sur") / pl.col("suu")
    per = per.with_columns(pl.when(pl.col("suu") > 0).then(a).otherwise(None).alias("a"))
    per = per.with_columns((pl.col("mr") - pl.col("a") * pl.col("mu")).alias("b"))
    resid = (pl.col("rs") - pl.col("a") * pl.col("us") - pl.col("b"))
    per = per.with_columns((resid.list.eval(pl.element() ** 2).list.sum() / (pl.col("n") - 2).clip(lower_bound=1))
                           .sqrt().alias("sigma"))
    se_b = pl.col("sigma") * (1.0 / pl.col("n") + pl.col("mu") ** 2 / pl.col("suu")).sqrt()
    per = per.with_columns(se_b.alias("se_b"),
                           ((pl.col("track_med") - pl.col("class_med")).abs() / math.log(opts.track_min_factor))
                           .alias("r_scale"))
    per = per.with_columns(pl.min_horizontal(pl.col("b").abs() / opts.track_offset_min_m,
                                             pl.col("b").abs() / (opts.track_offset_min_z
                                                                  * pl.max_horizontal("se_b", pl.lit(1e-9))))
                           .fill_null(0.0).fill_nan(0.0).alias("r_offset"))
    per = per.filter((pl.col("r_scale") >= 1) | (pl.col("r_offset") >= 1))
    if not per.height:
        return _empty()
    offset = pl.col("r_offset") >= 1
    per = per.with_columns(pl.when(offset).then(pl.col("r_offset")).otherwise(pl.col("r_scale")).alias("ratio"),
                           offset.alias("is_offset"),
                           (pl.col("class_med") - pl.col("track_med")).exp().alias("k"))
    frames = (labels.objects.filter(pl.col("range_m").is_not_null() & (pl.col("range_m") > 0))
              .select("track", "frame", "range_m")
              .join(per.select("track", "is_offset", "b", "k"), on="track")
              .with_columns(pl.when(pl.col("is_offset")).then(pl.col("range_m") - pl.col("b"))
                            .otherwise(pl.col("range_m") * pl.col("k")).alias("fixed"))
              .filter(pl.col("fixed") > 0)
              .sort("track", "frame")
              .group_by("track", maintain_order=True)
              .agg(pl.struct(pl.col("frame"), pl.lit("set_range").alias("action"),
                             pl.col("fixed").round(1).cast(pl.String).alias("value")).alias("decisions")))
    df = per.join(frames, on="track").with_columns(pl.lit(None, pl.Int64).alias("frame"))
    evidence = pl.when(pl.col("is_offset")).then(pl.format(
        "the whole track's ranges ({}-{} m, {} frames) read as its boxes' plus {} m (range = {} / side + b, b {} m, "
        "+-{} m): an offset", _num("rmin"), _num("rmax"), "n", _num("b"), _num("a", 0), _num("b"), _num("se_b")
    )).otherwise(pl.format(
        "the whole track's implied size is {} m (median of {} frames, ranges {}-{} m) vs the {} median {} m: {}x off",
        _num(pl.col("track_med").exp(), 2), "n", _num("rmin"), _num("rmax"), "class",
        _num(pl.col("class_med").exp(), 2), _num((pl.col("track_med") - pl.col("class_med")).exp(), 2)))
    return finish_rows(df.with_columns(evidence.alias("evidence"), pl.lit("set_range").alias("suggested_action"),
                                       pl.lit(None, pl.String).alias("suggested_value")), "track_range")


# ----------------------------------------------------------------------------------------------------- boxes

def _real_neighbours(obj: pl.DataFrame) -> pl.DataFrame:
    """Each label with its track's nearest real (not placeholder) labels before and after it: ``p*`` and ``n*``
    (x, y, w, h, time_ns, clipped), null where there is none."""
    cols = ("x", "y", "w", "h", "time_ns", "clipped")
    real = ~pl.col("placeholder_box")
    masked = obj.with_columns(*[pl.when(real).then(pl.col(c)).otherwise(None).alias(f"_{c}") for c in cols])
    return masked.with_columns(
        *[pl.col(f"_{c}").shift(1).forward_fill().over("track").alias(f"p{c}") for c in cols],
        *[pl.col(f"_{c}").shift(-1).backward_fill().over("track").alias(f"n{c}") for c in cols],
    ).drop([f"_{c}" for c in cols])


def box_outlier(labels: Labels, opts: TrackOptions) -> pl.DataFrame:
    """A box off its track's nearest real boxes before and after it (within ``box_max_gap_s``): its centre
    further than ``box_shift_factor`` x their interpolated side (at least ``box_min_side_px``) from their
    interpolated centre, or its size ``box_size_factor`` x off theirs (a real, unclipped box; at a track's end
    the one neighbour's size; a clipped neighbour only says the object is at least that large). The frame must
    deviate most among its neighbours (the frames beside a bad box are no suspects). ratio = the larger excess;
    the fix is the interpolated box (a size error keeps its centre)."""
    obj = labels.objects.select("track", "frame", "time_ns", "class", "x", "y", "w", "h", "placeholder_box",
                                "clipped", "rules")
    gap = opts.box_max_gap_s * 1e9
    df = _real_neighbours(obj).with_columns(
        ((pl.col("time_ns") - pl.col("ptime_ns")) <= gap).fill_null(False).alias("has_p"),
        ((pl.col("ntime_ns") - pl.col("time_ns")) <= gap).fill_null(False).alias("has_n"))
    a = ((pl.col("time_ns") - pl.col("ptime_ns")) / (pl.col("ntime_ns") - pl.col("ptime_ns"))).fill_nan(0.5)
    both = pl.col("has_p") & pl.col("has_n")
    lerp = lambda c: (pl.when(both).then(pl.col(f"p{c}") + (pl.col(f"n{c}") - pl.col(f"p{c}")) * a)   # noqa: E731
                      .when(pl.col("has_p")).then(pl.col(f"p{c}")).when(pl.col("has_n")).then(pl.col(f"n{c}")))
    cx = lambda p: pl.col(f"{p}x") + pl.col(f"{p}w") / 2                         # noqa: E731
    cy = lambda p: pl.col(f"{p}y") + pl.col(f"{p}h") / 2                         # noqa: E731
    df = df.with_columns(
        (cx("p") + (cx("n") - cx("p")) * a).alias("icx"), (cy("p") + (cy("n") - cy("p")) * a).alias("icy"),
        lerp("w").alias("iw"), lerp("h").alias("ih"),
        ((pl.col("has_p") & pl.col("pclipped").fill_null(False))
         | (pl.col("has_n") & pl.col("nclipped").fill_null(False))).alias("ref_clipped"))
    isize = pl.max_horizontal("iw", "ih")
    side = pl.max_horizontal("w", "h")
    dist = ((cx("") - pl.col("icx")) ** 2 + (cy("") - pl.col("icy")) ** 2).sqrt()
    allowed = opts.box_shift_factor * pl.max_horizontal(isize, pl.lit(opts.box_min_side_px))
    size_ok = (~pl.col("placeholder_box") & ~pl.col("clipped") & (isize > 0)
               & (~pl.col("ref_clipped") | (side < isize)))
    df = df.with_columns(pl.when(both).then(dist / allowed).otherwise(0.0).alias("r_pos"),
                         pl.when(size_ok).then((side / isize).log().abs() / math.log(opts.box_size_factor))
                         .otherwise(0.0).fill_null(0.0).alias("r_size"),
                         dist.alias("dist"))
    df = df.with_columns(pl.when(pl.col("has_p") | pl.col("has_n")).then(pl.max_horizontal("r_pos", "r_size"))
                         .otherwise(None).alias("ratio"))
    peak = (pl.col("ratio") >= pl.col("ratio").shift(1).over("track").fill_null(0)) & (
        pl.col("ratio") >= pl.col("ratio").shift(-1).over("track").fill_null(0))
    out = df.filter((pl.col("ratio") >= 1) & peak)
    if not out.height:
        return _empty()
    pos = (pl.col("r_pos") >= pl.col("r_size")) & pl.col("icx").is_not_null()
    fix = pl.when(pos).then(_box_text(pl.col("icx") - pl.col("iw") / 2, pl.col("icy") - pl.col("ih") / 2, "iw", "ih")
                            ).otherwise(_box_text(cx("") - pl.col("iw") / 2, cy("") - pl.col("ih") / 2, "iw", "ih"))
    return finish_rows(out.with_columns(
        pl.format("box {} x {} px at ({}, {}) vs {} x {} px at ({}, {}) from its track's real boxes around it: {} px "
                  "off ({}x allowed), size {}x", _num("w"), _num("h"), _num(cx("")), _num(cy("")), _num("iw"),
                  _num("ih"), _num("icx"), _num("icy"), _num("dist"), _num("r_pos", 2), _num(side / isize, 2)
                  ).alias("evidence"),
        pl.lit("set_box").alias("suggested_action"), fix.alias("suggested_value")), "box_outlier")


def class_sizes(obj: pl.DataFrame, min_objects: int) -> pl.DataFrame:
    """Per class with >= ``min_objects`` usable labels (range, real unclipped box): the median implied size, m."""
    size = pl.col("range_m") * pl.max_horizontal("w", "h") / pl.col("focal_px")
    return (obj.filter(pl.col("range_m").is_not_null() & (pl.col("range_m") > 0) & ~pl.col("placeholder_box")
                       & ~pl.col("clipped") & (pl.col("w") > 0) & (pl.col("h") > 0))
            .group_by("class").agg(pl.len().alias("n"), size.median().alias("size_m"))
            .filter(pl.col("n") >= min_objects).select("class", "size_m"))


def placeholder_small(labels: Labels, opts: TrackOptions, *, size_min_objects: int = 20) -> pl.DataFrame:
    """A placeholder box whose object is larger: the nearest real boxes of its track (within ``box_max_gap_s``)
    or the size its range implies (the class's median size) are ``placeholder_min_factor`` x its side, and its
    track's labels just before and after are no placeholders. ratio = that side / (factor x its side); the fix is
    a box of the neighbours' size (or the implied one) on its centre."""
    obj = labels.objects
    gap = opts.box_max_gap_s * 1e9
    real = obj.filter(~pl.col("placeholder_box")).select(
        "track", pl.col("time_ns").alias("rt"), pl.col("w").alias("rw"), pl.col("h").alias("rh"))
    # the labels just before and after must be real boxes where they exist: a placeholder beside it says the
    # object is small there (and the real box beyond may be another defect's)
    beside = obj.with_columns(
        pl.col("placeholder_box").shift(1).over("track").fill_null(False).alias("p_ph"),
        pl.col("placeholder_box").shift(-1).over("track").fill_null(False).alias("n_ph"))
    ph = beside.filter(pl.col("placeholder_box") & ~pl.col("p_ph") & ~pl.col("n_ph")).select(
        "track", "frame", "time_ns", "class", "x", "y", "w", "h", "range_m", "focal_px", "rules")
    if not ph.height:
        return _empty()
    near = (ph.join(real, on="track").filter((pl.col("rt") - pl.col("time_ns")).abs() <= gap)
            .group_by("track", "frame").agg(pl.col("rw").median().alias("nw"), pl.col("rh").median().alias("nh")))
    df = ph.join(near, on=["track", "frame"], how="left")
    implied = pl.lit(None, pl.Float64)
    class_size_m = class_sizes(obj, size_min_objects)
    if class_size_m.height:
        df = df.join(class_size_m, on="class", how="left")
        implied = pl.col("focal_px") * pl.col("size_m") / pl.col("range_m")
    df = df.with_columns(implied.alias("implied"))
    side = pl.max_horizontal("w", "h")
    big = pl.max_horizontal(pl.max_horizontal("nw", "nh"), "implied")
    out = df.with_columns(big.alias("big"), (big / (opts.placeholder_min_factor * side)).alias("ratio")).filter(
        pl.col("ratio") >= 1)
    if not out.height:
        return _empty()
    nw = pl.coalesce("nw", "implied")
    nh = pl.coalesce("nh", "implied")
    cx, cy = pl.col("x") + pl.col("w") / 2, pl.col("y") + pl.col("h") / 2
    return finish_rows(out.with_columns(
        pl.format("a {} x {} px placeholder box on an object of about {} px (its track's real boxes {} x {} px, its "
                  "range implies {} px)", _num("w"), _num("h"), _num("big"), _num("nw"), _num("nh"), _num("implied")
                  ).alias("evidence"),
        pl.lit("set_box").alias("suggested_action"), _box_text(cx - nw / 2, cy - nh / 2, nw, nh).alias(
            "suggested_value")), "placeholder_small")


# ------------------------------------------------------------------------------------------ between tracks

def _centres(obj: pl.DataFrame) -> pl.DataFrame:
    return obj.select("track", "flight", "frame", "time_ns", "class", "x", "y", "w", "h", "rules").with_columns(
        (pl.col("x") + pl.col("w") / 2).alias("cx"), (pl.col("y") + pl.col("h") / 2).alias("cy"),
        pl.col("frame").shift(1).over("track").alias("pframe"),
        (pl.col("x") + pl.col("w") / 2).shift(1).over("track").alias("pcx"),
        (pl.col("y") + pl.col("h") / 2).shift(1).over("track").alias("pcy"))


def id_switch(labels: Labels, opts: TrackOptions) -> pl.DataFrame:
    """Two tracks of a flight labelled on the same two consecutive frames whose boxes, at the second, each sit
    where the other's was: the cost of keeping the ids (the sum of both centres' moves) is ``switch_factor`` x
    that of exchanging them, and more than either box's side. One row per track at the frame of the switch; the fix
    gives each track the other's box on every later frame both are labelled, up to the switch that gives the ids
    back (the pair's next one)."""
    c = _centres(labels.objects)
    a = c.select("track", "flight", "frame", "pframe", "cx", "cy", "pcx", "pcy", "w", "h", "x", "y")
    pairs = a.join(a, on=["flight", "frame", "pframe"], suffix="_o").filter(pl.col("track") != pl.col("track_o"))
    d = lambda x1, y1, x2, y2: ((pl.col(x1) - pl.col(x2)) ** 2 + (pl.col(y1) - pl.col(y2)) ** 2).sqrt()  # noqa
    pairs = pairs.with_columns((d("cx", "cy", "pcx", "pcy") + d("cx_o", "cy_o", "pcx_o", "pcy_o")).alias("keep"),
                               (d("cx", "cy", "pcx_o", "pcy_o") + d("cx_o", "cy_o", "pcx", "pcy")).alias("swap"),
                               pl.max_horizontal("w", "h", "w_o", "h_o", pl.lit(opts.box_min_side_px)).alias("side"))
    pairs = pairs.with_columns(pl.min_horizontal(pl.col("keep") / (opts.switch_factor
                                                                    * pl.max_horizontal("swap", pl.lit(1.0))),
                                                 pl.col("keep") / (2 * pl.col("side"))).alias("ratio"))
    found = pairs.filter(pl.col("ratio") >= 1)
    if not found.height:
        return _empty()
    # each track's later frames shared with the other, up to the pair's next switch
    both = a.select("track", "flight", "frame").join(
        a.select(pl.col("track").alias("track_o"), "flight", "frame", "x", "y", "w", "h"), on=["flight", "frame"])
    switches = found.select("track", "track_o", pl.col("frame").alias("at"))
    # the pair's switches in turn: the 1st, 3rd, ... exchange the ids, the 2nd, 4th, ... give them back (their
    # rows are the end of the span before them, not switches of their own)
    nxt = (switches.sort("track", "track_o", "at")
           .with_columns(pl.col("at").shift(-1).over("track", "track_o").alias("until"),
                         (pl.col("at").cum_count().over("track", "track_o") % 2 == 1).alias("opens"))
           .filter(pl.col("opens")).drop("opens"))
    spans = (nxt.join(both, on=["track", "track_o"]).filter((pl.col("frame") >= pl.col("at"))
                                                             & (pl.col("until").is_null()
                                                                | (pl.col("frame") < pl.col("until"))))
             .sort("track", "track_o", "at", "frame")
             .group_by("track", "track_o", "at", maintain_order=True)
             .agg(pl.struct("frame", pl.lit("set_box").alias("action"),
                            _box_text("x", "y", "w", "h").alias("value")).alias("decisions"),
                  pl.len().alias("n")))
    names = c.select("track", "frame", "class", "rules")
    other = labels.tracks.select(pl.col("track").alias("track_o"), pl.col("object_id").alias("other"))
    df = (found.join(spans, left_on=["track", "track_o", "frame"], right_on=["track", "track_o", "at"])
          .join(nxt.select("track", "track_o", pl.col("at").alias("frame"), "until"), on=["track", "track_o", "frame"])
          .join(names, on=["track", "frame"]).join(other, on="track_o"))
    until = pl.when(pl.col("until").is_null()).then(pl.lit("")).otherwise(
        pl.format(", up to frame {} where they switch back", pl.col("until").cast(pl.String)))
    return finish_rows(df.with_columns(
        pl.format("from here this track continues where {} was and {} where this one was (moves {} px if the ids "
                  "are kept, {} px if exchanged): an id switch over {} shared frame(s){}", "other", "other",
                  _num("keep"), _num("swap"), "n", until).alias("evidence"),
        pl.lit("set_box").alias("suggested_action"),
        pl.col("decisions").list.first().struct.field("value").alias("suggested_value")), "id_switch")


def gap_frames(labels: Labels, opts: TrackOptions) -> pl.DataFrame:
    """The curated frames inside a track where it has no label: between two consecutive labels of the track at
    most ``gap_max_s`` apart; with the box interpolated in time (``gx, gy, gw, gh``) and the track's class."""
    if labels.frames is None:
        return pl.DataFrame(schema={"track": pl.UInt32, "flight": pl.UInt32, "frame": pl.Int64})
    obj = labels.objects.select("track", "flight", "frame", "time_ns", "class", "x", "y", "w", "h")
    spans = obj.with_columns(*[pl.col(c).shift(-1).over("track").alias(f"n{c}")
                               for c in ("frame", "time_ns", "x", "y", "w", "h")]).filter(
        pl.col("nframe").is_not_null() & (pl.col("ntime_ns") - pl.col("time_ns") <= opts.gap_max_s * 1e9))
    frames = labels.frames.filter(pl.col("flight").is_not_null()).select(
        "flight", pl.col("frame").alias("g"), pl.col("time_ns").alias("gt"), "key")
    # only the spans with a curated frame inside go through the join with the frames (a span is two consecutive
    # labels: joining every span with every frame of its flight would be labels x frames rows)
    following = (spans.select("flight", "frame", "nframe").with_columns((pl.col("frame") + 1).alias("after"))
                 .sort("after").join_asof(frames.select("flight", pl.col("g").alias("after"), pl.col("g").alias("next"))
                                          .sort("after"), on="after", by="flight", strategy="forward",
                                          check_sortedness=False))
    with_gap = following.filter(pl.col("next") < pl.col("nframe")).select("flight", "frame", "nframe").unique()
    spans = spans.join(with_gap, on=["flight", "frame", "nframe"], how="semi")
    # each such span's frame numbers in between (a few: the span lasts at most gap_max_s), matched to the frames
    gaps = (spans.with_columns(pl.int_ranges(pl.col("frame") + 1, pl.col("nframe")).alias("g")).explode("g")
            .join(frames, on=["flight", "g"]))
    a = (pl.col("gt") - pl.col("time_ns")) / (pl.col("ntime_ns") - pl.col("time_ns"))
    lerp = lambda c: pl.col(c) + (pl.col(f"n{c}") - pl.col(c)) * a     # noqa: E731
    return gaps.select("track", "flight", pl.col("g").alias("frame"), pl.col("gt").alias("time_ns"), "key", "class",
                       lerp("x").alias("gx"), lerp("y").alias("gy"), lerp("w").alias("gw"), lerp("h").alias("gh"))


def _fragments(labels: Labels, opts: TrackOptions, max_frames: int) -> pl.DataFrame:
    """Labels of tracks with <= ``max_frames`` frames that sit in another track's gap (its interpolated centre
    within its side, at least box_min_side_px): fragment track, frame, the other track and its class, distance."""
    obj = labels.objects
    n = obj.group_by("track").agg(pl.len().alias("n"))
    short = obj.join(n.filter(pl.col("n") <= max_frames), on="track").select(
        "track", "flight", "frame", "class", "x", "y", "w", "h", "rules")
    gaps = gap_frames(labels, opts)
    if not short.height or not gaps.height:
        return pl.DataFrame(schema={"track": pl.UInt32, "frame": pl.Int64, "other": pl.UInt32,
                                    "other_class": pl.String, "dist": pl.Float64, "allowed": pl.Float64})
    m = short.join(gaps.select("flight", "frame", pl.col("track").alias("other"), pl.col("class").alias("other_class"),
                               "gx", "gy", "gw", "gh"), on=["flight", "frame"]).filter(pl.col("track") != pl.col("other"))
    dist = ((pl.col("x") + pl.col("w") / 2 - pl.col("gx") - pl.col("gw") / 2) ** 2
            + (pl.col("y") + pl.col("h") / 2 - pl.col("gy") - pl.col("gh") / 2) ** 2).sqrt()
    allowed = pl.max_horizontal("gw", "gh", pl.lit(opts.box_min_side_px))
    return (m.with_columns(dist.alias("dist"), allowed.alias("allowed")).filter(pl.col("dist") <= pl.col("allowed"))
            .sort("track", "frame", "dist").group_by("track", "frame", maintain_order=True).first()
            .with_columns(pl.col("other_class").cast(pl.String))
            .select("track", "frame", "other", "other_class", "dist", "allowed"))


def id_fragment(labels: Labels, opts: TrackOptions, max_frames: int = 2) -> pl.DataFrame:
    """A label of a short track (<= ``max_frames`` frames) in another track's gap, under another class: that
    frame of the other track, named after a confused class. ratio = allowed / max(distance, allowed / 4) (1 at the
    edge, 4 dead centre); the fix is set_class to the other track's class."""
    frag = _fragments(labels, opts, max_frames)
    obj = labels.objects.select("track", "frame", "class", "rules").with_columns(pl.col("class").cast(pl.String))
    df = frag.join(obj, on=["track", "frame"]).filter(pl.col("class") != pl.col("other_class"))
    if not df.height:
        return _empty()
    other = labels.tracks.select(pl.col("track").alias("other"), pl.col("object_id").alias("other_id"))
    df = df.join(other, on="other").with_columns(
        (pl.col("allowed") / pl.max_horizontal("dist", pl.col("allowed") / 4)).alias("ratio"))
    return finish_rows(df.with_columns(
        pl.format("a {} label of a track this short sits where {} ({}) has no label, {} px from its interpolated "
                  "centre: the same object under a confused class", "class", "other_id", "other_class", _num("dist")
                  ).alias("evidence"),
        pl.lit("set_class").alias("suggested_action"), pl.col("other_class").alias("suggested_value")), "id_fragment")


def short_track(labels: Labels, opts: TrackOptions, max_frames: int = 1) -> pl.DataFrame:
    """A track of <= ``max_frames`` labelled frames that continues no other track (no gap of another track
    there): a box no other frame confirms. ratio = the curated frames of its flight within ``gap_max_s`` of it,
    where the object is not labelled, over 2 (at least 1): the longer it would have to vanish, the less likely it
    is real. The suggestion is drop_object."""
    obj = labels.objects
    n = obj.group_by("track").agg(pl.len().alias("n"))
    short = obj.join(n.filter(pl.col("n") <= max_frames), on="track").select(
        "track", "flight", "frame", "time_ns", "class", "rules", "n")
    if not short.height:
        return _empty()
    frag = _fragments(labels, opts, max_frames).select("track", "frame")
    df = short.join(frag, on=["track", "frame"], how="anti")
    around = pl.lit(0, pl.UInt32).alias("around")
    if labels.frames is not None:
        near = (df.select("track", "frame", "flight", "time_ns")
                .join(labels.frames.filter(pl.col("flight").is_not_null())
                      .select("flight", pl.col("time_ns").alias("t")), on="flight")
                .filter(((pl.col("t") - pl.col("time_ns")).abs() <= opts.gap_max_s * 1e9)
                        & (pl.col("t") != pl.col("time_ns")))
                .group_by("track", "frame").agg(pl.len().alias("around")))
        df = df.join(near, on=["track", "frame"], how="left").with_columns(pl.col("around").fill_null(0))
    else:
        df = df.with_columns(around)
    return finish_rows(df.with_columns(
        pl.max_horizontal(pl.col("around") / 2, pl.lit(1.0)).alias("ratio"),
        pl.format("a track of {} labelled frame(s) that continues no other track: not labelled on the {} curated "
                  "frames within {} s around it", "n", "around", pl.lit(opts.gap_max_s)).alias("evidence"),
        pl.lit("drop_object").alias("suggested_action"), pl.lit(None, pl.String).alias("suggested_value")),
        "short_track")


def track_gap(labels: Labels, opts: TrackOptions) -> pl.DataFrame:
    """A curated frame inside a track without its label and without a short track's label there (those are
    id_fragment's): an overlooked object, or one out of view. ratio 1; no decision adds a label, so no suggestion
    (the evidence gives the interpolated box)."""
    gaps = gap_frames(labels, opts)
    if not gaps.height:
        return _empty()
    frag = _fragments(labels, opts, 2).select(pl.col("other").alias("track"), "frame")
    df = gaps.join(frag, on=["track", "frame"], how="anti").with_columns(
        pl.lit(None, pl.String).alias("rules"), pl.lit(1.0).alias("ratio"), pl.col("class").cast(pl.String))
    return finish_rows(df.with_columns(
        pl.format("the track has no label on this curated frame between two of its own; its box would be {} "
                  "(interpolated): overlooked, or out of view", _box_text("gx", "gy", "gw", "gh")).alias("evidence"),
        pl.lit(None, pl.String).alias("suggested_action"), pl.lit(None, pl.String).alias("suggested_value")),
        "track_gap")


TRACK_CHECKS = {"range_stretch": range_stretch, "track_range": track_range, "box_outlier": box_outlier,
                "placeholder_small": placeholder_small, "id_switch": id_switch, "id_fragment": id_fragment,
                "short_track": short_track, "track_gap": track_gap}

__all__ = ["TrackOptions", "TRACK_CHECKS", "gap_frames", *TRACK_CHECKS]
