"""DVC stage ``train@<variant>``: train one variant of params.yaml ``variants`` on ``data/shards/train``.

Writes ``results/checkpoints/<variant>/last.pt`` (after every epoch; an interrupted run resumes from it),
``train_summary.json`` (per-epoch mean losses, learning rate, val metrics, what the init loaded) and the dvclive
training curves ``results/curves/<variant>/`` (per-epoch losses, learning rate, val mAP/Fitness/MALE of the EMA
weights on params ``train.val_split``).

One GPU (or the CPU): ``python -m stages.train --variant 2d_only``. N GPUs on one machine (DistributedDataParallel;
``train.batch`` is the global batch): ``torchrun --standalone --nproc_per_node N -m stages.train --variant
2d_only``; params.yaml ``train.launcher`` makes ``dvc repro`` use that launcher. A rank that fails prints its
message and exits non-zero, and torchrun then stops the others.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from pipeline.errors import AOTFormatError

SHARDS = Path("data/shards")
CURATED = Path("data/curated")
CHECKPOINTS = Path("results/checkpoints")
CURVES = Path("results/curves")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m stages.train", description=__doc__.splitlines()[0])
    parser.add_argument("--variant", required=True, help="a name from params.yaml 'variants'")
    parser.add_argument("--params", default="params.yaml", help="params file (default: params.yaml)")
    parser.add_argument("--coco-weights", default=None,
                        help="optional official COCO YOLOX-Tiny weights (yolox_tiny.pth) you own; class layers "
                             "are re-initialised")
    parser.add_argument("--no-resume", action="store_true", help="start over even if an unfinished checkpoint exists")
    args = parser.parse_args(argv)
    from models.engine.distributed import world_from_env
    from models.train import train_variant
    from models.variants import get_variant

    world = world_from_env()
    where = f"train (rank {world.rank}/{world.size})" if world.distributed else "train"
    try:
        variant = get_variant(args.variant, args.params)
        summary = train_variant(variant, SHARDS / "train", CHECKPOINTS / variant.name,
                                coco_weights=args.coco_weights, resume=not args.no_resume, curated=CURATED,
                                curves_dir=CURVES / variant.name)
    except (AOTFormatError, ValueError) as exc:  # bad params, device or data: one clear line
        if not getattr(exc, "rank_reported", False):
            print(f"{where}: error: {exc}", file=sys.stderr)
        return 2
    if not world.is_main:
        return 0
    last = summary["history"][-1] if summary["history"] else {}
    print(f"train@{variant.name}: {summary['epochs_done']} epoch(s), final mean loss {last.get('total', float('nan')):.4f}"
          f" -> {CHECKPOINTS / variant.name / 'last.pt'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
