"""DVC stage ``download``: brings one AOT tree and its manifest to ``download.out`` (data/raw).

Sources (params.yaml ``download.source``): ``synthetic`` generates the embedded default tree; ``s3`` fetches the
bucket; ``local`` verifies a copy in place -- one dispatch, :func:`pipeline.sources.dispatch.fetch`.
"""

from __future__ import annotations

import argparse
import json
import sys

from pipeline.params import section
from pipeline.sources.dispatch import SourceLinkError, fetch, source_options


def run(params: dict) -> None:
    source, out, opts = source_options(params)   # strict: unknown keys and mistyped values are refused
    try:
        counts = fetch(source, out, opts)
    except SourceLinkError as exc:  # the link failed, not the input: exit 1, a re-run resumes
        print(f"stages.download: error: {exc}", file=sys.stderr)
        raise SystemExit(1) from None
    if counts is not None:
        print(json.dumps(counts, sort_keys=True))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m stages.download", description=__doc__.splitlines()[0])
    parser.add_argument("--params", default="params.yaml", help="params file (default: params.yaml)")
    args = parser.parse_args(argv)
    try:
        run(section("download", args.params))
    except (ValueError, FileExistsError) as exc:
        print(f"stages.download: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
