"""DVC stage ``histograms``: the paper's figures 1 and 2 (``results/figures/``) and ``results/datasheet.md``.

Reads the shards through their manifests (``data/shards/<split>/manifest.json``), the curated label fixes and
splits, and params.yaml (provenance); writes the .dat/.tex/.png figure files and the datasheet.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from pipeline.datasheet import load_split_objects, write_datasheet
from pipeline.errors import AOTFormatError
from pipeline.figures import write_figures
from pipeline.params import load_params

SHARDS = Path("data/shards")
CURATED = Path("data/curated")
RAW_MANIFEST = Path("data/raw/manifest.parquet")
FIGURES = Path("results/figures")
DATASHEET = Path("results/datasheet.md")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m stages.histograms", description=__doc__.splitlines()[0])
    parser.add_argument("--params", default="params.yaml", help="params file (default: params.yaml)")
    args = parser.parse_args(argv)
    try:
        objects = load_split_objects(SHARDS)
        for path in write_figures(FIGURES, objects):
            print(f"histograms: wrote {path}")
        write_datasheet(DATASHEET, shard_root=SHARDS, curated_dir=CURATED, raw_manifest=RAW_MANIFEST,
                        params=load_params(args.params), objects_by_split=objects)
    except AOTFormatError as exc:
        print(f"histograms: error: {exc}", file=sys.stderr)
        return 2
    print(f"histograms: wrote {DATASHEET}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
