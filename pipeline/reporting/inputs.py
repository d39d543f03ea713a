"""What the ``tables`` stage reads, gathered for ``build_tables`` (``TableInputs``) and ``render_report``
(``ReportInputs``): every registered variant's metrics and bootstrap JSON of every training seed (params ``seeds``),
the claims checked (every kind but the measured ones), the training curves of every seed, the figures and the
datasheet. No runtime JSON: measured milliseconds are the ``runtime`` stage's (results/RUNTIME.md).
Everything is read before anything is written, and a missing variant x seed file is an error naming it.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from pipeline.core.variants import frozen_variants, is_2d_only, training_seeds
from pipeline.reporting.claims import COMPUTED_KINDS, RunResults, check_claims, load_claims
from pipeline.reporting.tables_config import TablesConfig
from pipeline.reporting.training_curves import read_seed_curves
from pipeline.reporting.paper_tables import TableInputs
from pipeline.reporting.report import ReportInputs
from pipeline.reporting.over_seeds import aggregate_all, read_seeded
from pipeline.reporting.table import Table

# The params sections REPORT.md shows: the data source, the profile, the training seeds.
REPORT_PARAMS = ("download", "profile", "seeds")


def read_table_inputs(params: dict[str, Any], cfg: TablesConfig, *, metrics: Path, bootstrap: Path,
                      file: str = "params.yaml") -> TableInputs:
    """Tables 00 and 01's inputs: every registered variant x seed's metrics and bootstrap JSON (the draws checked
    to be paired), folded per variant over its seeds."""
    variants = params.get("variants") or {}
    results = read_seeded(metrics, bootstrap, list(variants), training_seeds(params, file=file))
    return TableInputs(metrics=aggregate_all(results), metrics_dir=str(metrics),
                       interpolation_variant=cfg.interpolation_variant, variants=variants, results=results)


def read_report_inputs(params: dict[str, Any], cfg: TablesConfig, tables: list[Table], inputs: TableInputs, *,
                       curves: Path, figures: Path, datasheet: Path, per_range_png: Path, learning_curves_png: Path,
                       report: Path) -> ReportInputs:
    """REPORT.md's inputs; the figures' paths relative to the ``report``'s folder."""
    variants = params.get("variants") or {}
    claims = load_claims(variants=set(variants), kinds=COMPUTED_KINDS)
    run = RunResults(inputs.results, frozen=frozen_variants(params))
    two_d = tuple(v for v in variants if is_2d_only(variants, v))

    def linked(path: Path) -> str:
        return os.path.relpath(path, report.parent)

    return ReportInputs(
        tables=tables, metrics=inputs.metrics,
        params={key: params[key] for key in REPORT_PARAMS if key in params},
        figures=sorted(linked(p) for p in figures.glob("*.png")),
        datasheet=datasheet.read_text(encoding="utf-8") if datasheet.exists() else None,
        results=inputs.results, claims=check_claims(claims, run), per_range=linked(per_range_png),
        curves=read_seed_curves(curves, list(variants), list(inputs.results.seeds)),
        learning_curves=linked(learning_curves_png), detectors=two_d,
        depth_variants=tuple(v for v in variants if v not in two_d))
