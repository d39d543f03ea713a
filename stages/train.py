"""DVC stages ``detector@<seed>`` (variant 2d_only) and ``train@<variant>-<seed>``: train one variant of params.yaml
``variants`` with one training seed on ``data/shards/train``.

Writes ``results/checkpoints/<variant>/seed<seed>/last.pt`` (after every epoch; an interrupted run resumes from
it), ``train_summary.json`` (per-epoch mean losses, learning rate, val metrics, what the init loaded) and the dvclive
training curves ``results/curves/<variant>/seed<seed>/`` (per-epoch losses, learning rate, val mAP/Fitness/MALE of
the EMA weights on params ``train.val_split``, whose shards sit beside ``--shards``).

One GPU (or the CPU): ``dvc repro detector@0``, or by hand with the paths of dvc.yaml's cmd (``python -m
stages.train --variant 2d_only --seed 0 --shards data/shards/train --curated data/curated --checkpoints
results/checkpoints/2d_only/seed0 --curves results/curves/2d_only/seed0``). N GPUs on one machine (DistributedDataParallel;
``train.batch`` is the global batch): ``torchrun --standalone --nproc_per_node N -m stages.train ...`` with the same
arguments; params.yaml ``train.launcher`` makes ``dvc repro`` use that launcher. A rank that fails prints its
message and exits non-zero, and torchrun then stops the others.

``--seed S`` sets train.seed. With ``--features data/features/seedS`` (features@S) a frozen-detector variant
(``trainable: depth_head``) trains only its depth head from the cached stem features and SimOTA assignments, in one
process (models.engine.frozen), and ``--predictions-out`` writes its predict.splits rows from the cached frames; any
other variant trains in full and ``--predictions-out`` predicts the shards with the trained checkpoint.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

from stages.common import add_paths, run_stage, stage_parser


def train(args) -> None:
    from models.engine.distributed import world_from_env
    from models.train import train_config, train_variant
    from pipeline.core.variants import get_variant

    variant = get_variant(args.variant, args.params, seed=args.seed)
    if args.init is not None:
        variant = dataclasses.replace(variant, init=str(args.init))
    frozen = train_config(variant, args.seed).trainable == "depth_head"
    if args.features is not None and frozen:
        summary = _train_from_features(args, variant)
    else:
        if args.features is not None:
            print(f"train@{variant.name}: trainable is not depth_head: trains in full (--features not used)")
        summary = train_variant(variant, args.shards, args.checkpoints, coco_weights=args.coco_weights,
                                resume=not args.no_resume, curated=args.curated, curves_dir=args.curves,
                                seed=args.seed)
        if args.predictions_out is not None and world_from_env().is_main:
            from stages.predict import predict_checkpoint, predict_settings

            cfg, splits = predict_settings(args.params, variant)
            predict_checkpoint(variant, args.checkpoints / "last.pt", args.shards.parent, args.predictions_out,
                               cfg, splits, f"train@{variant.name}")
    if not world_from_env().is_main:
        return
    last = summary["history"][-1] if summary["history"] else {}
    print(f"train@{variant.name}: {summary['epochs_done']} epoch(s), final mean loss {last.get('total', float('nan')):.4f}"
          f" -> {args.checkpoints / 'last.pt'}")


def _train_from_features(args, variant) -> dict:
    """A frozen variant: its depth head from the seed's feature cache, then its predictions from the cache."""
    from models.train import predict_from_features, train_from_features
    from stages.predict import predict_settings

    if args.seed is None:
        raise ValueError("--features needs --seed (the cache is one seed's)")
    summary = train_from_features(variant, args.features, args.checkpoints, seed=args.seed,
                                  shards=args.shards.parent, curated=args.curated, curves_dir=args.curves,
                                  resume=not args.no_resume)
    if args.predictions_out is not None:
        cfg, splits = predict_settings(args.params, variant)
        counts = predict_from_features(variant, args.features, args.checkpoints / "last.pt", args.predictions_out,
                                       cfg, splits)
        for split, n in counts.items():
            print(f"train@{variant.name}: {split}: {n} detections (cached features) -> "
                  f"{args.predictions_out / f'{split}.parquet'}")
    return summary


def where(args) -> str:
    """``train``, or ``train (rank r/n)`` under torchrun: which rank's error a line is."""
    from models.engine.distributed import world_from_env

    world = world_from_env()
    return f"train (rank {world.rank}/{world.size})" if world.distributed else "train"


def main(argv: list[str] | None = None) -> int:
    parser = stage_parser("train", __doc__)
    parser.add_argument("--variant", required=True, help="a name from params.yaml 'variants'")
    add_paths(parser, "shards", "curated", "checkpoints", "curves")   # the train split's shards; the variant's outs
    parser.add_argument("--coco-weights", default=None,
                        help="optional official COCO YOLOX-Tiny weights (yolox_tiny.pth) you own; class layers "
                             "are re-initialised")
    parser.add_argument("--seed", type=int, default=None,
                        help="the training seed (sets train.seed; fills {seed} of the variant's init)")
    parser.add_argument("--features", type=Path, default=None, metavar="DIR",
                        help="the seed's feature cache (features@<seed>): a frozen-detector variant trains its depth "
                             "head from it and predicts from it")
    parser.add_argument("--predictions-out", type=Path, default=None, metavar="DIR",
                        help="write the predict.splits predictions of the trained checkpoint there")
    parser.add_argument("--init", type=Path, default=None, metavar="CKPT",
                        help="override the variant's init checkpoint (training without --features)")
    parser.add_argument("--no-resume", action="store_true", help="start over even if an unfinished checkpoint exists")
    return run_stage("train", parser, train, argv, where=where)


if __name__ == "__main__":
    sys.exit(main())
