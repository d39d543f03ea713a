"""DVC stage ``predict@<variant>``: the variant's checkpoint over each split in params.yaml ``predict.splits``.

Writes ``results/predictions/<variant>/<split>.parquet`` (the predictions contract of docs/CONTRACTS.md).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from pipeline.errors import AOTFormatError
from pipeline.params import load_params

SHARDS = Path("data/shards")
CHECKPOINTS = Path("results/checkpoints")
PREDICTIONS = Path("results/predictions")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m stages.predict", description=__doc__.splitlines()[0])
    parser.add_argument("--variant", required=True, help="a name from params.yaml 'variants'")
    parser.add_argument("--params", default="params.yaml", help="params file (default: params.yaml)")
    args = parser.parse_args(argv)
    from models.predict import PredictConfig, load_for_inference, predict_split
    from models.engine.device import set_cpu_threads
    from models.variants import build_codec, get_variant

    try:
        variant = get_variant(args.variant, args.params)
        predict = load_params(args.params).get("predict") or {}
        cfg = PredictConfig.from_params(predict, variant.train, file=args.params)
        splits = predict.get("splits", ["test"])
        if not isinstance(splits, list) or not all(isinstance(s, str) for s in splits):
            raise ValueError(f"{args.params}: predict.splits: expected a list of split names, got {splits!r}")
        set_cpu_threads()
        checkpoint = CHECKPOINTS / variant.name / "last.pt"
        if not checkpoint.exists():
            raise ValueError(f"{checkpoint}: no checkpoint (run train@{variant.name} first)")
        model = load_for_inference(checkpoint, cfg.device)
        codec = build_codec(variant)
        for split in splits:
            out = PREDICTIONS / variant.name / f"{split}.parquet"
            n = predict_split(model, SHARDS / split, out, cfg, codec=codec)
            print(f"predict@{variant.name}: {split}: {n} detections -> {out}")
    except (AOTFormatError, ValueError) as exc:
        print(f"predict: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
