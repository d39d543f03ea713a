"""DVC stage ``train@<variant>``: train one variant of params.yaml ``variants`` on ``data/shards/train``.

Writes ``results/checkpoints/<variant>/last.pt`` (after every epoch; an interrupted run resumes from it),
``train_summary.json`` (per-epoch mean losses, learning rate, val metrics, what the init loaded) and the dvclive
training curves ``results/curves/<variant>/`` (per-epoch losses, learning rate, val mAP/Fitness/MALE of the EMA
weights on params ``train.val_split``, whose shards sit beside ``--shards``).

One GPU (or the CPU): ``dvc repro train@2d_only``, or by hand with the paths of dvc.yaml's cmd (``python -m
stages.train --variant 2d_only --shards data/shards/train --curated data/curated --checkpoints
results/checkpoints/2d_only --curves results/curves/2d_only``). N GPUs on one machine (DistributedDataParallel;
``train.batch`` is the global batch): ``torchrun --standalone --nproc_per_node N -m stages.train ...`` with the same
arguments; params.yaml ``train.launcher`` makes ``dvc repro`` use that launcher. A rank that fails prints its
message and exits non-zero, and torchrun then stops the others.
"""

from __future__ import annotations

import sys

from stages.common import add_paths, run_stage, stage_parser


def train(args) -> None:
    from models.engine.distributed import world_from_env
    from models.train import train_variant
    from pipeline.core.variants import get_variant

    variant = get_variant(args.variant, args.params)
    summary = train_variant(variant, args.shards, args.checkpoints, coco_weights=args.coco_weights,
                            resume=not args.no_resume, curated=args.curated, curves_dir=args.curves)
    if not world_from_env().is_main:
        return
    last = summary["history"][-1] if summary["history"] else {}
    print(f"train@{variant.name}: {summary['epochs_done']} epoch(s), final mean loss {last.get('total', float('nan')):.4f}"
          f" -> {args.checkpoints / 'last.pt'}")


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
    parser.add_argument("--no-resume", action="store_true", help="start over even if an unfinished checkpoint exists")
    return run_stage("train", parser, train, argv, where=where)


if __name__ == "__main__":
    sys.exit(main())
