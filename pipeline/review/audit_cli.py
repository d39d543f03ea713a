"""``aotdepth audit``: what the label rules fixed and flagged, and where (see pipeline/curation/rules.py); the
reviewers' decisions beside them (pipeline/curation/decisions.py, docs/REVIEW.md); the suspects queue."""

from __future__ import annotations

import argparse
from pathlib import Path

import polars as pl

from pipeline.curation import audit
from pipeline.curation.decisions import ACTIONS
from pipeline.curation.rules import RULES
from pipeline.core.errors import AOTFormatError

HELP = ("audit the label fixes and flags: per rule, class and flight; reviewers' decisions; one flight frame by "
        "frame; an image gallery; the suspects queue")
SUSPECTS = "results/review/suspects.parquet"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.epilog = "rules:\n" + "\n".join(f"  {r.name:16s} {r.action:8s} {r.description}" for r in RULES) + (
        "\n\nexamples:\n  aotdepth audit\n  aotdepth audit --flight part1/673f29c3e4b4428fa26bc55d812d45d9\n"
        "  aotdepth audit --gallery results/audit.png --rule range_below_min\n"
        "  aotdepth audit --decisions          # every reviewer decision (review/decisions.csv) and what it changed\n"
        "  aotdepth audit --suspects --limit 20  # the review queue (dvc repro suspects)")
    parser.add_argument("--curated", default="data/curated", type=Path,
                        help="folder with label_fixes.parquet (default: %(default)s)")
    parser.add_argument("--interim", default="data/interim", type=Path,
                        help="folder with frames.parquet and objects_fixed.parquet, for the gallery (default: %(default)s)")
    parser.add_argument("--raw", default="data/raw", type=Path, help="the AOT tree with the images (default: %(default)s)")
    parser.add_argument("--flight", metavar="ID", help="list this flight's changes frame by frame (<flight_id> or <part>/<flight_id>)")
    parser.add_argument("--rule", choices=[r.name for r in RULES] + [f"{audit.REVIEW_PREFIX}{a}" for a in ACTIONS],
                        help="only this rule (or review:<action>: one kind of reviewer decision)")
    parser.add_argument("--decisions", action="store_true",
                        help="list the reviewers' decision rows (rule review:*) with reviewer, reason and file line")
    parser.add_argument("--suspects", action="store_true",
                        help=f"print the suspects queue ({SUSPECTS}, best first; with --limit)")
    parser.add_argument("--suspects-file", default=SUSPECTS, type=Path, help="the queue to print (default: %(default)s)")
    parser.add_argument("--gallery", metavar="OUT.png", type=Path,
                        help="draw a contact sheet of crops of the changed/flagged objects (before -> after under each)")
    parser.add_argument("--limit", type=int, default=48, help="at most this many crops / flight rows (default: %(default)s)")
    parser.add_argument("--columns", type=int, default=6, help="crops per row of the gallery (default: %(default)s)")


def _read(path: Path) -> pl.DataFrame:
    if not path.is_file():
        raise AOTFormatError("not found (run `dvc repro fix_labels` first)", file=str(path))
    return pl.read_parquet(path)


def print_suspects(path: Path, limit: int) -> None:
    from pipeline.review.queue import read_queue  # the queue's contract has one owner (pipeline/review)

    queue = read_queue(path)
    by_check = queue.group_by("source", "check").agg(pl.len().alias("rows")).sort("source", "check")
    print(f"{queue.height} suspects\n\nper check:\n{audit.format_table(by_check)}\n")
    print(audit.format_table(queue.drop("split", "decisions"), limit))   # decisions: the page and the file


def main(args: argparse.Namespace) -> int:
    if args.suspects:
        print_suspects(args.suspects_file, args.limit)
        return 0
    fixes = _read(args.curated / "label_fixes.parquet")
    if args.rule:
        fixes = fixes.filter(pl.col("rule") == args.rule)
    if args.decisions:
        rows = audit.decision_rows(fixes)
        if not rows.height:
            print("no reviewer decisions (review/decisions.csv holds none)")
        else:
            print(audit.format_table(rows.select("decision_line", "part", "flight_id", "frame", "object_id", "rule",
                                                 "action", "field", "before", "after", "reviewer", "reason"),
                                     args.limit))
    elif args.flight:
        fixes = audit.flight_changes(fixes, args.flight)
        if not fixes.height:
            print(f"no fixes or flags for flight {args.flight}")
        else:
            print(audit.format_table(fixes.select("part", "frame", "object_id", "class", "rule", "action", "field",
                                                  "before", "after"), args.limit))
    else:
        tables = audit.summary(fixes)
        rules, decided = audit.rule_rows(fixes), audit.decisions_summary(fixes)
        print(f"{fixes.height} audit rows ({(rules['action'] == 'fixed').sum()} fixed, "
              f"{(rules['action'] == 'flagged').sum()} flagged by the rules; {decided.height} reviewer decisions on "
              f"{fixes.height - rules.height} object-frames)\n")
        for title, key in (("per rule", "rule"), ("per class", "class"), ("per flight", "flight")):
            print(f"{title}:\n{audit.format_table(tables[key], args.limit if key == 'flight' else None)}\n")
        if decided.height:
            print(f"reviewer decisions (review:*, by file line):\n{audit.format_table(decided, args.limit)}\n")
    if args.gallery:
        stats = audit.gallery(fixes, _read(args.interim / "objects_fixed.parquet"), _read(args.interim / "frames.parquet"),
                              args.raw, args.gallery, columns=args.columns, limit=args.limit)
        print(f"gallery: {stats['tiles']} crops -> {args.gallery}"
              + (f" ({stats['missing_images']} images missing)" if stats["missing_images"] else ""))
    return 0
