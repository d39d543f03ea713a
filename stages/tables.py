"""DVC stage ``tables``: the paper's three tables, the per-range figure and results/REPORT.md from the run's results.

Reads the metrics, bootstrap and runtime JSONs, the training curves, the figures and the datasheet (the paths
dvc.yaml's cmd passes) and params.yaml (``tables``, ``variants``, ``runtime.models``: table 02's rows); writes
``{00_results,01_results_interpolation,02_performance}.{tex,md,csv}`` (with ``tables.latex_intervals`` also
``*_pm.tex``), ``per_range.{csv,png}`` and REPORT.md (paired comparisons, the paper's claims of
``pipeline/reporting/claims.yaml`` checked, seed variance, training curves).
"""

from __future__ import annotations

import sys

from pipeline.core.params import load_params
from pipeline.reporting.config import tables_config
from pipeline.reporting.inputs import read_report_inputs, read_table_inputs
from pipeline.reporting.paper_tables import build_tables
from pipeline.reporting.per_range import PER_RANGE_PNG, write_per_range
from pipeline.reporting.render import write_table
from pipeline.reporting.report import render_report
from stages.common import add_paths, run_stage, stage_parser

INPUTS = ("metrics", "bootstrap", "runtime", "curves", "figures", "datasheet")
OUTPUTS = ("tables-out", "per-range-out", "report-out")


def run(args) -> int:
    params = load_params(args.params)
    cfg = tables_config(params.get("tables"), file=args.params)
    inputs = read_table_inputs(params, cfg, metrics=args.metrics, bootstrap=args.bootstrap, runtime=args.runtime,
                               file=args.params)
    tables = build_tables(inputs)
    report = read_report_inputs(params, cfg, tables, inputs, curves=args.curves, figures=args.figures,
                                datasheet=args.datasheet, per_range_png=args.per_range_out / PER_RANGE_PNG,
                                report=args.report_out)
    for table in tables:
        write_table(table, args.tables_out, cfg.latex_intervals)
    write_per_range(inputs.metrics, report.variants, args.per_range_out)
    args.report_out.write_text(render_report(report), encoding="utf-8")
    held = sum(v.verdict == "holds" for v in report.claims)
    print(f"tables: {', '.join(t.name for t in tables)} -> {args.tables_out}; report -> {args.report_out} "
          f"({held} of {len(report.claims)} of the paper's claims hold)")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = stage_parser("tables", __doc__)
    add_paths(parser, *INPUTS, *OUTPUTS)
    return run_stage("tables", parser, run, argv)


if __name__ == "__main__":
    sys.exit(main())
