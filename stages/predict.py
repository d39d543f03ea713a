"""DVC stage ``predict@<variant>``: the variant's checkpoint over each split in params.yaml ``predict.splits``.

Writes ``results/predictions/<variant>/<split>.parquet`` (the predictions contract of docs/CONTRACTS.md).
"""

from __future__ import annotations

import sys

from pipeline.core.params import load_params
from stages.common import add_paths, run_stage, stage_parser


def predict(args) -> None:
    from models.device import set_cpu_threads
    from models.predict import PredictConfig, load_for_inference, predict_split
    from models.variants import build_codec
    from pipeline.core.variants import get_variant

    variant = get_variant(args.variant, args.params)
    params = load_params(args.params).get("predict") or {}
    cfg = PredictConfig.from_params(params, variant.train, file=args.params)
    splits = params.get("splits", ["test"])
    if not isinstance(splits, list) or not all(isinstance(s, str) for s in splits):
        raise ValueError(f"{args.params}: predict.splits: expected a list of split names, got {splits!r}")
    set_cpu_threads()
    checkpoint = args.checkpoints / "last.pt"
    if not checkpoint.exists():
        raise ValueError(f"{checkpoint}: no checkpoint (run train@{variant.name} first)")
    model = load_for_inference(checkpoint, cfg.device)
    codec = build_codec(variant)
    for split in splits:
        out = args.out / f"{split}.parquet"
        n = predict_split(model, args.shards / split, out, cfg, codec=codec)
        print(f"predict@{variant.name}: {split}: {n} detections -> {out}")


def main(argv: list[str] | None = None) -> int:
    parser = stage_parser("predict", __doc__)
    parser.add_argument("--variant", required=True, help="a name from params.yaml 'variants'")
    add_paths(parser, "shards", "checkpoints", "out")   # --shards: the folder of every split's shards
    return run_stage("predict", parser, predict, argv)


if __name__ == "__main__":
    sys.exit(main())
