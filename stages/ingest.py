"""DVC stage ``ingest``: every part's ground truth under data/raw -> data/interim/{frames,objects,rejects}.parquet.

With ``match_manifest`` (default) only the frames whose image data/raw/manifest.parquet lists are ingested (the
download may have fetched a subset: ``flights: N``, the partial set). A tree placed by hand without a manifest is
ingested whole, with a note.
"""

from __future__ import annotations

import sys
from pathlib import Path

from pipeline.curation.ingest import ingest, ingest_options
from pipeline.curation.schemas import write_metrics
from pipeline.core.params import section
from stages.common import add_paths, exit_stage, run_stage, stage_parser


def manifest_to_match(manifest: Path, match_manifest: bool) -> str | None:
    if not match_manifest:
        return None
    if not manifest.is_file():
        print(f"ingest: note: no {manifest}; every frame of the ground truth is ingested", file=sys.stderr)
        return None
    return str(manifest)


def run(args) -> None:
    p = ingest_options(section("ingest", args.params), args.params)
    # the manifest sits at the root of the downloaded tree and stands for it in dvc.yaml
    metrics = ingest(args.manifest.parent, args.out, partial=p.partial, strict=p.strict,
                     box_tolerance_px=p.box_tolerance_px, batch_bytes=int(p.batch_mib * 2**20),
                     manifest=manifest_to_match(args.manifest, p.match_manifest), workers=p.workers, progress=True)
    write_metrics(args.metrics_out, metrics)
    print(f"ingest: {metrics['records_in']} records -> {metrics['objects']} objects, {metrics['frames']} frames, "
          f"{metrics['rejects']} rejects, {metrics['not_selected']} outside the partial set, "
          f"{metrics['not_downloaded']} without a downloaded image")


def main(argv: list[str] | None = None) -> int:
    parser = stage_parser("ingest", __doc__)
    add_paths(parser, "manifest", "out", "metrics-out")   # --out: the folder of the interim tables
    return run_stage("ingest", parser, run, argv)


if __name__ == "__main__":
    exit_stage(main())
