"""``python -m stages.predict``: a variant's checkpoint over each split in params.yaml ``predict.splits``.

Writes ``<out>/<split>.parquet`` (the predictions contract of docs/CONTRACTS.md). The pipeline writes predictions in
``train@`` (and ``features@`` for 2d_only); this script predicts any checkpoint by hand, e.g. ``python -m
stages.predict --variant 2d_only --shards data/shards --checkpoints results/checkpoints/2d_only/seed0 --out
/tmp/preds``.
"""

from __future__ import annotations

import sys
from pathlib import Path

from pipeline.core.params import load_params
from stages.common import add_paths, run_stage, stage_parser


def predict_settings(params_path: str | Path, variant):
    """(PredictConfig, splits) of params ``predict`` for ``variant`` (its train input size and resize)."""
    from models.predict import PredictConfig

    params = load_params(params_path).get("predict") or {}
    cfg = PredictConfig.from_params(params, variant.train, file=str(params_path))
    splits = params.get("splits", ["test"])
    if not isinstance(splits, list) or not all(isinstance(s, str) for s in splits):
        raise ValueError(f"{params_path}: predict.splits: expected a list of split names, got {splits!r}")
    return cfg, splits


def predict_checkpoint(variant, checkpoint: Path, shards: Path, out: Path, cfg, splits: list[str],
                       where: str) -> None:
    """``checkpoint`` over ``shards/<split>`` for each split into ``out/<split>.parquet``."""
    from models.device import set_cpu_threads
    from models.predict import load_for_inference, predict_split
    from models.variants import build_codec

    set_cpu_threads()
    if not checkpoint.exists():
        raise ValueError(f"{checkpoint}: no checkpoint (train {variant.name} first)")
    model = load_for_inference(checkpoint, cfg.device)
    codec = build_codec(variant)
    for split in splits:
        path = out / f"{split}.parquet"
        n = predict_split(model, shards / split, path, cfg, codec=codec)
        print(f"{where}: {split}: {n} detections -> {path}")


def predict(args) -> None:
    from pipeline.core.variants import get_variant

    variant = get_variant(args.variant, args.params)
    cfg, splits = predict_settings(args.params, variant)
    predict_checkpoint(variant, args.checkpoints / "last.pt", args.shards, args.out, cfg, splits,
                       f"predict@{variant.name}")


def main(argv: list[str] | None = None) -> int:
    parser = stage_parser("predict", __doc__)
    parser.add_argument("--variant", required=True, help="a name from params.yaml 'variants'")
    add_paths(parser, "shards", "checkpoints", "out")   # --shards: the folder of every split's shards
    return run_stage("predict", parser, predict, argv)


if __name__ == "__main__":
    sys.exit(main())
