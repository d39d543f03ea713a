"""``aotdepth predict``: any checkpoint of a variant over the splits of params ``predict.splits``, by hand.

Writes ``<out>/<split>.parquet`` (the predictions contract of docs/CONTRACTS.md), exactly the rows the pipeline
writes (it predicts inside ``features@`` and ``train@``), e.g. ``aotdepth predict --variant 2d_only --checkpoint
results/checkpoints/2d_only/seed0/last.pt --out /tmp/preds``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

HELP = "predict the splits of params predict.splits with any checkpoint of a variant"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--variant", required=True, help="a name from params.yaml 'variants'")
    parser.add_argument("--checkpoint", type=Path, required=True, help="a last.pt of that variant")
    parser.add_argument("--shards", type=Path, default=Path("data/shards"), help="every split's shards (default: "
                        "data/shards)")
    parser.add_argument("--out", type=Path, required=True, help="folder for <split>.parquet")
    parser.add_argument("--params", default="params.yaml", help="params file (default: params.yaml)")


def main(args: argparse.Namespace) -> int:
    from models.predict import predict_checkpoint, predict_settings
    from pipeline.core.variants import get_variant

    variant = get_variant(args.variant, args.params)
    cfg, splits = predict_settings(args.params, variant)
    predict_checkpoint(variant, args.checkpoint, args.shards, args.out, cfg, splits, f"predict {variant.name}")
    return 0
