"""DVC stage ``runtime_table``: the paper's table 02 (runtime) and results/RUNTIME.md, from the runtime JSONs.

Reads ``<runtime>/<row>.json`` of every row of params.yaml ``runtime.models`` (a row without its JSON, or a JSON no
row declares, is an error naming the file), ``variants`` (the 2D-only rule of the rows) and ``tables.sinfit_runtime``
(checked against the rows). Writes ``02_performance.{tex,md,csv}`` to ``--tables-out`` and RUNTIME.md: the table,
where each row was measured and the paper's runtime claims (claims.yaml kind ``runtime``) with their verdicts.
These are measurements, so they differ between runs and machines; keeping them in their own stage leaves the
``tables`` stage's outputs byte-reproducible.
"""

from __future__ import annotations

import sys

from pipeline.core.params import load_params
from pipeline.reporting.config import tables_config
from pipeline.reporting.render import write_table
from pipeline.reporting.runtime_table import read_runtime_inputs, render_runtime_report, runtime_summary, runtime_table
from stages.common import add_paths, run_stage, stage_parser

INPUTS = ("runtime",)
OUTPUTS = ("tables-out", "report-out")


def run(args) -> int:
    params = load_params(args.params)
    cfg = tables_config(params.get("tables"), file=args.params)
    inputs = read_runtime_inputs(params, cfg, args.runtime, file=args.params)
    table = runtime_table(inputs.runtime, inputs.rows, inputs.runtime_dir)
    write_table(table, args.tables_out)
    args.report_out.parent.mkdir(parents=True, exist_ok=True)
    args.report_out.write_text(render_runtime_report(table, inputs, str(args.tables_out)), encoding="utf-8")
    print(f"runtime_table: {table.name} -> {args.tables_out}; report -> {args.report_out} ({runtime_summary(inputs)})")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = stage_parser("runtime_table", __doc__)
    add_paths(parser, *INPUTS, *OUTPUTS)
    return run_stage("runtime_table", parser, run, argv)


if __name__ == "__main__":
    sys.exit(main())
