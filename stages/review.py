"""DVC stage ``review``: the audit, the decisions and the suspects queue -> the static review page.

Writes ``results/review/page/index.html`` and ``results/review/page/crops/`` (pipeline.review.page); open the
page from disk, no server. Reads params.yaml ``review`` and ``fix_labels.decisions`` (the decisions file).
"""

from __future__ import annotations

from pathlib import Path

import polars as pl

from pipeline.curation.rules import fix_labels_options
from pipeline.core.errors import AOTFormatError
from pipeline.core.params import section
from pipeline.review.page import build_page, read_audit, review_options
from pipeline.review.queue import read_queue
from stages.common import add_paths, exit_stage, run_stage, stage_parser


def _read(path: Path) -> pl.DataFrame:
    try:
        return pl.read_parquet(path)
    except FileNotFoundError:
        raise AOTFormatError("not found (run `dvc repro fix_labels` first)", file=str(path)) from None


def review(args) -> None:
    opts = review_options(section("review", args.params), args.params)
    decisions = fix_labels_options(section("fix_labels", args.params), args.params).decisions
    # the manifest stands for the downloaded tree it sits in, which holds the images the crops come from
    stats = build_page(read_audit(args.audit), read_queue(args.suspects), _read(args.objects),
                       _read(args.frames), args.manifest.parent, args.out, opts, decisions=decisions)
    print(f"review: {args.out}/index.html: {stats['shown']} of {stats['items']} items ({stats['left_out']} left "
          f"out), {stats['crops']} crops, {stats['crops_missing']} without an image")


def main(argv: list[str] | None = None) -> int:
    parser = stage_parser("review", __doc__)
    add_paths(parser, "audit", "suspects", "objects", "frames", "manifest", "out")
    return run_stage("review", parser, review, argv)


if __name__ == "__main__":
    exit_stage(main())
