"""Benchmark: does ``torch.compile`` pay within one detector training? Compiled against eager, with its cost.

The default detector's bare train step (forward, fp32 loss, backward, SGD on one fixed batch), compiled and eager,
in one process, round by round, with the compile's own cost.

    python -m bench.bench_compile                   # the default's step: params.yaml's crop, batch, 2d_only precision
    python -m bench.bench_compile --size 320 --precision fp32 --rounds 2

The compiled network's first step (Dynamo's trace and Inductor's C++ build, forward and backward) is timed apart,
each in a process of its own: cold, with Inductor's on-disk cache empty (a fresh machine: a cache folder of its
own, removed after), then warm, on the cache the cold one filled (what every later stage on the machine pays:
Dynamo traces again, Inductor's cache answers). The steps after it alternate with eager ones, ``--steps`` per
round. Break-even: the warm compile's cost over the time a compiled step saves, in steps, against the steps of one
detector training (train.epochs x iterations per epoch of data/shards/train, or ``--steps-per-run``): each
detector@ stage is a process of its own, so it pays the compile once per seed.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import torch

from bench.bench_gpu import bare_step, synthetic_samples
from bench.record import ROOT, Row, add_option, write, x

TRAIN_MANIFEST = Path("data/shards/train/manifest.json")


def default_step() -> dict:
    """The default detector's step settings: variants.2d_only's TrainConfig, as detector@ resolves it."""
    from models.train import train_config
    from pipeline.core.variants import get_variant

    cfg = train_config(get_variant("2d_only"))
    return {"size": cfg.train_side, "batch": cfg.batch, "precision": cfg.precision, "epochs": cfg.epochs,
            "channels_last": cfg.channels_last}


def steps_per_run(epochs: int, batch: int) -> int | None:
    """A detector training's steps on the current train split, one process (None where the shards have not been
    built)."""
    from models.engine.distributed import padded_epoch_length

    if not TRAIN_MANIFEST.is_file():
        return None
    samples = json.loads(TRAIN_MANIFEST.read_text(encoding="utf-8"))["samples"]
    return epochs * math.ceil(padded_epoch_length(samples, batch, 1) / batch)


def timed(step, n: int) -> float:
    t0 = time.perf_counter()
    for _ in range(n):
        step()
    return (time.perf_counter() - t0) / n


def first_step(samples, kw: dict) -> float:
    """Seconds of a compiled network's first step less those of an eager network's first step."""
    eager_first = timed(bare_step(samples, **kw), 1)
    return timed(bare_step(samples, **kw, compile=True), 1) - eager_first


def first_step_in_process(args: argparse.Namespace, cache: Path) -> float:
    """``first_step`` in a fresh interpreter with Inductor's cache in ``cache``."""
    cmd = [sys.executable, "-m", "bench.bench_compile", "--first-step-only", "--size", str(args.size),
           "--batch", str(args.batch), "--precision", args.precision]
    done = subprocess.run(cmd, env={**os.environ, "TORCHINDUCTOR_CACHE_DIR": str(cache)}, cwd=ROOT,
                          capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"bench_compile: the compiled first step failed (exit {done.returncode}):\n"
                         f"{done.stderr[-2000:]}")
    return float(json.loads(done.stdout.strip().splitlines()[-1])["first_step_s"])


def main(argv: list[str] | None = None) -> int:
    d = default_step()
    parser = argparse.ArgumentParser(prog="python -m bench.bench_compile", description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=d["size"], help=f"input side in px (default {d['size']}: "
                        "train.crop, the detector's training windows)")
    parser.add_argument("--batch", type=int, default=d["batch"])
    parser.add_argument("--precision", default=d["precision"],
                        help=f"fp32 | bf16 | auto (default {d['precision']}: variants.2d_only's)")
    parser.add_argument("--rounds", type=int, default=4, help="alternating rounds after the warm-up (default 4)")
    parser.add_argument("--steps", type=int, default=5, help="steps of each side per round (default 5)")
    parser.add_argument("--steps-per-run", type=int, default=None,
                        help="steps of one detector training (default: train.epochs x the train shards' iterations)")
    parser.add_argument("--first-step-only", action="store_true", help=argparse.SUPPRESS)
    add_option(parser)
    args = parser.parse_args(argv)
    from models.device import check_precision, set_cpu_threads

    threads = set_cpu_threads()
    precision = check_precision(args.precision, torch.device("cpu"))
    per_run = args.steps_per_run or steps_per_run(d["epochs"], args.batch)
    with tempfile.TemporaryDirectory() as tmp:
        samples = synthetic_samples(Path(tmp) / "synth", width=512, height=432, flights=1, seconds=2.0)
        kw = dict(device="cpu", size=args.size, batch=args.batch, precision=precision, resize="letterbox",
                  channels_last=d["channels_last"])
        if args.first_step_only:
            print(json.dumps({"first_step_s": first_step(samples, kw)}))
            return 0
        cache = Path(tmp) / "inductor"
        cold_s = first_step_in_process(args, cache)
        compile_s = first_step_in_process(args, cache)
        os.environ["TORCHINDUCTOR_CACHE_DIR"] = str(cache)
        eager, compiled = bare_step(samples, **kw), bare_step(samples, **kw, compile=True)
        for _ in range(3):
            eager(), compiled()
        rounds = {"eager": [], "compiled": []}
        for _ in range(args.rounds):
            rounds["eager"].append(args.batch / timed(eager, args.steps))
            rounds["compiled"].append(args.batch / timed(compiled, args.steps))
    e, c = statistics.median(rounds["eager"]), statistics.median(rounds["compiled"])
    saved = args.batch / e - args.batch / c            # seconds a compiled step saves
    break_even = compile_s / saved if saved > 0 else math.inf
    after = "never (a compiled step saves nothing)" if math.isinf(break_even) else f"after {break_even:,.0f} steps"
    setting = (f"batch {args.batch} at {args.size} px, {precision}, "
               f"{'channels_last' if d['channels_last'] else 'NCHW'}, {threads} threads")
    print(f"CPU, {setting}: compile {cold_s:.1f} s cold, {compile_s:.1f} s warm (the first step, less an eager "
          f"first step)")
    print(f"  eager    {e:6.2f} images/s  (rounds: {', '.join(f'{v:.1f}' for v in rounds['eager'])})")
    print(f"  compiled {c:6.2f} images/s  (rounds: {', '.join(f'{v:.1f}' for v in rounds['compiled'])}): {c / e:.2f}x")
    run = f"{per_run} steps of one detector training" if per_run else "one detector training (no train shards here)"
    print(f"  break-even {after}; {run}")
    pays = None if per_run is None else break_even <= per_run
    rows = [Row(f"`torch.compile` on the detector's bare train step, {setting}, median of {args.rounds} alternating "
                f"rounds of {args.steps} steps",
                f"{c:.2f} images/s; compile {cold_s:.0f} s cold, {compile_s:.0f} s warm",
                f"eager {e:.2f} images/s", f"{x(c / e)}; break-even {after}",
                f"pays within {run}", pays)]
    write(args.record, "bench_compile", rows, argv,
          figures={"compile_cold_s": cold_s, "compile_warm_s": compile_s, "eager_images_per_s": rounds["eager"],
                   "compiled_images_per_s": rounds["compiled"], "steps_per_run": per_run, "threads": threads,
                   "break_even_steps": None if math.isinf(break_even) else break_even, "precision": precision})
    return 0


if __name__ == "__main__":
    sys.exit(main())
