"""``aotdepth``: one console script, one subcommand per job. Each subcommand lives in the module that owns it.

A subcommand module defines ``HELP`` (one line), ``add_arguments(parser)`` and ``main(args) -> int``; it is
imported only when chosen, so ``aotdepth --help`` stays fast and torch is loaded only by model commands.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from pipeline.errors import AOTFormatError

# name -> module; keep sorted by pipeline order.
COMMANDS = {
    "synth": "pipeline.sources.synthetic.cli",
    "download": "pipeline.sources.download_cli",
    "audit": "pipeline.curation.audit_cli",
    "model-info": "models.cli",
    "evaluate": "pipeline.metrics.cli",
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="aotdepth",
        description="Curation pipeline and depth baselines for long-range object-level depth on AOT.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name, module_name in COMMANDS.items():
        module = importlib.import_module(module_name)
        p = sub.add_parser(name, help=module.HELP, description=module.HELP)
        module.add_arguments(p)
        p.set_defaults(_main=module.main)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args._main(args) or 0)
    except AOTFormatError as exc:  # bad input: one clear line, no traceback
        print(f"aotdepth {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
