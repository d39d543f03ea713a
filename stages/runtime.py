"""DVC stage ``runtime@<name>``: inference and post-processing time of a trained variant (batch 1).

The models timed are params.yaml ``runtime.models`` (the paper's representative rows): name -> variant and an
optional bin interpolation, whose cost is part of the post-processing.

Times a real test frame (the first of ``data/shards/test``) so NMS sees realistic candidates; params.yaml
``runtime.device`` / ``runtime.precision`` (auto: CUDA FP16 when a GPU is present, else CPU FP32). Writes
``results/runtime/<name>.json`` (docs/CONTRACTS.md): ``name`` is table 02's row, ``variant`` the trained variant,
and ``machine`` / ``threads`` / ``torch`` say what produced the figures.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from pipeline.errors import AOTFormatError
from pipeline.params import load_params

SHARDS = Path("data/shards")
CHECKPOINTS = Path("results/checkpoints")
RUNTIME = Path("results/runtime")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m stages.runtime", description=__doc__.splitlines()[0])
    parser.add_argument("--variant", required=True, help="a name from params.yaml 'variants'")
    parser.add_argument("--interpolation", default="none", help="a pipeline.interpolation name (default: none)")
    parser.add_argument("--name", default=None, help="output name (default: the variant's)")
    parser.add_argument("--params", default="params.yaml", help="params file (default: params.yaml)")
    args = parser.parse_args(argv)
    from models.predict import PredictConfig, load_for_inference
    from models.runtime import RuntimeConfig, benchmark, write_runtime
    from models.engine.device import set_cpu_threads
    from models.variants import build_codec, get_variant
    from pipeline.shards.reader import iter_samples

    try:
        params = load_params(args.params)
        variant = get_variant(args.variant, args.params)
        runtime = RuntimeConfig.from_params(params.get("runtime"), file=args.params)
        cfg = PredictConfig.from_params(params.get("predict"), variant.train, file=args.params)
        set_cpu_threads()
        checkpoint = CHECKPOINTS / variant.name / "last.pt"
        if not checkpoint.exists():
            raise ValueError(f"{checkpoint}: no checkpoint (run train@{variant.name} first)")
        model = load_for_inference(checkpoint, fuse=False)  # benchmark() counts its parameters, then fuses
        image = next(iter(iter_samples(SHARDS / "test")), None)
        result = benchmark(model, cfg, codec=build_codec(variant), image=None if image is None else image.image,
                           runs=runtime.runs, warmup=runtime.warmup, device=runtime.device,
                           precision=runtime.precision, interpolation=args.interpolation)
    except (AOTFormatError, ValueError) as exc:
        print(f"runtime: error: {exc}", file=sys.stderr)
        return 2
    name = args.name or variant.name
    out = RUNTIME / f"{name}.json"
    write_runtime(out, result, name=name, variant=variant.name)
    print(f"runtime@{name}: {result['inference_ms']:.1f} ms + {result['postprocess_ms']:.1f} ms "
          f"({result['device']}, {result['precision']}, {result['input_size']} px) -> {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
