"""Benchmark: decoding + resizing AOT-size frames (2448 x 2048 PNGs) to the paper's 2464 input with the training
data loader (models.engine.loader) and 0, 1 and 2 worker processes: images/s, which should grow near-linearly
with the workers while cores are free.

    python -m bench.bench_decode                  # 20 synthetic frames at AOT's camera
    python -m bench.bench_decode --frames 10 --size 1248
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

from bench.bench_gpu import synthetic_samples
from bench.record import Row, add_option, write, x

LINEAR = 0.8   # "near-linear": w workers give at least 0.8 w x one worker's speed, while there are cores for them


def decode_speed(samples, *, workers: int, size: int, batch: int, repeats: int) -> float:
    """Best images/s over ``repeats`` passes of one epoch through the loader (the least disturbed pass)."""
    from models.data import list_source
    from models.engine.distributed import World
    from models.engine.loader import EpochPlan, epoch_loader

    source = list_source(samples, None)
    plan = EpochPlan(epoch=0, batch=batch, size=size, aug=None, seed=0, resize="stretch")
    best = 0.0
    for _ in range(repeats):
        t0 = time.perf_counter()
        n = sum(b.images.shape[0] for b in epoch_loader(source, plan, World(), workers=workers))
        best = max(best, n / (time.perf_counter() - t0))
    return best


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.bench_decode", description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=20)
    parser.add_argument("--width", type=int, default=2448)
    parser.add_argument("--height", type=int, default=2048)
    parser.add_argument("--size", type=int, default=2464)
    parser.add_argument("--batch", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--workers", type=int, nargs="+", default=[0, 1, 2])
    add_option(parser)
    args = parser.parse_args(argv)

    with tempfile.TemporaryDirectory() as tmp:
        samples = synthetic_samples(Path(tmp) / "synth", width=args.width, height=args.height, flights=1,
                                    seconds=args.frames / 10)
        mb = sum(len(s.image) for s in samples) / len(samples) / 1e6
        print(f"{len(samples)} frames {args.width} x {args.height} ({mb:.1f} MB PNG each) -> {args.size} px "
              f"stretch, batch {args.batch}, {os.cpu_count()} cores")
        speeds = {}
        for w in args.workers:
            speeds[w] = decode_speed(samples, workers=w, size=args.size, batch=args.batch, repeats=args.repeats)
            print(f"  workers {w}: {speeds[w]:.2f} images/s" +
                  (f"  ({speeds[w] / speeds[args.workers[0]]:.2f}x workers {args.workers[0]})" if w else ""))
    what = (f"decoding + resizing {len(samples)} {args.width} x {args.height} PNGs ({mb:.1f} MB each) to "
            f"{args.size} px with the training loader, batch {args.batch}, best of {args.repeats}, {os.cpu_count()} cores")
    write(args.record, "bench_decode", rows(speeds, what), argv, figures={"images_per_s": speeds, "mb_per_frame": mb})
    return 0


def rows(speeds: dict[int, float], what: str) -> list[Row]:
    """Each worker count against the first; where a worker count has its cores, the target is near-linear growth
    over one worker."""
    first, *rest = speeds
    out = []
    for w in rest:
        one = speeds.get(1)
        applies = one is not None and 1 < w <= (os.cpu_count() or 1)
        out.append(Row(f"{what}, {w} workers", f"{speeds[w]:.2f} images/s",
                       f"{first} workers {speeds[first]:.2f} images/s",
                       x(speeds[w] / speeds[first]), f">= {LINEAR * w:g}x one worker" if applies else "",
                       speeds[w] >= LINEAR * w * one if applies else None))
    return out


if __name__ == "__main__":
    sys.exit(main())
