"""DVC stage ``fix_labels``: the label rules (pipeline.curation.rules), then the reviewers' decisions
(pipeline.curation.decisions, review/decisions.csv) -> fixed objects + the audit table.

Glitch runs are detected on ingest's full range tracks (data/interim/ranges.parquet: the frames outside the partial
set included) and applied to the ingested rows. A missing decisions file means no decisions, with a note.
"""

from __future__ import annotations

import sys
from pathlib import Path

from pipeline.curation.decisions import apply_decisions, read_decisions
from pipeline.curation.decisions import counts_by_action as decisions_by_action
from pipeline.curation.ranges import read_ranges
from pipeline.curation.rules import apply_rules, counts_by_action, counts_by_rule, fix_labels_options
from pipeline.curation.schemas import (CURATED_OBJECTS, FRAMES, LABEL_FIXES, OBJECTS, read_table, write_metrics,
                                      write_table)
from pipeline.core.errors import AOTFormatError
from pipeline.core.params import section
from stages.common import add_paths, exit_stage, run_stage, stage_parser


def fix_labels(args) -> None:
    opts = fix_labels_options(section("fix_labels", args.params), args.params)
    if not args.ranges.is_file():
        raise AOTFormatError("missing: ingest writes it (run `dvc repro ingest`)", file=str(args.ranges))
    decisions = []
    if Path(opts.decisions).is_file():
        decisions = read_decisions(opts.decisions)
    else:
        print(f"fix_labels: note: no {opts.decisions}; no reviewer decisions applied", file=sys.stderr)
    objects = read_table(args.objects, OBJECTS)
    fixed, audit = apply_rules(objects, read_table(args.frames, FRAMES), opts, ranges=read_ranges(args.ranges))
    fixed, audit = apply_decisions(fixed, audit, decisions, opts.decisions)
    write_table(args.objects_out, fixed, CURATED_OBJECTS)
    write_table(args.fixes_out, audit, LABEL_FIXES)
    metrics = {"objects": fixed.num_rows, "audit_rows": audit.num_rows, "by_rule": counts_by_rule(audit),
               **counts_by_action(audit), "placeholder_boxes": sum(fixed.column("placeholder_box").to_pylist()),
               "decisions": decisions_by_action(decisions)}
    write_metrics(args.metrics_out, metrics)
    print(f"fix_labels: {metrics['fixed']} fixed, {metrics['flagged']} flagged of {fixed.num_rows} objects; "
          f"{len(decisions)} reviewer decisions")


def main(argv: list[str] | None = None) -> int:
    parser = stage_parser("fix_labels", __doc__)
    add_paths(parser, "frames", "objects", "ranges", "objects-out", "fixes-out", "metrics-out")
    return run_stage("fix_labels", parser, fix_labels, argv)


if __name__ == "__main__":
    exit_stage(main())
