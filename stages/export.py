"""DVC stage ``export``: the curated splits as COCO detection JSON and the YOLO layout -> ``data/exports/``
(``coco/<split>.json``, ``yolo/{data.yaml,labels,ranges}``; docs/EXPORTS.md). Params ``export``: formats, splits,
images (none | link | copy), quarantine_flags (read the shard manifests). The folder is rewritten whole, so a
format or split dropped from params leaves nothing stale behind.
"""

from __future__ import annotations


from pipeline.core.params import load_params
from stages.common import add_paths, exit_stage, run_stage, stage_parser


def export(args) -> None:
    from pipeline.export.exports import export_config, run_exports, summary_line
    from pipeline.export.images import clear

    cfg = export_config(load_params(args.params).get("export"), file=args.params)
    clear(args.out)
    # the manifest stands for the downloaded tree it sits in, which holds the images export.images links or copies
    summaries = run_exports(args.out, formats=cfg.formats, splits=cfg.splits, curated=args.curated,
                            raw=args.manifest.parent, images=cfg.images,
                            shards=args.shards if cfg.quarantine_flags else None)
    for s in summaries:
        print(f"export: {summary_line(s)}")


def main(argv: list[str] | None = None) -> int:
    parser = stage_parser("export", __doc__)
    add_paths(parser, "curated", "shards", "manifest", "out")   # --curated, --shards: the folders of those tables
    return run_stage("export", parser, export, argv)


if __name__ == "__main__":
    exit_stage(main())
