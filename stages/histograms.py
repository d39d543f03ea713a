"""DVC stage ``histograms``: the paper's figures 1 and 2 and the datasheet, from the shards and the curated tables.

Reads the shards through their manifests (``<shards>/<split>/manifest.json``), the curated label fixes and splits,
the download manifest and params.yaml (provenance), at the paths dvc.yaml's cmd passes; writes the .dat/.tex/.png
figure files and the datasheet.
"""

from __future__ import annotations


from pipeline.core.params import load_params
from pipeline.reporting.datasheet import load_split_objects, write_datasheet
from pipeline.reporting.figures import write_figures
from stages.common import add_paths, exit_stage, run_stage, stage_parser


def run(args) -> None:
    params = load_params(args.params)
    objects = load_split_objects(args.shards)
    for path in write_figures(args.figures_out, objects):
        print(f"histograms: wrote {path}")
    write_datasheet(args.datasheet_out, shard_root=args.shards, curated_dir=args.curated,
                    raw_manifest=args.raw_manifest, params=params, objects_by_split=objects)
    print(f"histograms: wrote {args.datasheet_out}")


def main(argv: list[str] | None = None) -> int:
    parser = stage_parser("histograms", __doc__)
    add_paths(parser, "shards", "curated", "raw-manifest", "figures-out", "datasheet-out")
    return run_stage("histograms", parser, run, argv)


if __name__ == "__main__":
    exit_stage(main())
