"""DVC stage ``tables``: the paper's three tables from results/metrics and results/runtime ->
``results/tables/{00_results,01_results_interpolation,02_performance}.{tex,md,csv}`` and ``results/REPORT.md``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from pipeline.params import load_params
from pipeline.report import render_report
from pipeline.tables import TableInputs, build_tables, load_json_dir, write_table

RESULTS = Path("results")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m stages.tables", description=__doc__.splitlines()[0])
    parser.add_argument("--params", default="params.yaml", help="params file (default: params.yaml)")
    args = parser.parse_args(argv)
    params = load_params(args.params)
    cfg = params.get("tables") or {}
    inputs = TableInputs(
        metrics=load_json_dir(RESULTS / "metrics"),
        runtime=load_json_dir(RESULTS / "runtime"),
        interpolation_variant=cfg.get("interpolation_variant", "cls_sa_sl1"),
        sinfit_runtime=cfg.get("sinfit_runtime", "cls_sa_sl1_sinfit"),
    )
    tables = build_tables(inputs)
    for table in tables:
        write_table(table, RESULTS / "tables")
    figures = sorted(str(p.relative_to(RESULTS)) for p in (RESULTS / "figures").glob("*.png"))
    datasheet = RESULTS / "datasheet.md"
    report = render_report(tables, inputs.metrics, inputs.runtime, params, figures,
                           datasheet.read_text(encoding="utf-8") if datasheet.exists() else None)
    (RESULTS / "REPORT.md").write_text(report, encoding="utf-8")
    print(f"tables: {', '.join(t.name for t in tables)} -> {RESULTS / 'tables'}; report -> {RESULTS / 'REPORT.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
