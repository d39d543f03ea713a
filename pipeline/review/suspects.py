"""The suspects queue: ranked candidates for label review, each with its evidence (docs/REVIEW.md).

The checks live in pipeline.review.physics (model-free, one label), pipeline.review.tracks (model-free, a whole
track or two tracks) and pipeline.review.model_checks (after training). Each check gives every suspect row a ratio
r >= 1: how many times past that check's threshold its evidence lies (a robust z against its threshold, a
log-ratio against its factor, a displacement against what the object can fly, cleanlab's threshold over its
quality). The score maps it onto [0, 1] the same way for every check:

    score = r / (1 + r)     (0.5 exactly at the threshold, 0.75 at 3x, 0.91 at 10x, 1 for r = infinity)

so scores are comparable across checks. The queue has one row per suspect label -- an object-frame, or a whole
track (frame null) -- so a reviewer's budget is spent on labels, not on checks: the rows of several checks on one
label become one row (the best score; ``checks`` names them all), and a row whose suggestion spans frames (a whole
track, a stretch, an id switch) takes in the per-frame rows of the same track and field on those frames. Rank 1 is
the highest score; ties go by part, flight_id, frame (whole track rows first), object_id, check: same inputs ->
same bytes.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import polars as pl

from pipeline.core.atomic import write_text_atomic
from pipeline.core import markdown
from pipeline.curation.schemas import write_table
from pipeline.core.params import ParamsError, check_keys, config_from_section
from pipeline.review.model_checks import (ModelOptions, depth_disagrees, detector_disagrees, detector_overlooked,
                                          read_variant_predictions, track_class)
from pipeline.review.queue import SUSPECTS
from pipeline.review.physics import PHYSICS_CHECKS, ROW_SCHEMA, SUSPECT_COLUMNS, Labels, PhysicsOptions, with_names
from pipeline.review.tracks import TRACK_CHECKS, TrackOptions

MODEL_CHECKS = ("detector_disagrees", "detector_overlooked", "track_class", "depth_disagrees")
CHECKS = (*PHYSICS_CHECKS, *TRACK_CHECKS, *MODEL_CHECKS)
MODEL_FREE = (*PHYSICS_CHECKS, *TRACK_CHECKS)
# The label field a suggestion changes: a row that spans frames takes in the per-frame rows of the same field.
FIELD_OF = {"set_range": "range", "remove_range": "range", "set_class": "class", "set_box": "box",
            "drop_object": "object"}
FIELD_OF_CHECK = {"track_gap": "object", "detector_overlooked": "object"}   # rows without a suggestion


@dataclass(frozen=True)
class SuspectsOptions:
    """params.yaml ``suspects`` (read strictly): the camera, the thresholds of every check, the Markdown's length."""
    hfov_deg: float | None = None
    top_n: int = 30
    crossfit_folds: int = 0
    physics: PhysicsOptions = PhysicsOptions()
    tracks: TrackOptions = TrackOptions()
    model: ModelOptions = ModelOptions()


@dataclass(frozen=True)
class _Top:
    hfov_deg: float | None = None
    top_n: int = 30
    crossfit_folds: int = 0   # read by models/crossfit.py (the crossfit stage); 0: the train split gets no model rows


_KEYS = {"top": {f.name for f in fields(_Top)}, "physics": {f.name for f in fields(PhysicsOptions)},
         "tracks": {f.name for f in fields(TrackOptions)}, "model": {f.name for f in fields(ModelOptions)}}


def suspects_options(cfg: Mapping[str, Any] | None, file: str = "params.yaml") -> SuspectsOptions:
    """The section as options: unknown keys, wrong types and out-of-range values are a ParamsError."""
    cfg = check_keys(cfg, set().union(*_KEYS.values()), "suspects", file)
    part = {g: {k: v for k, v in cfg.items() if k in names} for g, names in _KEYS.items()}
    top = config_from_section(_Top, part["top"], "suspects", file=file)
    opts = SuspectsOptions(hfov_deg=top.hfov_deg, top_n=top.top_n, crossfit_folds=top.crossfit_folds,
                           physics=config_from_section(PhysicsOptions, part["physics"], "suspects", file=file),
                           tracks=config_from_section(TrackOptions, part["tracks"], "suspects", file=file),
                           model=config_from_section(ModelOptions, part["model"], "suspects", file=file))
    v = {**asdict(opts.physics), **asdict(opts.tracks), **asdict(opts.model), "top_n": opts.top_n,
         "hfov_deg": opts.hfov_deg, "crossfit_folds": opts.crossfit_folds}
    rules = {
        "> 1": ("size_min_factor", "range_min_factor", "depth_min_factor", "track_min_factor", "box_size_factor",
                "placeholder_min_factor", "switch_factor"),
        "> 0": ("size_min_z", "box_max_rate_deg_s", "box_noise_px", "range_noise_m", "track_offset_min_m",
                "spike_accel_mps2",
                "track_offset_min_z", "box_shift_factor", "box_min_side_px", "box_max_gap_s", "gap_max_s"),
        ">= 0": ("box_object_speed_mps", "range_max_rate_mps", "top_n", "seed"),
        ">= 1": ("size_min_objects", "range_window", "depth_min_variants", "stretch_max_frames", "track_min_frames",
                 "track_class_min_frames"),
        "in (0, 1]": ("detector_max_quality", "depth_match_iou", "overlooked_min_iou"),
        "in [0, 1]": ("detector_swap_min_score", "detector_box_min_score", "depth_min_score", "vote_min_score",
                      "vote_min_iou", "overlooked_min_score"),
        "in [0.5, 1)": ("track_class_min_share",),
    }
    test = {"> 1": lambda x: x > 1, "> 0": lambda x: x > 0, ">= 0": lambda x: x >= 0, ">= 1": lambda x: x >= 1,
            "in (0, 1]": lambda x: 0 < x <= 1, "in [0, 1]": lambda x: 0 <= x <= 1,
            "in [0.5, 1)": lambda x: 0.5 <= x < 1}
    for rule, names in rules.items():
        for name in names:
            if not test[rule](v[name]):
                raise ParamsError(f"{file}: suspects.{name}: must be {rule}, got {v[name]!r}")
    if v["crossfit_folds"] == 1:
        raise ParamsError(f"{file}: suspects.crossfit_folds: 0 (none) or at least 2 folds, got 1")
    if v["hfov_deg"] is not None and not 0.5 <= v["hfov_deg"] <= 179:
        raise ParamsError(f"{file}: suspects.hfov_deg: must lie in [0.5, 179] degrees or be null, got {v['hfov_deg']!r}")
    return opts


def physics_suspects(labels: Labels, opts: PhysicsOptions, tracks: TrackOptions = TrackOptions()) -> pl.DataFrame:
    """Every model-free check's rows (labels from pipeline.review.physics.prepare_objects): one label's physics,
    then the track checks (those that compare tracks or look for gaps need ``labels.frames``)."""
    rows = [check(labels.objects, opts) for check in PHYSICS_CHECKS.values()]
    rows += [TRACK_CHECKS["range_stretch"](labels, tracks, opts.range_max_rate_mps, opts.range_noise_m,
                                           opts.range_min_factor),
             TRACK_CHECKS["track_range"](labels, tracks, size_min_objects=opts.size_min_objects),
             TRACK_CHECKS["placeholder_small"](labels, tracks, size_min_objects=opts.size_min_objects)]
    rows += [TRACK_CHECKS[c](labels, tracks) for c in ("box_outlier", "id_switch", "id_fragment", "short_track",
                                                       "track_gap")]
    return with_names(pl.concat(rows), labels.tracks)


def model_suspects(labels: Labels, predictions_root: str | Path, variants: Mapping[str, Any],
                   opts: ModelOptions, *, tracks: TrackOptions = TrackOptions(), crossfit: str | Path | None = None,
                   file: str = "params.yaml") -> pl.DataFrame:
    """The model-assisted rows: cleanlab, the track's votes and the overlooked objects on
    ``opts.detector_variant``'s detections, depth on every depth variant; the train split too where ``crossfit``
    holds its out-of-sample predictions. Every variant of the registry must have its predictions folder (a missing
    one is an AOTFormatError)."""
    from pipeline.core.variants import is_2d_only

    if opts.detector_variant not in variants:
        raise ParamsError(f"{file}: suspects.detector_variant {opts.detector_variant!r} is not a variant "
                          f"(known: {', '.join(sorted(variants))})")
    preds = {v: read_variant_predictions(predictions_root, v, opts.seed, crossfit) for v in sorted(variants)}
    depth = {v: p for v, p in preds.items() if not is_2d_only(variants, v, file=file)}
    detector = preds[opts.detector_variant]
    rows = pl.concat([detector_disagrees(labels, detector, opts), track_class(labels, detector, opts),
                      detector_overlooked(labels, detector, opts, tracks), depth_disagrees(labels, depth, opts)])
    return with_names(rows, labels.tracks)


def _field(action: str | None, check: str) -> str | None:
    return FIELD_OF.get(action) if action is not None else FIELD_OF_CHECK.get(check)


def _merge(rows: list[dict]) -> dict:
    """Several checks' rows on one label -> one row: the best score's check and evidence, every check named, the
    suggestion of the best row that has one."""
    rows = sorted(rows, key=lambda r: (-r["score"], r["check"]))
    best = rows[0]
    out = dict(best)
    named = []
    for r in rows:
        named += [r["check"], *r.get("_took", [])]
    out["checks"] = ",".join(dict.fromkeys(named))
    suggesting = next((r for r in rows if r["suggested_action"] is not None), None)
    if suggesting is not None:
        out.update(suggested_action=suggesting["suggested_action"], suggested_value=suggesting["suggested_value"],
                   decisions=suggesting["decisions"])
    also = [f"{r['check']} ({r['score']:.2f})" for r in rows[1:]]
    took = [c for r in rows for c in r.get("_took", [])]
    if also:
        out["evidence"] += "; also found by " + ", ".join(also)
    if took:
        counts = {c: took.count(c) for c in dict.fromkeys(took)}
        out["evidence"] += "; takes in " + ", ".join(f"{n} {c} row(s)" for c, n in counts.items())
    return out


def one_row_per_label(rows: pl.DataFrame) -> list[dict]:
    """The checks' rows -> one dict per suspect label (see the module doc), scores set, not yet sorted."""
    score = pl.when(pl.col("ratio").is_infinite()).then(1.0).otherwise(pl.col("ratio") / (1 + pl.col("ratio")))
    items = rows.with_columns(score.alias("score")).sort("part", "flight_id", "object_id", "frame", "check",
                                                         nulls_last=False).to_dicts()
    for r in items:
        r["decisions"] = list(r["decisions"] or [])
        r["_field"] = _field(r["suggested_action"], r["check"])
    spans: dict[tuple, list[tuple[set | None, dict]]] = {}
    for r in items:
        if r["frame"] is None or len(r["decisions"]) > 1:
            covered = None if r["frame"] is None else {d["frame"] for d in r["decisions"]} | {r["frame"]}
            spans.setdefault((r["part"], r["flight_id"], r["object_id"], r["_field"]), []).append((covered, r))
    kept = []
    for r in items:
        span_rows = spans.get((r["part"], r["flight_id"], r["object_id"], r["_field"]), [])
        owner = None
        if r["frame"] is not None and len(r["decisions"]) <= 1:
            owner = next((s for covered, s in span_rows if covered is None or r["frame"] in covered), None)
        if owner is None:
            kept.append(r)
            continue
        owner.setdefault("_took", []).append(r["check"])
        owner["score"] = max(owner["score"], r["score"])
    groups: dict[tuple, list[dict]] = {}
    for r in kept:
        groups.setdefault((r["part"], r["flight_id"], r["frame"], r["object_id"]), []).append(r)
    return [_merge(g) for g in groups.values()]


def rank_suspects(rows: pl.DataFrame) -> pl.DataFrame:
    """Rows of any checks -> the queue: one row per label, score = r / (1 + r), most suspect first, rank 1..N."""
    merged = one_row_per_label(rows.select(SUSPECT_COLUMNS).cast(ROW_SCHEMA)) if rows.height else []
    names = [n for n in SUSPECTS.names if n != "rank"]
    table = pl.DataFrame([{k: r[k] for k in names} for r in merged],
                         schema={**ROW_SCHEMA, "checks": pl.String, "score": pl.Float64}, orient="row") \
        if merged else pl.DataFrame(schema={**ROW_SCHEMA, "checks": pl.String, "score": pl.Float64})
    return (table.sort(["score", "part", "flight_id", "frame", "object_id", "check"],
                       descending=[True, False, False, False, False, False], nulls_last=False)
            .with_row_index("rank", offset=1)
            .with_columns(pl.col("rank").cast(pl.Int64))
            .select(SUSPECTS.names))


def write_queue(parquet: str | Path, markdown: str | Path, queue: pl.DataFrame, *, top_n: int,
                model_checks: bool) -> None:
    write_table(parquet, queue.to_arrow(), SUSPECTS)
    write_text_atomic(markdown, summary_markdown(queue, top_n=top_n, model_checks=model_checks))


def _cell(value: Any) -> str:
    text = "" if value is None else (f"{value:.3f}" if isinstance(value, float) else str(value))
    return text.replace("|", "\\|").replace("\n", " ")


def summary_markdown(queue: pl.DataFrame, *, top_n: int, model_checks: bool) -> str:
    """The queue's counts per check and its first ``top_n`` rows as Markdown (no paths, no times)."""
    lines = ["# Suspect labels", "",
             f"{queue.height} suspects, ranked by score = r / (1 + r) (r: how many times past its check's threshold "
             "the evidence lies; 0.5 at the threshold). Decide them in `review/decisions.csv` (docs/REVIEW.md)."]
    if not model_checks:
        lines += ["", "Model-free checks only (the model-assisted checks were not run)."]
    named = queue.select(pl.col("checks").str.split(",").alias("check"), "score").explode("check")
    counts = {r["check"]: r for r in named.group_by("check").agg(pl.len().alias("n"), pl.col("score").max()
                                                                  .alias("max")).iter_rows(named=True)}
    rows = [["physics" if check in MODEL_FREE else "model", check, counts[check]["n"] if check in counts else 0,
             _cell(counts[check]["max"]) if check in counts else "--"]
            for check in CHECKS if check in MODEL_FREE or model_checks]
    lines += ["", "## Counts per check", "", "Rows whose label the check found (a row can name several checks).", "",
              *markdown.table(["source", "check", "suspects", "max score"], rows, "llrr")]
    cols = ["rank", "score", "checks", "part", "flight_id", "frame", "object_id", "class", "split", "evidence",
            "suggested_action", "suggested_value"]
    lines += ["", f"## Top {min(top_n, queue.height)}", "",
              *markdown.table(cols, [[_cell(row[c]) for c in cols] for row in queue.head(top_n).iter_rows(named=True)])]
    return "\n".join(lines) + "\n"


__all__ = ["SUSPECTS", "SUSPECT_COLUMNS", "SuspectsOptions", "suspects_options", "physics_suspects",
           "model_suspects", "one_row_per_label", "rank_suspects", "write_queue", "summary_markdown"]
