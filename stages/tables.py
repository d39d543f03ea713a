"""DVC stage ``tables``: the paper's three tables from results/metrics, results/bootstrap and results/runtime ->
``results/tables/{00_results,01_results_interpolation,02_performance}.{tex,md,csv}`` (with ``tables.latex_intervals``
also ``*_pm.tex``), ``results/per_range/per_range.{csv,png}`` and ``results/REPORT.md`` (paired comparisons, the
paper's claims of ``pipeline/claims.yaml`` checked, the training curves of ``results/curves``). Table 02's rows are
params.yaml ``runtime.models``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from pipeline.claims import RunResults, check_claims, load_claims
from pipeline.comparisons import check_paired
from pipeline.curves import read_curves
from pipeline.errors import AOTFormatError
from pipeline.params import ParamsError, load_params
from pipeline.plots import write_per_range
from pipeline.report import render_report
from pipeline.seeds import load_seed_record
from pipeline.tables import TableInputs, build_tables, load_json_dir, runtime_rows, tables_config, write_table

RESULTS = Path("results")


def frozen_variants(params: dict) -> frozenset[str]:
    """Variants trained with the detector frozen (``trainable: depth_head``, their own or the train section's)."""
    default = (params.get("train") or {}).get("trainable", "all")
    return frozenset(name for name, v in (params.get("variants") or {}).items()
                     if ((v or {}).get("train") or {}).get("trainable", default) == "depth_head")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m stages.tables", description=__doc__.splitlines()[0])
    parser.add_argument("--params", default="params.yaml", help="params file (default: params.yaml)")
    args = parser.parse_args(argv)
    try:
        params = load_params(args.params)
        cfg = tables_config(params.get("tables"), file=args.params)
        variants = params.get("variants") or {}
        metrics = {k: v for k, v in load_json_dir(RESULTS / "metrics").items() if k in variants}
        bootstrap = {k: v for k, v in load_json_dir(RESULTS / "bootstrap").items() if k in variants}
        check_paired(bootstrap, str(RESULTS / "bootstrap"))
        rows = runtime_rows(params.get("runtime"), variants, file=args.params)   # table 02's rows
        inputs = TableInputs(metrics=metrics, runtime=load_json_dir(RESULTS / "runtime"),
                             interpolation_variant=cfg.interpolation_variant, sinfit_runtime=cfg.sinfit_runtime,
                             variants=variants, bootstrap=bootstrap, runtime_rows=rows)
        tables = build_tables(inputs)
        claims = load_claims(variants=set(variants))
        curves = read_curves(RESULTS / "curves", list(variants))
        seeds = load_seed_record(cfg.seeds_record)
    except (AOTFormatError, ParamsError) as exc:
        print(f"tables: error: {exc}", file=sys.stderr)
        return 2
    for table in tables:
        write_table(table, RESULTS / "tables", cfg.latex_intervals)
    verdicts = check_claims(claims, RunResults(metrics, bootstrap, inputs.runtime, frozen_variants(params)))
    per_range = write_per_range(metrics, [r.variant for r in tables[0].rows], RESULTS / "per_range")
    figures = sorted(str(p.relative_to(RESULTS)) for p in (RESULTS / "figures").glob("*.png"))
    datasheet = RESULTS / "datasheet.md"
    report = render_report(tables, inputs.metrics, inputs.runtime, params, figures,
                           datasheet.read_text(encoding="utf-8") if datasheet.exists() else None,
                           bootstrap=bootstrap, claims=verdicts, per_range=str(per_range[1].relative_to(RESULTS)),
                           curves=curves, seeds=seeds, seeds_source=cfg.seeds_record)
    (RESULTS / "REPORT.md").write_text(report, encoding="utf-8")
    held = sum(v.verdict == "holds" for v in verdicts)
    print(f"tables: {', '.join(t.name for t in tables)} -> {RESULTS / 'tables'}; report -> {RESULTS / 'REPORT.md'} "
          f"({held} of {len(verdicts)} of the paper's claims hold)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
