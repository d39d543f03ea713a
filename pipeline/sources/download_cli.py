"""``aotdepth download``: an AOT tree from S3 (anonymous by default) or a local copy, with its manifest."""

from __future__ import annotations

import argparse
import json
import sys

from pipeline.aot.layout import BUCKET
from pipeline.sources.dispatch import SourceLinkError, fetch
from pipeline.sources.selection import DEFAULT_PARTS

DEFAULT_WORKERS = 16   # parallel transfers (params.yaml download.s3.workers)
DEFAULT_ATTEMPTS = 10  # tries per request and per object (download.s3.attempts)

HELP = "download the AOT tree (S3, anonymous; or verify a local copy) and write its manifest"


def _parts(text: str) -> list[str]:
    parts = [p.strip() for p in text.split(",") if p.strip()]
    if not parts:
        raise argparse.ArgumentTypeError("give at least one part, e.g. part1,part2")
    return parts


def _positive(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--source", choices=("s3", "local"), default="s3",
                        help="s3: fetch from the bucket; local: verify an existing copy in place (default: s3)")
    parser.add_argument("--out", required=True, help="target folder (the tree and manifest.parquet go here)")
    parser.add_argument("--bucket", default=BUCKET, help=f"S3 bucket (default: {BUCKET})")
    parser.add_argument("--parts", type=_parts, default=list(DEFAULT_PARTS),
                        help="comma-separated parts, e.g. part1,part2 (default: part1)")
    sel = parser.add_mutually_exclusive_group()
    sel.add_argument("--partial", dest="partial", action="store_true", default=True,
                     help="only the frames of the partial set (valid encounters), as the paper uses (default)")
    sel.add_argument("--full", dest="partial", action="store_false", help="every image of the chosen flights")
    parser.add_argument("--flights", type=_positive, default=None,
                        help="only the first N flights (sorted ids) of each part, to try the pipeline on a few GB")
    parser.add_argument("--workers", type=_positive, default=DEFAULT_WORKERS,
                        help=f"parallel transfers (default: {DEFAULT_WORKERS})")
    parser.add_argument("--attempts", type=_positive, default=DEFAULT_ATTEMPTS,
                        help=f"tries per request and per object (default: {DEFAULT_ATTEMPTS})")
    parser.add_argument("--endpoint-url", default=None,
                        help="S3-compatible endpoint (default: AWS, or $AWS_ENDPOINT_URL when set)")
    parser.add_argument("--profile", default=None, help="AWS profile to sign requests with (default: anonymous)")
    parser.add_argument("--local-root", default=None,
                        help="--source local: the existing copy (default: --out itself)")
    parser.add_argument("--no-hash", dest="hash", action="store_false",
                        help="--source local: skip MD5s (structure checks only)")
    parser.add_argument("--no-progress", dest="progress", action="store_false", help="no progress bars")


def main(args: argparse.Namespace) -> int:
    common = {"parts": args.parts, "partial": args.partial, "flights": args.flights, "workers": args.workers}
    if args.source == "s3":
        opts = {**common, "bucket": args.bucket, "attempts": args.attempts, "endpoint_url": args.endpoint_url,
                "profile": args.profile}
    else:
        opts = {**common, "root": args.local_root, "hash": args.hash}
    try:
        counts = fetch(args.source, args.out, opts, progress=args.progress)
    except SourceLinkError as exc:
        print(f"aotdepth download: error: {exc}", file=sys.stderr)
        return 1
    print(json.dumps(counts, sort_keys=True))
    return 0
