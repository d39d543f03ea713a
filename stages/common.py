"""What every stage script shares: its parser (``--params`` and the paths dvc.yaml hands it) and its one-line errors.

A stage reads as DVC's example stages do: read params, call the library, write outputs. dvc.yaml owns every path
(the ``cmd`` passes the same paths its ``deps`` and ``outs`` name), so a stage script holds no path of its own.
"""

from __future__ import annotations

import argparse
import gc
import sys
from collections.abc import Callable, Sequence
from typing import NoReturn
from pathlib import Path

# Bad params, a broken record, a missing input: the library raises these (AOTFormatError and ParamsError are
# ValueErrors; a missing file is an OSError) and the stage prints them as one line and exits 2, never a traceback.
STAGE_ERRORS = (ValueError, OSError)


def stage_parser(name: str, doc: str | None) -> argparse.ArgumentParser:
    """``python -m stages.<name>``'s parser, described by the first line of its docstring, with ``--params``."""
    parser = argparse.ArgumentParser(prog=f"python -m stages.{name}", description=(doc or name).splitlines()[0])
    parser.add_argument("--params", default="params.yaml", help="params file (default: params.yaml)")
    return parser


def add_paths(parser: argparse.ArgumentParser, *names: str) -> None:
    """Required ``--<name>`` path options (``--objects-out`` -> ``args.objects_out``), as dvc.yaml's cmd passes them."""
    for name in names:
        parser.add_argument(f"--{name}", type=Path, required=True, metavar="PATH",
                            help=f"{name.replace('-', ' ')} (dvc.yaml names it)")


def run_stage(name: str, parser: argparse.ArgumentParser, body: Callable[[argparse.Namespace], int | None],
              argv: Sequence[str] | None = None, *, where: Callable[[argparse.Namespace], str] | None = None) -> int:
    """Parses ``argv``, runs ``body(args)`` and turns a stage error into ``<where>: error: <message>`` and exit 2.

    ``where`` names the run in that line (a variant, a rank) where the stage's name alone is not enough; an error
    that its rank already reported (``rank_reported``) is not printed twice.
    """
    args = parser.parse_args(argv)
    try:
        return body(args) or 0
    except STAGE_ERRORS as exc:
        if not getattr(exc, "rank_reported", False):
            print(f"{where(args) if where else name}: error: {exc}", file=sys.stderr)
        return 2


def exit_stage(code: int) -> NoReturn:
    """Ends a stage process with ``code``, every object still alive frozen first (``gc.freeze``): the interpreter's
    final collections then skip them, which were 1.2 of a train@ stage's 1.4 s of exit on the default run."""
    gc.freeze()
    sys.exit(code)
