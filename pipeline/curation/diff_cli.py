"""``aotdepth diff A B``: the curated labels of two git revisions (their DVC-tracked outputs) or two run folders,
object-frame by object-frame, with the rule or decision line behind each change (pipeline/curation/diff.py)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from pipeline.core.atomic import write_text_atomic
from pipeline.curation.diff import DECISIONS, FIXES, OBJECTS

HELP = "Compare the curated labels of two git revisions or run folders, row by row, with the cause of each change."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.epilog = ("A and B: a folder holding data/curated/ (a run, a scratch copy; '.' is the workspace) or a git "
                     "revision (HEAD, HEAD~1, a tag), whose DVC outputs are read from the DVC cache or remote. "
                     "Typical: `aotdepth diff HEAD .` before committing review/decisions.csv.")
    parser.add_argument("a", help="the revision or run folder before")
    parser.add_argument("b", help="the revision or run folder after")
    parser.add_argument("--repo", default=".", help="the DVC project whose revisions A and B name (default: .)")
    parser.add_argument("--objects", default=OBJECTS, help="the curated objects table (default: %(default)s)")
    parser.add_argument("--fixes", default=FIXES, help="the audit of label fixes (default: %(default)s)")
    parser.add_argument("--decisions", default=DECISIONS, help="the decisions file (default: %(default)s)")
    parser.add_argument("--format", choices=("md", "json"), default="md", help="output format (default: md)")
    parser.add_argument("--limit", type=int, default=200,
                        help="rows listed in the Markdown (default: %(default)s; 0: all); JSON lists all")
    parser.add_argument("--out", type=Path, default=None, help="write here instead of stdout")


def main(args: argparse.Namespace) -> int:
    from pipeline.curation.diff import diff_sides, read_side, to_json, to_markdown

    sides = [read_side(spec, repo=args.repo, objects=args.objects, fixes=args.fixes, decisions=args.decisions)
             for spec in (args.a, args.b)]
    rows = diff_sides(*sides)
    text = to_json(*sides, rows) if args.format == "json" else to_markdown(*sides, rows, limit=args.limit or None)
    if args.out is None:
        sys.stdout.write(text)
    else:
        write_text_atomic(args.out, text)
    return 0
