"""DVC stage ``split``: flights -> train/val/test -> data/curated/splits.csv (sorted, diffable)."""

from __future__ import annotations

import argparse
import sys

from pipeline.curation.split import assign_splits, split_options, write_splits_csv
from pipeline.curation.tables import CURATED_OBJECTS, FRAMES, read_table, write_metrics
from pipeline.errors import AOTFormatError
from pipeline.params import ParamsError, section

FRAMES_IN, OBJECTS_IN = "data/curated/frames.parquet", "data/curated/objects.parquet"
SPLITS_OUT, METRICS = "data/curated/splits.csv", "data/curated/split_metrics.json"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m stages.split", description=__doc__.splitlines()[0])
    parser.add_argument("--params", default="params.yaml", help="params file (default: params.yaml)")
    args = parser.parse_args(argv)
    try:
        p = split_options(section("split", args.params), args.params)
        assignment, report = assign_splits(
            read_table(FRAMES_IN, FRAMES), read_table(OBJECTS_IN, CURATED_OBJECTS), strategy=p.strategy,
            seed=p.seed, fractions=p.fractions, candidates=p.candidates, pinned=p.pinned or None)
    except (AOTFormatError, ParamsError) as exc:
        print(f"split: error: {exc}", file=sys.stderr)
        return 2
    write_splits_csv(SPLITS_OUT, assignment)
    write_metrics(METRICS, report)
    print(f"split: {report['flights']} flights, divergence {report['divergence']['total']:.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
