"""DVC stage ``split``: flights -> train/val/test -> data/curated/splits.csv (sorted, diffable)."""

from __future__ import annotations


from pipeline.curation.schemas import CURATED_OBJECTS, FRAMES, read_table, write_metrics
from pipeline.curation.split import assign_splits, split_options
from pipeline.curation.splits_file import write_splits_csv
from pipeline.core.params import section
from stages.common import add_paths, exit_stage, run_stage, stage_parser


def split(args) -> None:
    p = split_options(section("split", args.params), args.params)
    assignment, report = assign_splits(
        read_table(args.frames, FRAMES), read_table(args.objects, CURATED_OBJECTS), strategy=p.strategy,
        seed=p.seed, fractions=p.fractions, candidates=p.candidates, pinned=p.pinned or None)
    write_splits_csv(args.splits_out, assignment)
    write_metrics(args.metrics_out, report)
    print(f"split: {report['flights']} flights, divergence {report['divergence']['total']:.4f}")


def main(argv: list[str] | None = None) -> int:
    parser = stage_parser("split", __doc__)
    add_paths(parser, "frames", "objects", "splits-out", "metrics-out")
    return run_stage("split", parser, split, argv)


if __name__ == "__main__":
    exit_stage(main())
