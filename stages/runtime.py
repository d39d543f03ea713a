"""DVC stage ``runtime``: table 02_performance and results/RUNTIME.md, every row of params ``runtime.models`` timed in
one process, round by round (models.runtime.time_rows).

A row is a trained variant (its checkpoint of seed ``runtime.seed``) with an optional bin interpolation, whose cost
is part of the post-processing. Each row times a real test frame (the first of the test shards) so that NMS sees
realistic candidates, on ``runtime.device`` / ``runtime.precision`` (auto: CUDA FP16 when a GPU is present, else CPU
FP32). Writes ``<out>/<row>.json`` (docs/CONTRACTS.md: the milliseconds with their spread over the rounds, and
``machine`` / ``threads`` / ``torch``, what produced them), ``02_performance.{tex,md,csv}`` to ``--tables-out`` and
RUNTIME.md: the table, where each row was measured and the paper's runtime claims. These are measurements, so they
differ between runs and machines; keeping them out of the ``tables`` stage leaves REPORT.md byte-reproducible.
"""

from __future__ import annotations

import shutil

from pipeline.core.params import load_params
from stages.common import add_paths, exit_stage, run_stage, stage_parser


def runtime(args) -> None:
    from models.build import build_codec
    from models.device import set_cpu_threads
    from models.predict import PredictConfig, load_for_inference
    from models.runtime import RuntimeConfig, prepare_row, time_rows, write_runtime
    from pipeline.core.variants import get_variant, seed_folder
    from pipeline.reporting.runtime_table import runtime_rows, write_runtime_report
    from pipeline.shards.reader import iter_samples

    params = load_params(args.params)
    config = RuntimeConfig.from_params(params.get("runtime"), file=args.params)
    seed = int((params.get("runtime") or {}).get("seed", 0))
    rows = runtime_rows(params.get("runtime"), params.get("variants") or {}, file=args.params)
    set_cpu_threads()
    image = next(iter(iter_samples(args.shards)), None)
    timed = []
    for row in rows:
        variant = get_variant(row.variant, args.params)
        checkpoint = seed_folder(args.checkpoints / row.variant, seed) / "last.pt"
        if not checkpoint.exists():
            raise ValueError(f"{checkpoint}: no checkpoint (train {row.variant} first)")
        cfg = PredictConfig.from_params(params.get("predict"), variant.train, file=args.params)
        model = load_for_inference(checkpoint, fuse=False)   # prepare_row counts its parameters, then fuses
        timed.append(prepare_row(row.name, row.variant, model, cfg, codec=build_codec(variant),
                                 image=None if image is None else image.image, device=config.device,
                                 precision=config.precision, interpolation=row.interpolation))
    results = time_rows(timed, runs=config.runs, rounds=config.rounds, warmup=config.warmup)
    if args.out.exists():
        shutil.rmtree(args.out)
    for row in rows:
        write_runtime(args.out / f"{row.name}.json", results[row.name], name=row.name, variant=row.variant)
        r = results[row.name]
        print(f"runtime: {row.name}: {r['inference_ms']:.1f} ms (rounds {r['inference_ms_spread'][0]:.1f}-"
              f"{r['inference_ms_spread'][1]:.1f}) + {r['postprocess_ms']:.2f} ms ({r['device']}, {r['precision']}, "
              f"{r['input_size']} px)")
    print("runtime: " + write_runtime_report(params, args.out, args.tables_out, args.report_out, file=args.params))


def main(argv: list[str] | None = None) -> int:
    parser = stage_parser("runtime", __doc__)
    # the test split's shards; every variant's checkpoints (<variant>/seed<S>/); the rows' JSONs; table 02; RUNTIME.md
    add_paths(parser, "shards", "checkpoints", "out", "tables-out", "report-out")
    return run_stage("runtime", parser, runtime, argv)


if __name__ == "__main__":
    exit_stage(main())
