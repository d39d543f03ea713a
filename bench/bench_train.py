"""Benchmark: the whole training loop of ``train@2d_only`` (models.engine.loop.fit: data loader, augmentation, EMA,
LR schedule, checkpoints) against our bare train step (forward, loss, backward, SGD on one fixed batch), side by
side in one run on the CPU at the CPU default's settings (batch 8, 320 px, letterbox). The ratio is the share of
a step's time that data preparation and bookkeeping still cost once the loader's workers run beside training.

    python -m bench.bench_train                     # 64 synthetic frames at the default camera, 16 steps each
    python -m bench.bench_train --workers 0 2 --steps 24
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import torch

from bench.bench_gpu import bare_step_speed, synthetic_samples
from bench.record import Row, add_option, write, x


def loop_speed(samples, *, steps: int, batch: int, size: int, workers: int, out_dir: Path,
               channels_last: bool = False) -> float:
    """Images/s of the whole loop over ``steps`` steps (augmented epochs, as train@2d_only's first ones);
    ``channels_last``: train.channels_last (the network and its inputs in NHWC)."""
    from models.data import list_source
    from models.engine.train_config import TrainConfig
    from models.engine.loop import FitOptions, ShardSteps, fit
    from models.network.yolox import build_yolox

    n = steps * batch
    cfg = TrainConfig(input_size=size, crop=None, epochs=2, batch=batch, no_aug_epochs=0, workers=workers, device="cpu",
                      channels_last=channels_last)
    torch.manual_seed(0)
    model = build_yolox()
    t0 = time.perf_counter()
    fit(model, ShardSteps(list_source(samples[:n // 2], 0)), cfg, out_dir, FitOptions(progress=False, resume=False))
    return n / (time.perf_counter() - t0)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.bench_train", description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=16, help="steps of each measurement (default 16)")
    parser.add_argument("--batch", type=int, default=8)
    parser.add_argument("--size", type=int, default=320)
    parser.add_argument("--workers", type=int, nargs="+", default=[0, 2])
    add_option(parser)
    args = parser.parse_args(argv)
    from models.device import set_cpu_threads

    threads = set_cpu_threads()
    with tempfile.TemporaryDirectory() as tmp:
        frames = args.steps * args.batch // 2
        samples = synthetic_samples(Path(tmp) / "synth", width=512, height=432, flights=max(1, frames // 50),
                                    seconds=max(1.0, frames / max(1, frames // 50) / 10))
        print(f"CPU, {threads} torch threads: batch {args.batch} at {args.size} px, {len(samples)} synthetic frames")
        bare = bare_step_speed(samples, device="cpu", size=args.size, batch=args.batch, precision="fp32",
                               steps=max(2, args.steps // 2), resize="letterbox")
        print(f"  bare train step:            {bare:6.2f} images/s")
        loops = {}
        for w in args.workers:
            loops[w] = loop = loop_speed(samples, steps=args.steps, batch=args.batch, size=args.size, workers=w,
                                         out_dir=Path(tmp) / f"ckpt{w}")
            print(f"  whole loop, workers {w}:      {loop:6.2f} images/s  ({loop / bare:.2f}x the bare step)")
    setting = f"batch {args.batch} at {args.size} px, {len(samples)} synthetic frames"
    rows = [Row(f"our bare train step (forward, loss, backward, SGD on one fixed batch), {setting}",
                f"{bare:.2f} images/s")]
    rows += [Row(f"the whole `train@2d_only` loop (data, augmentation, EMA, schedule, checkpoints), "
                 f"`train.workers` {w}, {args.steps} steps, {setting}", f"{loop:.2f} images/s",
                 f"our bare step {bare:.2f} images/s", f"{x(loop / bare)} the bare step") for w, loop in loops.items()]
    write(args.record, "bench_train", rows, argv, figures={"bare_images_per_s": bare, "loop_images_per_s": loops,
                                                           "threads": threads, "frames": len(samples)})
    return 0


if __name__ == "__main__":
    sys.exit(main())
