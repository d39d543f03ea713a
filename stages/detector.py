"""DVC stage ``detector@<seed>``: the 2D detector (variant 2d_only, or ``--variant``) trained with one seed.

Writes ``<checkpoints>/seed<S>/last.pt`` (after every epoch; an interrupted run resumes from it),
``train_summary.json`` and the dvclive curves ``<curves>/seed<S>/`` (models.train.train_seed); its predictions come
from features@<seed>, which runs the trained detector once for every depth head.

One GPU (or the CPU): ``dvc repro detector@0``, or by hand with the paths of dvc.yaml's cmd (``python -m
stages.detector --seed 0 --shards data/shards/train --curated data/curated --checkpoints
results/checkpoints/2d_only --curves results/curves/2d_only``). N GPUs on one machine (DistributedDataParallel;
``train.batch`` is the global batch): ``torchrun --standalone --nproc_per_node N -m stages.detector ...`` with the
same arguments; params.yaml ``train.launcher`` makes ``dvc repro`` use that launcher. A rank that fails prints its
message and exits non-zero, and torchrun then stops the others.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from stages.common import add_paths, exit_stage, run_stage, stage_parser


def add_training_args(parser: argparse.ArgumentParser, variant: str | None = None) -> None:
    """The arguments stages.detector and stages.train share: the variant (``variant``: its default, else required),
    its folders (one ``seed<S>/`` each)."""
    parser.add_argument("--variant", required=variant is None, default=variant,
                        help="a name from params.yaml 'variants'" + (f" (default: {variant})" if variant else ""))
    add_paths(parser, "shards", "curated", "checkpoints", "curves")   # the train split's shards; seed<S>/ folders
    parser.add_argument("--coco-weights", default=None,
                        help="optional official COCO YOLOX-Tiny weights (yolox_tiny.pth) you own; class layers "
                             "are re-initialised")
    parser.add_argument("--no-resume", action="store_true", help="start over even if an unfinished checkpoint exists")


def folders_of(args, seed: int):
    from models.train import SeedFolders
    from pipeline.core.variants import seed_folder

    def of(parent: Path | None) -> Path | None:
        return None if parent is None else seed_folder(parent, seed)

    return SeedFolders(of(args.checkpoints), of(args.curves), of(getattr(args, "predictions_out", None)),
                       of(getattr(args, "features", None)))


def detector(args) -> None:
    from models.train import train_seed
    from pipeline.core.variants import get_variant

    variant = get_variant(args.variant, args.params, seed=args.seed)
    train_seed(variant, args.seed, folders_of(args, args.seed), params=args.params, shards=args.shards,
               curated=args.curated, coco_weights=args.coco_weights, resume=not args.no_resume,
               where=f"detector@{args.seed}")


def where(args) -> str:
    """The stage, or ``<stage> (rank r/n)`` under torchrun: which rank's error a line is."""
    from models.engine.distributed import world_from_env

    world = world_from_env()
    name = f"detector@{args.seed}" if getattr(args, "seed", None) is not None else f"train@{args.variant}"
    return f"{name} (rank {world.rank}/{world.size})" if world.distributed else name


def main(argv: list[str] | None = None) -> int:
    parser = stage_parser("detector", __doc__)
    add_training_args(parser, variant="2d_only")
    parser.add_argument("--seed", type=int, required=True, help="the training seed (sets train.seed)")
    return run_stage("detector", parser, detector, argv, where=where)


if __name__ == "__main__":
    exit_stage(main())
