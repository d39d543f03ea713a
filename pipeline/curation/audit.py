"""The audit, for people: summaries of the label fixes and flags, one flight frame by frame, and a contact sheet
of image crops of the changed or flagged objects (box drawn, ``before -> after`` written under each crop).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import polars as pl

from pipeline.core.atomic import atomic_path
from pipeline.aot import image_key

TILE = 192          # px, a crop's side on the sheet
CAPTION = 34        # px of text under each crop
MIN_CROP = 48       # px, the smallest window cut around a box (tiny AOT boxes are 6 x 6)


def summary(fixes: pl.DataFrame) -> dict[str, pl.DataFrame]:
    """Counts per rule and action, per class, per flight (most changes first)."""
    by = lambda keys: fixes.group_by(keys).agg(pl.len().alias("rows")).sort([*keys])
    flights = (fixes.group_by(["part", "flight_id", "action"]).agg(pl.len().alias("rows"))
               .pivot(on="action", index=["part", "flight_id"], values="rows").fill_null(0))
    for action in ("fixed", "flagged"):
        if action not in flights.columns:
            flights = flights.with_columns(pl.lit(0, pl.UInt32).alias(action))
    flights = flights.sort([pl.col("fixed") + pl.col("flagged"), "part", "flight_id"], descending=[True, False, False])
    return {"rule": by(["rule", "action"]), "class": by(["class", "rule"]), "flight": flights}


REVIEW_PREFIX = "review:"


def rule_rows(fixes: pl.DataFrame) -> pl.DataFrame:
    """The rules' own rows (the reviewers' ``review:*`` rows left out)."""
    return fixes.filter(~pl.col("rule").str.starts_with(REVIEW_PREFIX))


def decision_rows(fixes: pl.DataFrame) -> pl.DataFrame:
    """The reviewers' rows (``rule = review:<action>``, pipeline.curation.decisions), by file line then frame."""
    if "decision_line" not in fixes.columns:  # an audit written before decisions existed
        return fixes.head(0)
    return fixes.filter(pl.col("rule").str.starts_with(REVIEW_PREFIX)).sort(["decision_line", "part", "frame"])


def decisions_summary(fixes: pl.DataFrame) -> pl.DataFrame:
    """One row per decision (file line): what it did, on how many object-frames, by whom and why."""
    rows = decision_rows(fixes)
    return (rows.group_by("decision_line")
            .agg(pl.col("rule").first(), pl.col("part").first(), pl.col("flight_id").first(),
                 pl.col("object_id").first(), pl.col("field").first(), pl.len().alias("rows"),
                 (pl.col("action") == "fixed").sum().alias("fixed"), pl.col("reviewer").first(),
                 pl.col("reason").first())
            .sort("decision_line").rename({"decision_line": "line"}))


def flight_changes(fixes: pl.DataFrame, flight: str) -> pl.DataFrame:
    """The changes of one flight (``<flight_id>`` or ``<part>/<flight_id>``), frame by frame."""
    part, _, fid = flight.rpartition("/")
    rows = fixes.filter(pl.col("flight_id") == fid)
    if part:
        rows = rows.filter(pl.col("part") == part)
    return rows.sort(["part", "frame", "object_id", "rule"])


def format_table(df: pl.DataFrame, limit: int | None = None) -> str:
    """Plain aligned text (no terminal-width tricks, so it pastes into a review)."""
    rows = df.head(limit) if limit else df
    cols = rows.columns
    cells = [[str(v) for v in r] for r in rows.iter_rows()]
    widths = [max([len(c)] + [len(r[i]) for r in cells]) for i, c in enumerate(cols)]
    line = lambda vals: "  ".join(v.ljust(w) for v, w in zip(vals, widths)).rstrip()
    out = [line(cols), line(["-" * w for w in widths])] + [line(r) for r in cells]
    if limit and df.height > limit:
        out.append(f"... {df.height - limit} more")
    return "\n".join(out)


def _crop(image: np.ndarray, x: float, y: float, w: float, h: float) -> np.ndarray:
    """A square window around the box (three box sizes, at least MIN_CROP), box drawn, scaled to TILE."""
    side = int(max(MIN_CROP, 3 * max(w, h)))
    cx, cy = x + w / 2, y + h / 2
    x0, y0 = int(round(cx - side / 2)), int(round(cy - side / 2))
    canvas = np.zeros((side, side), np.uint8)
    H, W = image.shape[:2]
    sx0, sy0, sx1, sy1 = max(0, x0), max(0, y0), min(W, x0 + side), min(H, y0 + side)
    if sx1 > sx0 and sy1 > sy0:
        canvas[sy0 - y0:sy1 - y0, sx0 - x0:sx1 - x0] = image[sy0:sy1, sx0:sx1]
    tile = cv2.cvtColor(cv2.resize(canvas, (TILE, TILE), interpolation=cv2.INTER_NEAREST), cv2.COLOR_GRAY2BGR)
    s = TILE / side
    p0 = (int(round((x - x0) * s)), int(round((y - y0) * s)))
    p1 = (int(round((x + w - x0) * s)), int(round((y + h - y0) * s)))
    cv2.rectangle(tile, p0, p1, (0, 0, 255), 1)
    return tile


def _caption(tile: np.ndarray, lines: list[str]) -> np.ndarray:
    out = np.full((TILE + CAPTION, TILE, 3), 255, np.uint8)
    out[:TILE] = tile
    for i, text in enumerate(lines):
        cv2.putText(out, text[:32], (3, TILE + 13 + 15 * i), cv2.FONT_HERSHEY_SIMPLEX, 0.36, (0, 0, 0), 1, cv2.LINE_AA)
    return out


def gallery(fixes: pl.DataFrame, objects: pl.DataFrame, frames: pl.DataFrame, raw_root: str | Path, out: str | Path,
            *, columns: int = 6, limit: int = 48) -> dict[str, int]:
    """Draws the contact sheet to ``out`` (PNG); a missing image gives a grey tile that says so."""
    rows = (fixes.sort(["part", "flight_id", "frame", "object_id", "rule"]).head(limit)
            .join(objects.select("part", "flight_id", "frame", "object_id", "x", "y", "w", "h"),
                  on=["part", "flight_id", "frame", "object_id"], how="left")
            .join(frames.select("part", "flight_id", "frame", "time_ns"), on=["part", "flight_id", "frame"], how="left")
            .sort(["part", "flight_id", "frame", "object_id", "rule"]))
    tiles, missing = [], 0
    for r in rows.iter_rows(named=True):
        image = None
        if r["time_ns"] is not None:
            path = Path(raw_root) / image_key(r["part"], r["flight_id"], r["time_ns"])
            image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE) if path.is_file() else None
        if image is None or r["x"] is None:
            missing += 1
            tile = np.full((TILE, TILE, 3), 200, np.uint8)
            cv2.putText(tile, "image missing", (30, TILE // 2), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
        else:
            tile = _crop(image, r["x"], r["y"], r["w"], r["h"])
        change = f"{r['before']} -> {r['after']}" if r["before"] != r["after"] else f"{r['before']} (as is)"
        tiles.append(_caption(tile, [f"{r['object_id']} f{r['frame']} {r['rule']}", change]))
    if not tiles:
        tiles = [_caption(np.full((TILE, TILE, 3), 255, np.uint8), ["no fixes or flags"])]
    columns = max(1, min(columns, len(tiles)))
    blank = np.full_like(tiles[0], 255)
    tiles += [blank] * (-len(tiles) % columns)
    sheet = np.vstack([np.hstack(tiles[i:i + columns]) for i in range(0, len(tiles), columns)])
    with atomic_path(out) as tmp:
        if not cv2.imwrite(str(tmp), sheet):
            raise OSError(f"could not write {out}")
    return {"tiles": len(rows), "missing_images": missing}
