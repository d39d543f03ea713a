"""``aotdepth``: one console script, one subcommand per job. Each subcommand lives in the module that owns it.

A subcommand module defines ``HELP`` (one line), ``add_arguments(parser)`` and ``main(args) -> int``; its
``main`` imports the heavy parts, so ``aotdepth --help`` stays fast and torch is loaded only by model commands.

This module holds the curation commands and the parser. ``pipeline`` never imports ``models`` (the layers go
models -> pipeline), so the console script is ``models.cli:run_aotdepth``, which adds the model commands to
these; ``python -m pipeline.cli`` offers the curation commands alone.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Mapping


# name -> module; keep sorted by pipeline order. The model commands are models.cli.MODEL_COMMANDS.
COMMANDS = {
    "synth": "pipeline.sources.synthetic.cli",
    "download": "pipeline.sources.download_cli",
    "audit": "pipeline.review.audit_cli",
    "diff": "pipeline.curation.diff_cli",
    "evaluate": "pipeline.metrics.cli",
    "export": "pipeline.export.cli",
}


def build_parser(commands: Mapping[str, str] | None = None) -> argparse.ArgumentParser:
    """The ``aotdepth`` parser with one subcommand per entry of ``commands`` (default: ``COMMANDS``)."""
    parser = argparse.ArgumentParser(
        prog="aotdepth",
        description="Curation pipeline and depth baselines for long-range object-level depth on AOT.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name, module_name in (COMMANDS if commands is None else commands).items():
        module = importlib.import_module(module_name)
        p = sub.add_parser(name, help=module.HELP, description=module.HELP)
        module.add_arguments(p)
        p.set_defaults(_main=module.main)
    return parser


def main(argv: list[str] | None = None, commands: Mapping[str, str] | None = None) -> int:
    args = build_parser(commands).parse_args(argv)
    try:
        return int(args._main(args) or 0)
    except FileNotFoundError as exc:  # typically run outside a project folder: say so, no traceback
        print(f"aotdepth {args.command}: error: {exc.filename or exc}: not found (run aotdepth in a project folder, "
              "where params.yaml, data/ and results/ are, or pass their paths)", file=sys.stderr)
        return 2
    except (ValueError, OSError) as exc:  # bad input or params (AOTFormatError, ParamsError): one line, no traceback
        print(f"aotdepth {args.command}: error: {exc}", file=sys.stderr)
        return 2

if __name__ == "__main__":
    sys.exit(main())
