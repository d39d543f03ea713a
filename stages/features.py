"""DVC stage ``features@<seed>``: the frozen 2d_only detector of one seed run once for every head-only fine-tune.

``python -m stages.features --seed S --checkpoints results/checkpoints/2d_only/seedS --shards data/shards --out
data/features/seedS --predictions-out results/predictions/2d_only/seedS``: the stem features, SimOTA assignments
and 2D loss terms of the seeded train batches the frozen variants (``train.trainable: depth_head``) would see,
plus the val/test frames' stems and raw 2D outputs (models.engine.feature_cache); and 2d_only's own predict.splits
predictions. The frozen variants must share every setting that decides their batches; the stage names any that
differ.
"""

from __future__ import annotations

import dataclasses

from pipeline.core.params import load_params
from stages.common import add_paths, exit_stage, run_stage, stage_parser


def features(args) -> None:
    from models.device import set_cpu_threads
    from models.engine.feature_cache import EvalSpec, FeatureCacheError, build_features, shared_frozen_config
    from models.predict import PredictConfig
    from models.train import train_config
    from pipeline.core.variants import frozen_variants, get_variant
    from models.predict import predict_settings

    params = load_params(args.params)
    names = sorted(frozen_variants(params))
    detector = get_variant("2d_only", args.params, seed=args.seed)
    # no frozen variant (profiles/paper.yaml: all train jointly): only 2d_only's val/test frames, for its predictions
    cfg = shared_frozen_config({n: train_config(get_variant(n, args.params, seed=args.seed), args.seed)
                                for n in names}) if names else train_config(detector, args.seed)
    predict_cfg, splits = predict_settings(args.params, detector)
    if (predict_cfg.input_size, predict_cfg.resize) != (cfg.input_size, cfg.resize):
        raise FeatureCacheError(f"{args.params}: 2d_only predicts at {predict_cfg.input_size} px ({predict_cfg.resize})"
                                f" but the frozen variants train at {cfg.input_size} px ({cfg.resize})")
    set_cpu_threads()
    val = None if cfg.val_split is None else \
        EvalSpec(cfg.val_split, PredictConfig(input_size=cfg.input_size, resize=cfg.resize))
    predict = [EvalSpec(s, dataclasses.replace(predict_cfg, device=cfg.device)) for s in splits]
    manifest = build_features(args.checkpoints / "last.pt", args.shards, args.out, cfg, val=val, predict=predict,
                              train_dtype=args.train_dtype, variants=names)
    from models.engine.frozen import predict_detector

    predict_detector(args.checkpoints / "last.pt", args.out, args.predictions_out, {s.split: s.cfg for s in predict})
    size = sum((args.out / f).stat().st_size for f in manifest["files"])
    train = manifest["train_cache"] or {"images": 0, "batches": 0}
    print(f"features@{args.seed}: {train['images']} train images ({train['batches']} batches), eval {', '.join(manifest['eval'])}: "
          f"{size / 2**20:.0f} MiB -> {args.out}; 2d_only predictions -> {args.predictions_out}")


def main(argv: list[str] | None = None) -> int:
    parser = stage_parser("features", __doc__)
    parser.add_argument("--seed", type=int, required=True, help="the training seed (train.seed of the fine-tunes)")
    add_paths(parser, "checkpoints", "shards", "out", "predictions-out")  # 2d_only seed dir; every split's shards
    parser.add_argument("--train-dtype", choices=("fp32", "fp16"), default="fp32",
                        help="storage of the train stem features (val/test stay fp32: exact predictions)")
    return run_stage("features", parser, features, argv, where=lambda a: f"features@{a.seed}")


if __name__ == "__main__":
    exit_stage(main())
