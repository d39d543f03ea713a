"""DVC stage ``train@<variant>``: one variant of params.yaml ``variants`` trained with every seed of params ``seeds``.

Per seed S: ``<checkpoints>/seedS/last.pt`` (after every epoch; an interrupted run resumes from it),
``train_summary.json`` (per-epoch mean losses, learning rate, val metrics, what the init loaded), the dvclive curves
``<curves>/seedS/`` (per-epoch losses, learning rate, val mAP/Fitness/MALE of the EMA weights on params
``train.val_split``), the params ``predict.splits`` predictions ``<predictions-out>/seedS/<split>.parquet`` and the
seed's record ``inputs.json`` (models.engine.run_record). With ``--features data/features`` a frozen-detector variant
(``trainable: depth_head``) trains only its depth head from each seed's cache (features@S) and predicts from it; any
other variant (profiles/paper.yaml) trains in full and predicts the shards. A seed whose record shows this run's
inputs and outputs is kept (a new seed trains alone), and the folders of seeds outside params ``seeds`` are removed.

``python -m stages.train --variant cls_ce --shards data/shards/train --curated data/curated --checkpoints
results/checkpoints/cls_ce --curves results/curves/cls_ce --features data/features --predictions-out
results/predictions/cls_ce`` (dvc.yaml's cmd). A variant trained in full on N GPUs: params.yaml ``train.launcher``
(``torchrun --standalone --nproc_per_node N``), as stages.detector.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from stages.common import add_paths, exit_stage, run_stage, stage_parser
from stages.detector import add_training_args, folders_of, where

MODULE = "stages.train"   # whose code a seed's record names (pipeline.core.code_deps)


def train(args) -> None:
    from models.train import train_seed
    from pipeline.core.params import load_params
    from pipeline.core.variants import get_variant, seed_folder, training_seeds

    seeds = training_seeds(load_params(args.params), file=args.params)
    for seed in seeds:
        train_seed(get_variant(args.variant, args.params, seed=seed), seed, folders_of(args, seed),
                   params=args.params, shards=args.shards, curated=args.curated, coco_weights=args.coco_weights,
                   resume=not args.no_resume, keep_current=MODULE, where=f"train@{args.variant}")
    keep = {seed_folder(".", s).name for s in seeds}
    for parent in (args.checkpoints, args.curves, args.predictions_out):
        for stale in sorted(p for p in parent.iterdir() if p.is_dir() and p.name.startswith("seed")
                            and p.name not in keep) if parent.is_dir() else []:
            shutil.rmtree(stale)
            print(f"train@{args.variant}: removed {stale} (not a seed of params seeds)")


def main(argv: list[str] | None = None) -> int:
    parser = stage_parser("train", __doc__)
    add_training_args(parser)
    add_paths(parser, "predictions-out")
    parser.add_argument("--features", type=Path, default=None, metavar="DIR",
                        help="the feature caches (features@<seed>: DIR/seed<S>): a frozen-detector variant trains its "
                             "depth head from them and predicts from them")
    return run_stage("train", parser, train, argv, where=where)


if __name__ == "__main__":
    exit_stage(main())
