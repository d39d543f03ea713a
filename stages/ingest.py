"""DVC stage ``ingest``: every part's ground truth under data/raw -> data/interim/{frames,objects,rejects}.parquet."""

from __future__ import annotations

import sys

from pipeline.curation.ingest import ingest
from pipeline.curation.tables import write_metrics
from pipeline.errors import AOTFormatError
from pipeline.params import section

RAW, OUT = "data/raw", "data/interim"
METRICS = f"{OUT}/ingest_metrics.json"


def main(params_path: str = "params.yaml") -> int:
    p = section("ingest", params_path)
    try:
        metrics = ingest(RAW, OUT, partial=bool(p["partial"]), strict=bool(p["strict"]),
                         box_tolerance_px=float(p["box_tolerance_px"]), batch_bytes=int(float(p["batch_mib"]) * 2**20),
                         progress=True)
    except AOTFormatError as exc:
        print(f"ingest: error: {exc}", file=sys.stderr)
        return 2
    write_metrics(METRICS, metrics)
    print(f"ingest: {metrics['records_in']} records -> {metrics['objects']} objects, {metrics['frames']} frames, "
          f"{metrics['rejects']} rejects")
    return 0


if __name__ == "__main__":
    sys.exit(main())
