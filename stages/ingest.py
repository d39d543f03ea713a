"""DVC stage ``ingest``: every part's ground truth under data/raw -> data/interim/{frames,objects,rejects}.parquet.

With ``match_manifest`` (default) only the frames whose image data/raw/manifest.parquet lists are ingested (the
download may have fetched a subset: ``flights: N``, the partial set). A tree placed by hand without a manifest is
ingested whole, with a note.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from pipeline.curation.ingest import ingest, ingest_options
from pipeline.curation.tables import write_metrics
from pipeline.errors import AOTFormatError
from pipeline.params import ParamsError, section
from pipeline.sources.manifest import MANIFEST_NAME

RAW, OUT = "data/raw", "data/interim"
MANIFEST = f"{RAW}/{MANIFEST_NAME}"
METRICS = f"{OUT}/ingest_metrics.json"


def manifest_to_match(match_manifest: bool) -> str | None:
    if not match_manifest:
        return None
    if not Path(MANIFEST).is_file():
        print(f"ingest: note: no {MANIFEST}; every frame of the ground truth is ingested", file=sys.stderr)
        return None
    return MANIFEST


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m stages.ingest", description=__doc__.splitlines()[0])
    parser.add_argument("--params", default="params.yaml", help="params file (default: params.yaml)")
    args = parser.parse_args(argv)
    try:
        p = ingest_options(section("ingest", args.params), args.params)
        metrics = ingest(RAW, OUT, partial=p.partial, strict=p.strict, box_tolerance_px=p.box_tolerance_px,
                         batch_bytes=int(p.batch_mib * 2**20), manifest=manifest_to_match(p.match_manifest),
                         workers=p.workers, progress=True)
    except (AOTFormatError, ParamsError) as exc:
        print(f"ingest: error: {exc}", file=sys.stderr)
        return 2
    write_metrics(METRICS, metrics)
    print(f"ingest: {metrics['records_in']} records -> {metrics['objects']} objects, {metrics['frames']} frames, "
          f"{metrics['rejects']} rejects, {metrics['not_selected']} outside the partial set, "
          f"{metrics['not_downloaded']} without a downloaded image")
    return 0


if __name__ == "__main__":
    sys.exit(main())
