"""DVC stage ``download``: brings one AOT tree and its manifest to ``download.out`` (data/raw).

Sources (params.yaml ``download.source``): ``synthetic`` generates the embedded default tree; ``s3`` fetches the
bucket; ``local`` verifies a copy in place -- one dispatch, :func:`pipeline.sources.dispatch.fetch`. The stage's
one path is ``download.out``: params.yaml holds it because ``aotdepth download --out`` and the report name it too.
"""

from __future__ import annotations

import argparse
import json
import sys

from pipeline.core.params import section
from pipeline.sources.dispatch import SourceLinkError, fetch, source_options
from stages.common import exit_stage, run_stage, stage_parser


def run(params: dict) -> int:
    """Fetches the tree params.yaml's ``download`` section describes; 1 when the link failed (a re-run resumes)."""
    source, out, opts = source_options(params)   # strict: unknown keys and mistyped values are refused
    try:
        counts = fetch(source, out, opts)
    except SourceLinkError as exc:  # the link failed, not the input: exit 1, not the input errors' 2
        print(f"download: error: {exc}", file=sys.stderr)
        return 1
    if counts is not None:
        print(json.dumps(counts, sort_keys=True))
    return 0


def main(argv: list[str] | None = None) -> int:
    def body(args: argparse.Namespace) -> int:
        return run(section("download", args.params))

    return run_stage("download", stage_parser("download", __doc__), body, argv)


if __name__ == "__main__":
    exit_stage(main())
