"""A finder of label errors measured on planted ones: which planted defects a ranked list of review items finds,
at which rank, and the recall, average precision and precision that follow (bench/bench_suspects.py).

The truth is the synthetic source's ``planted_defects.csv`` (pipeline/sources/synthetic/defects.py), one row per
affected object-frame; an *event* is one planted defect (its rows share ``defect``), the unit of recall: a whole
track's wrong range is one defect however many frames it spans. Only the events with a row in the curated set
count (a frame-level defect off the 2 Hz grid never reaches it).

An *item* is one thing a reviewer looks at, in rank order: a queue row (part, flight_id, object_id, and its frames:
``frame`` and the frames of its decisions; a whole-track row, frame null, covers every frame), or an image for a
finder that ranks images (cleanlab's ``get_label_quality_scores``: object_id null). An item finds an event when it
points at one of the event's curated object-frames (an overlooked object's is where its label is missing); an item
over several frames of a track, only where the event's field is the one its suggestion changes.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence

import polars as pl

from pipeline.curation.decisions import FIELD_OF_ACTION

TRUTH_KEY = ["part", "flight_id", "frame", "object_id"]


def _box(text: pl.Expr, i: int) -> pl.Expr:
    return text.str.split(" ").list.get(i).cast(pl.Float64)


def still_planted(truth: pl.DataFrame, objects: pl.DataFrame) -> pl.Expr:
    """Per truth row joined with its curated object (columns of ``objects``): the curated label still holds the
    planted value (a label rule may already have changed it: the 10 m rule, a glitch run's dropped ranges)."""
    planted = pl.col("planted_value")
    box_same = pl.all_horizontal([(_box(planted, i) - pl.col(c)).abs() < 0.01 for i, c in enumerate("xywh")])
    return (pl.when(pl.col("field") == "range_m").then((planted.cast(pl.Float64) - pl.col("range_m")).abs() < 0.05)
            .when(pl.col("field") == "class").then(planted == pl.col("class"))
            .when(pl.col("field") == "bb").then(box_same)
            .otherwise(True).fill_null(False))


def curated_truth(truth: pl.DataFrame, objects: pl.DataFrame, frames: pl.DataFrame) -> pl.DataFrame:
    """The truth rows that reach the curated tables still planted: a planted label that is a curated object-frame
    holding the planted value, or an overlooked one whose frame is a curated frame (its label was removed, so
    there is no object row)."""
    keys = objects.select(*TRUTH_KEY, "x", "y", "w", "h", "range_m", "class").unique(TRUTH_KEY)
    frame_keys = frames.select("part", "flight_id", "frame").unique()
    labelled = (truth.filter(pl.col("kind") != "overlooked").join(keys, on=TRUTH_KEY)
                .filter(still_planted(truth, objects)).select(truth.columns))
    missing = truth.filter(pl.col("kind") == "overlooked").join(frame_keys, on=["part", "flight_id", "frame"],
                                                               how="semi")
    return pl.concat([labelled, missing]).sort("defect", "frame", "object_id")


def item_table(rows: Iterable[Mapping], *, image_items: bool = False) -> pl.DataFrame:
    """Items -> (item, part, flight_id, object_id, frame) pointers, one per frame an item covers (frame null: the
    whole track). ``rows``: queue rows in rank order (their ``decisions`` add frames), or, with ``image_items``,
    (part, flight_id, frame) of images in rank order."""
    out = []
    for i, r in enumerate(rows, start=1):
        if image_items:
            out.append({"item": i, "part": r["part"], "flight_id": r["flight_id"], "object_id": None,
                        "frame": int(r["frame"]), "field": None})
            continue
        frames = {r["frame"]} | {d["frame"] for d in (r.get("decisions") or [])}
        if r["frame"] is None:
            frames = {None}
        # a row over several frames is about one field (its suggestion's); a row on one label, about the label
        field = FIELD_OF_ACTION.get(r.get("suggested_action")) if frames == {None} or len(frames) > 1 else None
        for f in sorted(frames, key=lambda v: -1 if v is None else v):
            out.append({"item": i, "part": r["part"], "flight_id": r["flight_id"], "object_id": r["object_id"],
                        "frame": f, "field": field})
    schema = {"item": pl.Int64, "part": pl.String, "flight_id": pl.String, "object_id": pl.String, "frame": pl.Int64,
              "field": pl.String}
    return pl.DataFrame(out, schema=schema)


def first_hits(items: pl.DataFrame, truth: pl.DataFrame) -> pl.DataFrame:
    """Per (item, defect) that the item finds: the item's rank and the defect's kind (unique pairs). An item that
    covers more than one frame of a track (a whole-track row, a stretch) finds only defects of the field its
    suggestion changes (``field``, where the items carry it): a reviewer checking a track's class does not see a
    box planted on one of its frames."""
    pairs = items.join(truth.select("part", "flight_id", pl.col("frame").alias("tframe"),
                                    pl.col("object_id").alias("tobject"), "defect", "kind",
                                    pl.col("field").alias("tfield")),
                       on=["part", "flight_id"])
    hit = ((pl.col("object_id").is_null() | (pl.col("object_id") == pl.col("tobject")))
           & (pl.col("frame").is_null() | (pl.col("frame") == pl.col("tframe"))))
    if "field" in items.columns:
        hit = hit & (pl.col("field").is_null() | (pl.col("field") == pl.col("tfield")))
    return pairs.filter(hit).select("item", "defect", "kind").unique().sort("item", "defect")


def measure(items: pl.DataFrame, n_items: int, truth: pl.DataFrame, *, budgets: Mapping[str, int],
            kinds: Sequence[str], groups: Mapping[str, Sequence[str]] = {}, top: int = 50) -> list[dict]:
    """Per kind (then per group of kinds, then all): events, recall within each budget (the first K items), the
    average precision of the ranking, and the kind's events found by the first ``top`` items.

    AP = the mean over the kind's events of the precision at the rank where each is first found (0 for an event
    never found); precision at rank r = the share of items 1..r that find an event no earlier item found (as
    detection AP matches one detection per truth: an item that finds only what was found already -- the next
    frame of a whole-track defect, say -- is no hit; a finder is not penalised for finding another kind's)."""
    hits = first_hits(items, truth)
    first = hits.group_by("defect").agg(pl.col("item").min().alias("rank"))
    prec = _precision_curve(first["rank"].to_list(), n_items)
    events = truth.select("defect", "kind").unique().join(first, on="defect", how="left")
    rows = []
    wanted = [(k, [k]) for k in kinds] + list(groups.items()) + [("all", list(kinds))]
    for name, members in wanted:
        ev = events.filter(pl.col("kind").is_in(list(members)))
        n = ev.height
        ranks = [r for r in ev["rank"].to_list() if r is not None]
        row = {"kind": name, "events": n, "found": len(ranks)}
        for label, k in budgets.items():
            row[f"recall@{label}"] = (sum(r <= k for r in ranks) / n) if n else math.nan
        row["ap"] = (sum(prec[r] for r in ranks) / n) if n else math.nan
        row[f"found@{top}"] = sum(r <= top for r in ranks)
        rows.append(row)
    return rows


def _precision_curve(first_ranks: list[int], n_items: int) -> dict[int, float]:
    """rank r -> the share of items 1..r that are the first to find some event."""
    new = set(first_ranks)
    prec, good = {}, 0
    for r in range(1, n_items + 1):
        good += r in new
        prec[r] = good / r
    return prec


def precision_at(items: pl.DataFrame, n_items: int, truth: pl.DataFrame, top: int = 50) -> float:
    """The share of the first ``top`` items (fewer if the list is shorter) that find an event no earlier item
    found."""
    k = min(top, n_items)
    if not k:
        return math.nan
    hits = first_hits(items.filter(pl.col("item") <= k), truth)
    return hits.group_by("defect").agg(pl.col("item").min())["item"].n_unique() / k


RANGE_TOLERANCE = 0.1    # a restored range lies within 10 % of the truth
BOX_MIN_IOU = 0.5        # a restored box overlaps the true one at IoU >= 0.5


def _iou(a: tuple[pl.Expr, ...], b: tuple[pl.Expr, ...]) -> pl.Expr:
    ax, ay, aw, ah = a
    bx, by, bw, bh = b
    iw = (pl.min_horizontal(ax + aw, bx + bw) - pl.max_horizontal(ax, bx)).clip(lower_bound=0)
    ih = (pl.min_horizontal(ay + ah, by + bh) - pl.max_horizontal(ay, by)).clip(lower_bound=0)
    inter = iw * ih
    return inter / (aw * ah + bw * bh - inter)


def restored(truth: pl.DataFrame, before: pl.DataFrame, after: pl.DataFrame,
             kinds: Sequence[str]) -> tuple[list[dict], dict[str, int]]:
    """What accepting suggestions did (``before``/``after``: the curated objects without and with them).

    Per kind: the events whose every curated row is back to its true value (a range within RANGE_TOLERANCE, the
    class, a box at IoU >= BOX_MIN_IOU with the true one, a spurious label gone, an overlooked one back) and those
    changed at all. And the clean labels (no planted defect) that changed: removed, or another range, class or box."""
    cols = [*TRUTH_KEY, "x", "y", "w", "h", "range_m", "class"]
    now = after.select(cols).unique(TRUTH_KEY)
    t = truth.join(now, on=TRUTH_KEY, how="left")
    true_box = tuple(_box(pl.col("true_value"), i) for i in range(4))
    present = pl.col("x").is_not_null()
    back = (pl.when(pl.col("kind") == "spurious").then(~present)
            .when(pl.col("kind") == "overlooked").then(pl.lit(False))
            .when(pl.col("field") == "range_m").then(
                (pl.col("range_m") - pl.col("true_value").cast(pl.Float64)).abs()
                <= RANGE_TOLERANCE * pl.col("true_value").cast(pl.Float64))
            .when(pl.col("field") == "class").then(pl.col("class") == pl.col("true_value"))
            .when(pl.col("field") == "bb").then(_iou(tuple(pl.col(c) for c in "xywh"), true_box) >= BOX_MIN_IOU)
            .otherwise(pl.lit(False)).fill_null(False))
    changed = (pl.when(pl.col("kind") == "overlooked").then(present)   # its label is absent as planted
               .otherwise(~present | ~still_planted(truth, after)))
    t = t.with_columns(back.alias("back"), changed.alias("changed"))
    # the truth's overlooked rows have no object; one that came back would be under its true id
    per_event = t.group_by("defect", "kind").agg(pl.col("back").all(), pl.col("changed").any())
    rows = []
    for kind in [*kinds, "all"]:
        ev = per_event if kind == "all" else per_event.filter(pl.col("kind") == kind)
        rows.append({"kind": kind, "events": ev.height, "restored": int(ev["back"].sum()),
                     "changed": int(ev["changed"].sum())})
    clean = before.select(cols).join(truth.select(TRUTH_KEY), on=TRUTH_KEY, how="anti")
    joined = clean.join(now, on=TRUTH_KEY, how="left", suffix="_after")
    removed = joined["x_after"].is_null()
    moved = pl.any_horizontal([(pl.col(c) - pl.col(f"{c}_after")).abs() > 0.01 for c in "xywh"])
    ranged = ((pl.col("range_m") - pl.col("range_m_after")).abs() > 0.05) | (
        pl.col("range_m").is_null() != pl.col("range_m_after").is_null())
    changed = joined.filter(pl.col("x_after").is_not_null()).select(
        moved.sum().alias("box"), ranged.fill_null(False).sum().alias("range"),
        (pl.col("class") != pl.col("class_after")).sum().alias("class"))
    clean_changed = {"labels": clean.height, "removed": int(removed.sum()),
                     **{k: int(v) for k, v in changed.row(0, named=True).items()}}
    return rows, clean_changed
