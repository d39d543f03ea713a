"""DVC stage ``runtime@<name>``: inference and post-processing time of a trained variant (batch 1).

The models timed are params.yaml ``runtime.models`` (the paper's representative rows): name -> variant and an
optional bin interpolation, whose cost is part of the post-processing.

Times a real test frame (the first of ``data/shards/test``) so NMS sees realistic candidates; params.yaml
``runtime.device`` / ``runtime.precision`` (auto: CUDA FP16 when a GPU is present, else CPU FP32). Writes
``results/runtime/<name>.json`` (docs/CONTRACTS.md): ``name`` is table 02's row, ``variant`` the trained variant,
and ``machine`` / ``threads`` / ``torch`` say what produced the figures.
"""

from __future__ import annotations

import sys

from pipeline.core.params import load_params
from stages.common import add_paths, run_stage, stage_parser


def runtime(args) -> None:
    from models.device import set_cpu_threads
    from models.predict import PredictConfig, load_for_inference
    from models.runtime import RuntimeConfig, benchmark, write_runtime
    from models.variants import build_codec
    from pipeline.shards.reader import iter_samples
    from pipeline.core.variants import get_variant

    params = load_params(args.params)
    variant = get_variant(args.variant, args.params)
    config = RuntimeConfig.from_params(params.get("runtime"), file=args.params)
    cfg = PredictConfig.from_params(params.get("predict"), variant.train, file=args.params)
    set_cpu_threads()
    checkpoint = args.checkpoints / "last.pt"
    if not checkpoint.exists():
        raise ValueError(f"{checkpoint}: no checkpoint (run train@{variant.name} first)")
    model = load_for_inference(checkpoint, fuse=False)  # benchmark() counts its parameters, then fuses
    image = next(iter(iter_samples(args.shards)), None)
    result = benchmark(model, cfg, codec=build_codec(variant), image=None if image is None else image.image,
                       runs=config.runs, warmup=config.warmup, device=config.device,
                       precision=config.precision, interpolation=args.interpolation)
    name = args.name or variant.name
    write_runtime(args.out, result, name=name, variant=variant.name)
    print(f"runtime@{name}: {result['inference_ms']:.1f} ms + {result['postprocess_ms']:.1f} ms "
          f"({result['device']}, {result['precision']}, {result['input_size']} px) -> {args.out}")


def main(argv: list[str] | None = None) -> int:
    parser = stage_parser("runtime", __doc__)
    parser.add_argument("--variant", required=True, help="a name from params.yaml 'variants'")
    parser.add_argument("--interpolation", default="none", help="a pipeline.interpolation name (default: none)")
    parser.add_argument("--name", default=None, help="table 02's row (default: the variant's)")
    add_paths(parser, "shards", "checkpoints", "out")   # the test split's shards, the variant's checkpoints, <name>.json
    return run_stage("runtime", parser, runtime, argv)


if __name__ == "__main__":
    sys.exit(main())
