"""Benchmark: writing the shards of a split, side by side with `cp` of the same image files and with
`webdataset.ShardWriter` on the same samples, in one run on the same page-cached files.

    python -m bench.bench_shards                       # synthetic AOT tree (pipeline.sources.synthetic)
    python -m bench.bench_shards --images aot-size     # 2448 x 2048 PNGs of real AOT size (~2-3 MB each)

Targets: within 1.5x of cp, and not slower than ShardWriter. "ours" is the whole job of the shard
stage for one split: PNG header checks, planning, tar shards with their sha256, Parquet shards, manifest.
Each method runs --repeats times; the best time counts (the least disturbed by other load on the machine).
"sha256 alone" hashes the same image bytes and writes nothing: the floor of any writer whose manifest carries the
shards' sha256 (on a CPU without SHA instructions, sha256 runs at about 150 MB/s against cp's 700).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import webdataset as wds

from bench.record import Row, add_option, write, x
from pipeline.aot.classes import class_from_id
from pipeline.aot.layout import GROUNDTRUTH_JSON, image_key, parse_image_key, sample_key
from pipeline.shards.records import SampleRecord
from pipeline.shards.writer import ShardOptions, write_split


def synthetic_tree(root: Path, flights: int, seconds: float, seed: int) -> None:
    from pipeline.sources.synthetic import generate

    generate(root, seed=seed, parts=["part1"], flights=flights, seconds=seconds, progress=True)


def aot_size_tree(root: Path, count: int, seed: int) -> None:
    """PNGs of the real AOT size: a smooth sky gradient plus sensor noise compresses to about 2-3 MB."""
    rng = np.random.default_rng(seed)
    flight = f"{seed:032x}"
    folder = root / "part1" / "Images" / flight
    folder.mkdir(parents=True)
    sky = np.linspace(90, 200, 2048, dtype=np.float32)[:, None] + np.zeros((1, 2448), np.float32)
    frames = []
    for i in range(count):
        noise = rng.normal(0, 2.0, sky.shape).astype(np.float32)
        image = np.clip(sky + noise, 0, 255).astype(np.uint8)
        time_ns = 1_600_000_000_000_000_000 + i * 100_000_000
        ok, buf = cv2.imencode(".png", image)
        (root / image_key("part1", flight, time_ns)).write_bytes(buf.tobytes())
        frames.append({"time": time_ns, "blob": {"frame": i}, "flight_id": flight,
                       "img_name": image_key("part1", flight, time_ns).rsplit("/", 1)[1]})
    gt = {"samples": {flight: {"metadata": {"resolution": {"width": 2448, "height": 2048}}, "entities": frames}}}
    (root / "part1" / "ImageSets").mkdir(parents=True)
    (root / "part1" / GROUNDTRUTH_JSON).write_text(json.dumps(gt))


def records_from_tree(root: Path) -> list[SampleRecord]:
    """Every frame of the tree as a sample, with its labels from groundtruth.json (no curation)."""
    records = []
    for gt_path in sorted(root.glob(f"*/{GROUNDTRUTH_JSON}")):
        part = gt_path.parent.parent.name
        samples = json.loads(gt_path.read_text())["samples"]
        for flight_id, flight in sorted(samples.items()):
            res = flight["metadata"]["resolution"]
            frames: dict[int, dict] = {}
            for e in flight["entities"]:
                f = frames.setdefault(e["blob"]["frame"], {"time_ns": e["time"], "img_name": e["img_name"],
                                                           "objects": []})
                if "id" in e and e.get("bb"):
                    r = e["blob"].get("range_distance_m")
                    x, y, w, h = e["bb"]
                    f["objects"].append({
                        "object_id": e["id"], "class": class_from_id(e["id"]), "x": float(x), "y": float(y),
                        "w": float(w), "h": float(h),
                        "range_m": None if r is None or (isinstance(r, float) and math.isnan(r)) else float(r),
                        "planned": r is not None and not (isinstance(r, float) and math.isnan(r)),
                        "is_above_horizon": int(e.get("labels", {}).get("is_above_horizon", 0))})
            for frame, f in sorted(frames.items()):
                key = f"{part}/Images/{flight_id}/{f['img_name']}"
                parse_image_key(key)
                if not (root / key).exists():
                    continue
                meta = {"key": sample_key(part, flight_id, frame), "part": part, "flight_id": flight_id,
                        "frame": frame, "time_ns": f["time_ns"], "img_name": f["img_name"],
                        "width": res["width"], "height": res["height"],
                        "objects": sorted(f["objects"], key=lambda o: o["object_id"])}
                records.append(SampleRecord(meta["key"], root / key, meta))
    return records


def run_cp(records: list[SampleRecord], out: Path) -> None:
    out.mkdir()
    paths = [str(r.image_path) for r in records]
    for i in range(0, len(paths), 500):  # bounded argument lists
        subprocess.run(["cp", *paths[i:i + 500], str(out)], check=True)


def run_sha256(records: list[SampleRecord], out: Path) -> None:
    """Only the sha256 of the same image bytes (read from the page cache): the floor of any writer that publishes
    the shards' sha256 (the manifest does), whatever it does besides."""
    out.mkdir()
    digest = hashlib.sha256()
    for r in records:
        digest.update(r.image_path.read_bytes())


def run_ours(records: list[SampleRecord], out: Path, opts: ShardOptions) -> None:
    write_split(records, out, "bench", opts)


def run_shardwriter(records: list[SampleRecord], out: Path, opts: ShardOptions) -> None:
    out.mkdir()
    with wds.ShardWriter(str(out / "bench-%06d.tar"), maxcount=opts.samples_per_shard,
                         maxsize=opts.bytes_per_shard, verbose=0) as sink:
        for r in records:
            with open(r.image_path, "rb") as fh:
                png = fh.read()
            sink.write({"__key__": r.key, "png": png, "json": r.json_bytes})


def timed(fn, out_root: Path, name: str, repeats: int) -> list[float]:
    times = []
    for i in range(repeats):
        out = out_root / f"{name}-{i}"
        t0 = time.perf_counter()
        fn(out)
        times.append(time.perf_counter() - t0)
        shutil.rmtree(out)
    return times


def rows(report: dict, args: argparse.Namespace) -> list[Row]:
    """Ours against cp (target <= 1.5x) and ShardWriter (<= 1x); the sha256 floor and the workers, no target."""
    best = report["best_s"]
    what = (f"shard writing, {report['samples']} {args.images} samples ({report['image_bytes'] / 1e6:.1f} MB of PNG), "
            f"best of {args.repeats}")
    out = [Row(what, f"{best['ours']:.3f} s", f"`cp` {best['cp']:.3f} s", f"{x(report['ours_vs_cp'])} cp",
               "<= 1.5x cp", report["ours_vs_cp"] <= 1.5),
           Row(what, f"{best['ours']:.3f} s", f"`webdataset.ShardWriter` {best['wds.ShardWriter']:.3f} s",
               f"{x(report['ours_vs_shardwriter'])} ShardWriter", "<= 1x ShardWriter",
               report["ours_vs_shardwriter"] <= 1.0),
           Row(f"{what}: the sha256 of the same bytes alone (the floor of any writer that hashes its shards)",
               f"{best['sha256 alone']:.3f} s", f"`cp` {best['cp']:.3f} s", f"{x(report['sha256_alone_vs_cp'])} cp")]
    for w, speedup in report["speedup_by_workers"].items():
        out.append(Row(f"{what}, `shard.workers` {w}", f"{best[f'ours, {w} workers']:.3f} s",
                       f"1 worker {best['ours']:.3f} s", f"{x(speedup)} the 1-worker speed"))
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.bench_shards", description=__doc__.splitlines()[0])
    p.add_argument("--images", choices=("synthetic", "aot-size"), default="synthetic")
    p.add_argument("--flights", type=int, default=4, help="synthetic: flights (default 4)")
    p.add_argument("--seconds", type=float, default=15, help="synthetic: seconds per flight at 10 Hz (default 15)")
    p.add_argument("--count", type=int, default=40, help="aot-size: number of frames (default 40)")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--samples-per-shard", type=int, default=1000)
    p.add_argument("--bytes-per-shard", type=int, default=500_000_000)
    p.add_argument("--workers", default="1,2",
                   help="comma-separated shard.workers counts to time ours with (default: %(default)s); use shards "
                        "smaller than the split (--samples-per-shard) so that there is work to spread")
    p.add_argument("--workdir", help="scratch folder (default: a temporary one, removed afterwards)")
    p.add_argument("--json", help="also write the figures to this JSON file")
    add_option(p)
    args = p.parse_args(argv)

    scratch = Path(args.workdir or tempfile.mkdtemp(prefix="bench_shards_"))
    try:
        tree = scratch / "raw"
        if not tree.exists():
            if args.images == "synthetic":
                synthetic_tree(tree, args.flights, args.seconds, seed=11)
            else:
                aot_size_tree(tree, args.count, seed=11)
        records = records_from_tree(tree)
        total = sum(r.image_path.stat().st_size for r in records)
        for r in records:  # warm the page cache so every method reads from memory
            r.image_path.read_bytes()
        opts = ShardOptions(samples_per_shard=args.samples_per_shard, bytes_per_shard=args.bytes_per_shard)
        worker_counts = [int(w) for w in args.workers.split(",") if w.strip()]
        out_root = scratch / "out"
        out_root.mkdir(exist_ok=True)
        methods = {
            "cp": lambda out: run_cp(records, out),
            "sha256 alone": lambda out: run_sha256(records, out),
            "ours": lambda out: run_ours(records, out, opts),
            "wds.ShardWriter": lambda out: run_shardwriter(records, out, opts),
        }
        for w in worker_counts:
            if w != 1:
                methods[f"ours, {w} workers"] = lambda out, w=w: run_ours(records, out, replace(opts, workers=w))
        results = {}
        # Interleave the methods round by round, so slow phases of the shared machine hit all of them alike.
        for _ in range(args.repeats):
            for name, fn in methods.items():
                results.setdefault(name, []).extend(timed(fn, out_root, name, 1))
        best = {k: min(v) for k, v in results.items()}
        report = {
            "images": args.images, "samples": len(records), "image_bytes": total,
            "mean_image_bytes": total // max(1, len(records)), "repeats": args.repeats,
            "best_s": best, "median_s": {k: statistics.median(v) for k, v in results.items()},
            "ours_vs_cp": best["ours"] / best["cp"], "sha256_alone_vs_cp": best["sha256 alone"] / best["cp"], "ours_vs_shardwriter": best["ours"] / best["wds.ShardWriter"],
            "speedup_by_workers": {w: best["ours"] / best[f"ours, {w} workers"] for w in worker_counts if w != 1},
            "workers_vs_cp": {w: best[f"ours, {w} workers"] / best["cp"] for w in worker_counts if w != 1},
        }
        print(f"{len(records)} samples, {total / 1e6:.1f} MB of PNG ({args.images}), best of {args.repeats}:")
        print("| method | best s | median s | MB/s |")
        print("|---|---:|---:|---:|")
        for k in methods:
            print(f"| {k} | {best[k]:.3f} | {report['median_s'][k]:.3f} | {total / 1e6 / best[k]:.0f} |")
        print(f"ours / cp = {report['ours_vs_cp']:.2f} (target <= 1.5); "
              f"ours / ShardWriter = {report['ours_vs_shardwriter']:.2f} (target <= 1.0); "
              f"the sha256 alone / cp = {report['sha256_alone_vs_cp']:.2f} (the floor of any writer that hashes)")
        for w, x in report["speedup_by_workers"].items():
            print(f"{w} workers: {x:.2f}x the 1-worker speed, {report['workers_vs_cp'][w]:.2f}x cp")
        if args.json:
            Path(args.json).parent.mkdir(parents=True, exist_ok=True)
            Path(args.json).write_text(json.dumps(report, indent=2, sort_keys=True) + "\n")
        write(args.record, "bench_shards", rows(report, args), argv, figures=report)
    finally:
        if not args.workdir:
            shutil.rmtree(scratch, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
