"""Benchmark: our s3 download vs the starter kit's approach, against a local moto server, side by side.

The starter kit lists the objects and calls boto3 ``download_file`` per object in a pool (a process pool there;
a thread pool of the same size here, which only helps it: no process start-up). It has no resume, so its re-run
fetches everything again; ours skips what is present. Both fetch the same objects, anonymously, with the same
number of workers. Run from the repository root:

    .venv/bin/python -m bench.bench_download --files 300 --size-kb 256 --workers 8

The server is local Python (moto), so absolute figures say more about the client's overhead per object than
about a real link; the ratio is the point.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from bench.record import Row, add_option, write, x
from pipeline.aot.layout import GROUNDTRUTH_JSON, VALID_ENCOUNTERS_JSON, image_key
from pipeline.sources.s3.source import download
from pipeline.sources.s3.client import make_client
from tests.s3server import MotoServer, make_public_bucket

BUCKET = "aot-bench"


def populate(server: MotoServer, n_files: int, size: int, seed: int) -> int:
    """``n_files`` images of about ``size`` bytes in AOT layout (50 per flight) plus stub ImageSets; total bytes."""
    client = server.admin_client()
    make_public_bucket(client, BUCKET)
    rng = np.random.default_rng(seed)
    total = 0
    for name in (GROUNDTRUTH_JSON, VALID_ENCOUNTERS_JSON):  # the full set does not read them: stubs suffice
        client.put_object(Bucket=BUCKET, Key=f"part1/{name}", Body=b"{}\n")
    with ThreadPoolExecutor(8) as pool:
        jobs = []
        for i in range(n_files):
            flight = f"{i // 50:032x}"
            key = image_key("part1", flight, 1_600_000_000_000_000_000 + i * 100_000_000)
            body = rng.integers(0, 256, int(size * rng.uniform(0.9, 1.1)), dtype=np.uint8).tobytes()
            total += len(body)
            jobs.append(pool.submit(client.put_object, Bucket=BUCKET, Key=key, Body=body))
        for job in jobs:
            job.result()
    return total


def starter_kit_download(endpoint: str, out: Path, workers: int) -> int:
    """List, then ``download_file`` per object in a pool: what the starter kit does (no skip, no checksum)."""
    client = make_client(endpoint_url=endpoint, workers=workers)
    keys = [o["Key"] for page in client.get_paginator("list_objects_v2").paginate(Bucket=BUCKET, Prefix="part1/")
            for o in page.get("Contents", [])]

    def fetch(key: str) -> None:
        path = out / key
        path.parent.mkdir(parents=True, exist_ok=True)
        client.download_file(BUCKET, key, str(path))

    with ThreadPoolExecutor(workers) as pool:
        list(pool.map(fetch, keys))
    return len(keys)


def ours(endpoint: str, out: Path, workers: int) -> int:
    result = download(out, bucket=BUCKET, parts=["part1"], partial=False, endpoint_url=endpoint, workers=workers,
                      progress=False)
    return result.counts["files"]


def timed(fn, *args) -> tuple[int, float]:
    t0 = time.perf_counter()
    n = fn(*args)
    return n, time.perf_counter() - t0


def rows(results: list[dict], args: argparse.Namespace) -> list[Row]:
    """Ours against the starter kit, fresh and re-run (target: at least as fast)."""
    by = {(r["approach"], r["run"]): r for r in results}
    out = []
    for run in ("fresh", "re-run"):
        ours, kit = by[("aotdepth download", run)], by[("starter kit (download_file)", run)]
        what = (f"S3 download, {args.files} x {args.size_kb:,} KiB against a local server, {args.workers} workers, "
                f"{run}" + (" (everything present)" if run == "re-run" else ""))
        out.append(Row(what, f"{ours['files_per_s']:,.0f} files/s, {ours['MB_per_s']:,.1f} MB/s",
                       f"the starter kit's `download_file` pool: {kit['files_per_s']:,.0f} files/s, "
                       f"{kit['MB_per_s']:,.1f} MB/s", x(kit["seconds"] / ours["seconds"]), ">= 1x",
                       kit["seconds"] >= ours["seconds"]))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.bench_download", description=__doc__.splitlines()[0])
    ap.add_argument("--files", type=int, default=300)
    ap.add_argument("--size-kb", type=int, default=256, help="average object size (KiB)")
    ap.add_argument("--workers", type=int, default=8)
    ap.add_argument("--rounds", type=int, default=2, help="fresh runs per approach (alternating); best is shown")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", default=None, help="also write the figures to this JSON file")
    add_option(ap)
    args = ap.parse_args(argv)

    results = []
    with MotoServer() as server, tempfile.TemporaryDirectory() as tmp:
        total = populate(server, args.files, args.size_kb * 1024, args.seed)
        mb = total / 1e6
        make_client(endpoint_url=server.url).list_objects_v2(Bucket=BUCKET, MaxKeys=1)  # warm the server
        best: dict[tuple[str, str], float] = {}
        for r in range(args.rounds):
            for name, fn in (("starter kit (download_file)", starter_kit_download), ("aotdepth download", ours)):
                out = Path(tmp) / f"{r}-{name.split()[0]}"
                _, fresh = timed(fn, server.url, out, args.workers)
                _, again = timed(fn, server.url, out, args.workers)  # everything present
                for run, secs in (("fresh", fresh), ("re-run", again)):
                    best[(name, run)] = min(best.get((name, run), float("inf")), secs)
                shutil.rmtree(out)
        n = args.files + 2
        for (name, run), secs in best.items():
            results.append({"approach": name, "run": run, "files": n, "MB": round(mb, 1), "seconds": round(secs, 3),
                            "files_per_s": round(n / secs, 1), "MB_per_s": round(mb / secs, 1)})
    print(f"{args.files} objects of ~{args.size_kb} KiB, {args.workers} workers, best of {args.rounds}, local moto server\n")
    print("| approach | run | files | MB | s | files/s | MB/s |\n|---|---|---:|---:|---:|---:|---:|")
    for r in results:
        print(f"| {r['approach']} | {r['run']} | {r['files']} | {r['MB']} | {r['seconds']} | {r['files_per_s']} | {r['MB_per_s']} |")
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2) + "\n", encoding="utf-8")
    write(args.record, "bench_download", rows(results, args), argv, figures=results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
