"""What the ``tables`` stage reads, gathered for ``build_tables`` (``TableInputs``) and ``render_report``
(``ReportInputs``): the run's JSONs (metrics, bootstrap, runtime, of the registered variants), the claims checked,
the training curves, the seed record, the figures and the datasheet. Everything is read before anything is written.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from pipeline.reporting.claims import RunResults, check_claims, load_claims
from pipeline.reporting.comparisons import check_paired
from pipeline.reporting.config import TablesConfig
from pipeline.reporting.curves import read_curves
from pipeline.reporting.paper_tables import TableInputs
from pipeline.reporting.report import ReportInputs
from pipeline.reporting.runtime_table import runtime_rows
from pipeline.reporting.seeds import load_seed_record
from pipeline.reporting.table import Table
from pipeline.core.variants import frozen_variants

# The params sections REPORT.md shows: the data source, the profile, and train.seed (the seed record's row).
REPORT_PARAMS = ("download", "profile", "train")


def load_json_dir(path: str | Path) -> dict[str, dict[str, Any]]:
    """Every ``<name>.json`` of a folder by name (sorted); a missing folder is empty (rows print "--")."""
    folder = Path(path)
    if not folder.is_dir():
        return {}
    return {p.stem: json.loads(p.read_text(encoding="utf-8")) for p in sorted(folder.glob("*.json"))}


def read_table_inputs(params: dict[str, Any], cfg: TablesConfig, *, metrics: Path, bootstrap: Path, runtime: Path,
                      file: str = "params.yaml") -> TableInputs:
    """The three tables' inputs: the registered variants' metrics and bootstrap JSONs (their draws checked to be
    paired), every runtime JSON, and table 02's rows (params ``runtime.models``)."""
    variants = params.get("variants") or {}
    scores = {k: v for k, v in load_json_dir(metrics).items() if k in variants}
    boot = {k: v for k, v in load_json_dir(bootstrap).items() if k in variants}
    check_paired(boot, str(bootstrap))
    rows = runtime_rows(params.get("runtime"), variants, file=file)
    return TableInputs(metrics=scores, runtime=load_json_dir(runtime), metrics_dir=str(metrics),
                       runtime_dir=str(runtime),
                       interpolation_variant=cfg.interpolation_variant, sinfit_runtime=cfg.sinfit_runtime,
                       variants=variants, bootstrap=boot, runtime_rows=rows)


def read_report_inputs(params: dict[str, Any], cfg: TablesConfig, tables: list[Table], inputs: TableInputs, *,
                       curves: Path, figures: Path, datasheet: Path, per_range_png: Path,
                       report: Path) -> ReportInputs:
    """REPORT.md's inputs; the figures' and the per-range figure's paths relative to the ``report``'s folder."""
    variants = params.get("variants") or {}
    claims = load_claims(variants=set(variants))
    run = RunResults(inputs.metrics, inputs.bootstrap, inputs.runtime, frozen_variants(params))

    def linked(path: Path) -> str:
        return os.path.relpath(path, report.parent)

    return ReportInputs(
        tables=tables, metrics=inputs.metrics, runtime=inputs.runtime,
        params={key: params[key] for key in REPORT_PARAMS if key in params},
        figures=sorted(linked(p) for p in figures.glob("*.png")),
        datasheet=datasheet.read_text(encoding="utf-8") if datasheet.exists() else None,
        bootstrap=inputs.bootstrap, claims=check_claims(claims, run), per_range=linked(per_range_png),
        curves=read_curves(curves, list(variants)), seeds=load_seed_record(cfg.seeds_record),
        seeds_source=cfg.seeds_record)
