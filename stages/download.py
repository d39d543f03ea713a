"""DVC stage ``download``: brings one AOT tree and its manifest to ``download.out`` (data/raw).

Sources (params.yaml ``download.source``): ``synthetic`` generates the embedded default tree; ``s3`` and
``local`` are added with their own modules.
"""

from __future__ import annotations

import sys
from pathlib import Path

from pipeline.params import section


def run(params: dict) -> None:
    source = params.get("source")
    out = Path(params.get("out", "data/raw"))
    if source == "synthetic":
        from pipeline.sources.synthetic import generate

        generate(out, **params["synthetic"])
        return
    if source in ("s3", "local"):
        import json

        from pipeline.sources.download import DownloadError, download
        from pipeline.sources.local import use_local

        opts = params[source]
        common = dict(parts=opts["parts"], partial=opts["partial"], flights=opts["flights"], workers=opts["workers"])
        try:
            if source == "s3":
                result = download(out, bucket=opts["bucket"], attempts=opts["attempts"],
                                  endpoint_url=opts.get("endpoint_url"), profile=opts.get("profile"), **common)
            else:
                result = use_local(opts.get("root") or out, out, hash_files=opts.get("hash", True), **common)
        except DownloadError as exc:  # the link failed, not the input: exit 1, a re-run resumes
            print(f"stages.download: error: {exc}", file=sys.stderr)
            raise SystemExit(1) from None
        print(json.dumps(result.counts, sort_keys=True))
        return
    raise ValueError(f"params.yaml download.source: source {source!r} is not available (implemented: synthetic, s3, local)")


def main() -> int:
    try:
        run(section("download"))
    except (ValueError, FileExistsError) as exc:
        print(f"stages.download: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
