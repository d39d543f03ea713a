"""``aotdepth model-info`` (parameters and GFLOPs of a variant), and the ``aotdepth`` console script itself.

The script lives here, not in ``pipeline.cli``, because models sit above pipeline: ``pipeline`` never imports
``models``, so the model commands are added to pipeline's commands from this side.
"""

from __future__ import annotations

import argparse
import json
import sys

# The model commands of ``aotdepth`` (name -> module, as pipeline.cli.COMMANDS).
MODEL_COMMANDS = {
    "model-info": "models.cli",
    "predict": "models.predict_cli",
}

HELP = "print a model variant's parameter count and GFLOPs (torch FLOP counter, multiply-add = 2 FLOPs)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--variant", required=True, help="a name from params.yaml 'variants', e.g. 2d_only")
    parser.add_argument("--input-size", type=int, default=None,
                        help="square input side in pixels (default: the variant's train.input_size)")
    parser.add_argument("--params", default="params.yaml", help="params file holding the variant registry")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of text")


def main(args: argparse.Namespace) -> int:
    from models.info import model_info  # torch is imported only here
    from pipeline.core.variants import get_variant

    info = model_info(get_variant(args.variant, args.params), args.input_size)
    if args.json:
        print(json.dumps(info, sort_keys=True))
    else:
        print(f"{info['variant']}: {info['parameters']:,} parameters, {info['gflops']:.2f} GFLOPs "
              f"({info['gflops_convention']})")
    return 0


def run_aotdepth(argv: list[str] | None = None) -> int:
    """The ``aotdepth`` console script: every curation command of pipeline.cli and the model commands."""
    from pipeline import cli

    return cli.main(argv, commands={**cli.COMMANDS, **MODEL_COMMANDS})


if __name__ == "__main__":
    sys.exit(run_aotdepth())
