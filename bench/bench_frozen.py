"""Benchmark: one frozen-detector depth variant's fine-tune + predict as they ran before the feature cache (the whole
frozen detector forward in every step, validation and prediction) against features@ once + head-only training +
predictions from the cache, side by side in one run on generated shards (random 512 x 432 frames by default, the
default camera's size, laid out as tests/shard_tree.py lays out a tiny AOT tree: 3 train, 1 val, 1 test flight).

    python -m bench.bench_frozen                     # 40 frames a flight: 120 train, 40 val, 40 test
    python -m bench.bench_frozen --frames 296        # about the default's 887 train frames

Reports seconds, the ratios, the cache size, and what K frozen variants cost each way (K x before vs once + K x
after). The weights are a random 2d_only network (speed does not depend on them).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
import time
from pathlib import Path

from bench.record import Row, add_option, write, x


def make_shards(root: Path, frames: int, width: int, height: int) -> Path:
    """A shard tree of 5 flights x ``frames`` random frames (tests/shard_tree.py's layout, resized)."""
    import tests.shard_tree as tree
    from pipeline.shards.writer import ShardOptions, shard_dataset

    tree.W, tree.H, tree.FRAMES_PER_FLIGHT = width, height, frames
    made = tree.make_tree(root)
    shard_dataset(made["curated"], made["raw"], root / "shards",
                  ShardOptions(samples_per_shard=1000, bytes_per_shard=10**9, parquet_row_group_size=128))
    return made["curated"]


def random_checkpoint(path: Path) -> None:
    import torch
    from dataclasses import asdict

    from models.checkpoint import save_checkpoint
    from models.network.yolox import build_yolox

    torch.manual_seed(0)
    model = build_yolox()
    save_checkpoint(path, {"model": model.state_dict(), "ema": model.state_dict(), "network": asdict(model.config)})


def timed(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.bench_frozen", description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=40, help="frames per flight (train: 3x, val and test: 1x)")
    parser.add_argument("--width", type=int, default=512)
    parser.add_argument("--height", type=int, default=432)
    parser.add_argument("--size", type=int, default=320, help="train.input_size")
    parser.add_argument("--variants", type=int, default=15, help="K frozen variants for the totals")
    parser.add_argument("--no-val", action="store_true",
                        help="no per-epoch validation (its scoring, pipeline.metrics, costs the same both ways)")
    parser.add_argument("--train-dtype", choices=("fp32", "fp16"), default="fp32")
    add_option(parser)
    args = parser.parse_args(argv)

    import torch

    from models.device import set_cpu_threads
    from models.engine.feature_cache import EvalSpec, build_features
    from models.predict import PredictConfig, load_for_inference, predict_split
    from models.train import predict_from_features, train_config, train_from_features, train_variant
    from pipeline.core.variants import Variant

    set_cpu_threads()
    with tempfile.TemporaryDirectory(prefix="bench_frozen_") as tmp:
        root = Path(tmp)
        curated = make_shards(root, args.frames, args.width, args.height)
        shards, ckpt = root / "shards", root / "2d_only" / "last.pt"
        random_checkpoint(ckpt)
        train = {"input_size": args.size, "crop": None, "epochs": 1, "batch": 8, "warmup_epochs": 0.1, "no_aug_epochs": 0,
                 "trainable": "depth_head", "device": "cpu", "workers": 0}
        variant = Variant("sigmoid_sl1", {"head": "regression", "encoding": "sigmoid", "loss": "sl1", "d_min": 0.0,
                                          "d_max": 700.0}, 1.0, str(ckpt), train)
        if args.no_val:
            curated = None
        cfg = train_config(variant, 0)
        pcfg = PredictConfig(input_size=args.size, device="cpu")
        codec = None
        from models.build import build_codec

        codec = build_codec(variant)

        def before():
            train_variant(variant, shards / "train", root / "before", curated=curated, progress=False, seed=0)
            model = load_for_inference(root / "before" / "last.pt", "cpu")
            predict_split(model, shards / "test", root / "before_pred" / "test.parquet", pcfg, codec=codec,
                          progress=False)

        def features():
            build_features(ckpt, shards, root / "features", cfg, val=EvalSpec("val", PredictConfig(input_size=args.size)),
                           predict=[EvalSpec("test", pcfg)], train_dtype=args.train_dtype, variants=[variant.name],
                           progress=False)

        def after():
            train_from_features(variant, root / "features", root / "after", seed=0, shards=shards, curated=curated,
                                progress=False)
            predict_from_features(variant, root / "features", root / "after" / "last.pt", root / "after_pred", pcfg,
                                  ["test"])

        t_before, t_features, t_after = timed(before), timed(features), timed(after)
        size = sum(p.stat().st_size for p in (root / "features").rglob("*") if p.is_file())
        train_size = sum(p.stat().st_size for p in (root / "features" / "train").rglob("*") if p.is_file())
        k = args.variants
        print(f"frames: {3 * args.frames} train, {args.frames} val, {args.frames} test at {args.width}x{args.height}"
              f" -> {args.size} px; {torch.get_num_threads()} torch threads")
        print(f"before: fine-tune + predict, one variant        {t_before:8.1f} s")
        print(f"after:  features@ once                          {t_features:8.1f} s")
        print(f"after:  head-only train + predict, one variant  {t_after:8.1f} s   ({t_before / t_after:.1f}x faster)")
        print(f"{k} variants: before {k * t_before:.0f} s, after {t_features + k * t_after:.0f} s "
              f"({k * t_before / (t_features + k * t_after):.1f}x)")
        print(f"cache: {size / 2**20:.1f} MiB ({train_size / 2**20:.1f} MiB train stems/targets, {args.train_dtype}); "
              f"{size / (5 * args.frames) / 2**10:.0f} KiB per frame")
    what = (f"frozen-detector depth fine-tune (one epoch{'' if args.no_val else ', its validation'} and test "
            f"predictions), {3 * args.frames} train / {args.frames} val / {args.frames} test random {args.width} x "
            f"{args.height} frames at {args.size} px")
    before_k, after_k = k * t_before, t_features + k * t_after
    rows = [Row(f"{what}: one variant", f"head-only train + predict from the cache {t_after:.1f} s (the cache: "
                f"`features@` once {t_features:.1f} s, {size / 2**20:.1f} MiB)",
                f"the frozen detector's forward in every step: {t_before:.1f} s", x(t_before / t_after)),
            Row(f"{what}: {k} variants", f"{after_k:.0f} s", f"{before_k:.0f} s", x(before_k / after_k),
                f"faster for the {k} depth variants of a seed", before_k > after_k)]
    write(args.record, "bench_frozen", rows, argv,
          figures={"before_s": t_before, "features_s": t_features, "after_s": t_after, "cache_bytes": size,
                   "train_cache_bytes": train_size, "variants": k})
    return 0


if __name__ == "__main__":
    sys.exit(main())
