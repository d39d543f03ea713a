"""DVC stage ``tables``: the paper's tables 00 and 01, the per-range and learning-curve figures and
results/REPORT.md from the run's results over every training seed.

Reads every registered variant x seed of params ``seeds``: ``<metrics>/<variant>/seed<S>.json`` and
``<bootstrap>/<variant>/seed<S>.json`` (a missing one is an error naming it), the training curves
``<curves>/<variant>/seed<S>/``, the figures and the datasheet (the paths dvc.yaml's cmd passes) and params.yaml
(``tables``, ``seeds``, ``variants``). Every value is the mean over the seeds with its 95 % interval over seeds x
flights, every comparison and claim a paired difference over the same seeds and flight resamples
(``pipeline.metrics.hierarchical``). Writes ``{00_results,01_results_interpolation}.{tex,md,csv}`` (with
``tables.latex_intervals`` also ``*_pm.tex``), ``per_range.{csv,png}``, ``learning_curves.{csv,png}`` and REPORT.md
(its Acceptance section first: PASS or FAIL per target). No runtime JSON is read, so the outputs are
byte-reproducible: table 02 and the runtime claim are measured, and stage ``runtime`` writes them.
"""

from __future__ import annotations


from pipeline.core.atomic import write_text_atomic
from pipeline.core.params import load_params
from pipeline.reporting.tables_config import tables_config
from pipeline.reporting.inputs import read_report_inputs, read_table_inputs
from pipeline.reporting.learning_figure import CURVES_PNG, write_learning_curves
from pipeline.reporting.paper_tables import build_tables
from pipeline.reporting.per_range import PER_RANGE_PNG, write_per_range
from pipeline.reporting.render import write_table
from pipeline.reporting.report import render_report
from stages.common import add_paths, exit_stage, run_stage, stage_parser

INPUTS = ("metrics", "bootstrap", "curves", "figures", "datasheet")
OUTPUTS = ("tables-out", "per-range-out", "curves-out", "report-out")


def run(args) -> int:
    params = load_params(args.params)
    cfg = tables_config(params.get("tables"), file=args.params)
    inputs = read_table_inputs(params, cfg, metrics=args.metrics, bootstrap=args.bootstrap, file=args.params)
    tables = build_tables(inputs)
    report = read_report_inputs(params, cfg, tables, inputs, curves=args.curves, figures=args.figures,
                                datasheet=args.datasheet, per_range_png=args.per_range_out / PER_RANGE_PNG,
                                learning_curves_png=args.curves_out / CURVES_PNG, report=args.report_out)
    for table in tables:
        write_table(table, args.tables_out, cfg.latex_intervals)
    write_per_range(inputs.metrics, report.variants, args.per_range_out)
    detector = report.detector()
    write_learning_curves(report.curves, [] if detector is None else [detector], report.depth(), report.seeds,
                          args.curves_out)
    write_text_atomic(args.report_out, render_report(report))
    held = sum(v.verdict == "holds" for v in report.claims)
    print(f"tables: {', '.join(t.name for t in tables)} -> {args.tables_out}; report -> {args.report_out} "
          f"({len(report.variants)} variants x seeds {', '.join(map(str, report.seeds))}; {held} of "
          f"{len(report.claims)} of the paper's claims hold over seeds x flights)")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = stage_parser("tables", __doc__)
    add_paths(parser, *INPUTS, *OUTPUTS)
    return run_stage("tables", parser, run, argv)


if __name__ == "__main__":
    exit_stage(main())
