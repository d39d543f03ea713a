"""The suspects queue: ranked candidates for label review, each with its evidence (docs/REVIEW.md).

The checks live in pipeline.review.physics (model-free) and pipeline.review.model_checks (after training). Each
check gives every suspect row a ratio r >= 1: how many times past that check's threshold its evidence lies
(a robust z against its threshold, a log-ratio against its factor, a displacement against what the object can
fly, cleanlab's threshold over its quality). The score maps it onto [0, 1] the same way for every check:

    score = r / (1 + r)     (0.5 exactly at the threshold, 0.75 at 3x, 0.91 at 10x, 1 for r = infinity)

so scores are comparable across checks. Rank 1 is the highest score; ties go by part, flight_id, frame (whole
track rows first), object_id, check: same inputs -> same bytes. An object-frame found by several checks has one
row per check.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import polars as pl

from pipeline.core.atomic import write_text_atomic
from pipeline.curation.schemas import write_table
from pipeline.core.params import ParamsError, check_keys, config_from_section
from pipeline.review.model_checks import ModelOptions, depth_disagrees, detector_disagrees, read_variant_predictions
from pipeline.review.queue import SUSPECTS
from pipeline.review.physics import PHYSICS_CHECKS, SUSPECT_COLUMNS, Labels, PhysicsOptions, with_names

CHECKS = (*PHYSICS_CHECKS, "detector_disagrees", "depth_disagrees")


@dataclass(frozen=True)
class SuspectsOptions:
    """params.yaml ``suspects`` (read strictly): the camera, the thresholds of every check, the Markdown's length."""
    hfov_deg: float | None = None
    top_n: int = 30
    physics: PhysicsOptions = PhysicsOptions()
    model: ModelOptions = ModelOptions()


@dataclass(frozen=True)
class _Top:
    hfov_deg: float | None = None
    top_n: int = 30


_KEYS = {"top": {f.name for f in fields(_Top)}, "physics": {f.name for f in fields(PhysicsOptions)},
         "model": {f.name for f in fields(ModelOptions)}}


def suspects_options(cfg: Mapping[str, Any] | None, file: str = "params.yaml") -> SuspectsOptions:
    """The section as options: unknown keys, wrong types and out-of-range values are a ParamsError."""
    cfg = check_keys(cfg, _KEYS["top"] | _KEYS["physics"] | _KEYS["model"], "suspects", file)
    part = {g: {k: v for k, v in cfg.items() if k in names} for g, names in _KEYS.items()}
    top = config_from_section(_Top, part["top"], "suspects", file=file)
    opts = SuspectsOptions(hfov_deg=top.hfov_deg, top_n=top.top_n,
                           physics=config_from_section(PhysicsOptions, part["physics"], "suspects", file=file),
                           model=config_from_section(ModelOptions, part["model"], "suspects", file=file))
    v = {**asdict(opts.physics), **asdict(opts.model), "top_n": opts.top_n, "hfov_deg": opts.hfov_deg}
    rules = {
        "> 1": ("size_min_factor", "range_min_factor", "depth_min_factor"),
        "> 0": ("size_min_z", "box_max_rate_deg_s", "box_noise_px", "range_noise_m"),
        ">= 0": ("box_object_speed_mps", "range_max_rate_mps", "top_n", "seed"),
        ">= 1": ("size_min_objects", "range_window", "depth_min_variants"),
        "in (0, 1]": ("detector_max_quality", "depth_match_iou"),
        "in [0, 1]": ("detector_swap_min_score", "detector_box_min_score", "depth_min_score"),
    }
    test = {"> 1": lambda x: x > 1, "> 0": lambda x: x > 0, ">= 0": lambda x: x >= 0, ">= 1": lambda x: x >= 1,
            "in (0, 1]": lambda x: 0 < x <= 1, "in [0, 1]": lambda x: 0 <= x <= 1}
    for rule, names in rules.items():
        for name in names:
            if not test[rule](v[name]):
                raise ParamsError(f"{file}: suspects.{name}: must be {rule}, got {v[name]!r}")
    if v["hfov_deg"] is not None and not 0.5 <= v["hfov_deg"] <= 179:
        raise ParamsError(f"{file}: suspects.hfov_deg: must lie in [0.5, 179] degrees or be null, got {v['hfov_deg']!r}")
    return opts


def physics_suspects(labels: Labels, opts: PhysicsOptions) -> pl.DataFrame:
    """Every model-free check's rows (labels from pipeline.review.physics.prepare_objects)."""
    return with_names(pl.concat([check(labels.objects, opts) for check in PHYSICS_CHECKS.values()]), labels.tracks)


def model_suspects(labels: Labels, predictions_root: str | Path, variants: Mapping[str, Any],
                   opts: ModelOptions, *, file: str = "params.yaml") -> pl.DataFrame:
    """The model-assisted rows: cleanlab on ``opts.detector_variant``'s detections, depth on every depth variant.
    Every variant of the registry must have its predictions folder (a missing one is an AOTFormatError)."""
    from pipeline.core.variants import is_2d_only

    if opts.detector_variant not in variants:
        raise ParamsError(f"{file}: suspects.detector_variant {opts.detector_variant!r} is not a variant "
                          f"(known: {', '.join(sorted(variants))})")
    preds = {v: read_variant_predictions(predictions_root, v, opts.seed) for v in sorted(variants)}
    depth = {v: p for v, p in preds.items() if not is_2d_only(variants, v, file=file)}
    rows = pl.concat([detector_disagrees(labels, preds[opts.detector_variant], opts),
                      depth_disagrees(labels, depth, opts)])
    return with_names(rows, labels.tracks)


def rank_suspects(rows: pl.DataFrame) -> pl.DataFrame:
    """Rows of any checks -> the queue: score = r / (1 + r), sorted most suspect first, rank 1..N."""
    score = pl.when(pl.col("ratio").is_infinite()).then(1.0).otherwise(pl.col("ratio") / (1 + pl.col("ratio")))
    return (rows.with_columns(score.alias("score"))
            .sort(["score", "part", "flight_id", "frame", "object_id", "check"],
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
    lines += ["", "## Counts per check", "", "| source | check | suspects | max score |", "|---|---|---:|---:|"]
    counts = {r["check"]: r for r in queue.group_by("check").agg(pl.len().alias("n"), pl.col("score").max()
                                                                  .alias("max")).iter_rows(named=True)}
    for check in CHECKS:
        if check in PHYSICS_CHECKS or model_checks:
            row = counts.get(check)
            source = "physics" if check in PHYSICS_CHECKS else "model"
            lines.append(f"| {source} | {check} | {row['n'] if row else 0} | "
                         f"{_cell(row['max']) if row else '--'} |")
    cols = ["rank", "score", "check", "part", "flight_id", "frame", "object_id", "class", "split", "evidence",
            "suggested_action", "suggested_value"]
    lines += ["", f"## Top {min(top_n, queue.height)}", "", "| " + " | ".join(cols) + " |",
              "|" + "---|" * len(cols)]
    for row in queue.head(top_n).iter_rows(named=True):
        lines.append("| " + " | ".join(_cell(row[c]) for c in cols) + " |")
    return "\n".join(lines) + "\n"


__all__ = ["SUSPECTS", "SUSPECT_COLUMNS", "SuspectsOptions", "suspects_options", "physics_suspects",
           "model_suspects", "rank_suspects", "write_queue", "summary_markdown"]
