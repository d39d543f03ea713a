"""Benchmark: ingest of a part1-sized, labels-only ground truth vs the official flattening, side by side.

    python -m bench.bench_ingest                  # the full size (~434 MiB, as part1's groundtruth.json)
    python -m bench.bench_ingest --size-mib 32    # a quick run

The input is written with ``pipeline.aot.groundtruth.write_groundtruth/entity`` in the real file's shape (bare
``NaN`` for unplanned objects, empty-frame entities, one-decimal boxes, ~1200 frames a flight); the synthetic
source (``pipeline.sources.synthetic``) renders trajectories and is far too slow for 434 MiB of labels.
Each contender runs in its own fresh subprocess, so its peak RSS (``ru_maxrss``) is its own:

- official: ``json.load`` + ``pandas.json_normalize(list(samples.values()), record_path="entities")``
  (what the starter kit / official tools do);
- ingest: :func:`pipeline.curation.ingest.ingest_file` -- index, parse, validate, write the Parquet tables
  (``--workers`` threads parse flights; 2 by default, as the stage).

Throughput is file MiB over wall seconds of the work (imports excluded); CPU seconds are reported too, since a
shared machine inflates wall time, and so is the 1-minute load average before each contender ran.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from bench.record import Row, add_option, write, x  # noqa: E402 (run as a file, the repository goes first)

FRAMES_PER_FLIGHT = 1200
T0 = 1566556046185850341


def _flights(n_flights: int, seed: int):
    from pipeline.aot import image_name
    from pipeline.aot.groundtruth import FlightMeta, entity

    rng = random.Random(seed)
    for k in range(n_flights):
        fid = f"{rng.getrandbits(128):032x}"
        t0 = T0 + k * 10**12

        def entities(fid=fid, t0=t0):
            for f in range(FRAMES_PER_FLIGHT):
                t = t0 + f * 100_000_000 + rng.randrange(1000)
                img = image_name(t, fid)
                n = rng.choice((0, 1, 1, 1, 2, 2, 3))
                if n == 0:
                    yield entity(time_ns=t, frame=f, flight_id=fid, img_name=img)
                for oid in ("Helicopter1", "Bird1", "Airborne2")[:n]:
                    w = rng.choice((6.0, 6.0, 8.0, 24.5))
                    yield entity(time_ns=t, frame=f, flight_id=fid, img_name=img, object_id=oid,
                                 bb=(round(rng.uniform(0, 2400), 1), round(rng.uniform(0, 2000), 1), w, w),
                                 range_m=round(rng.uniform(20, 1500), 3) if oid == "Helicopter1" else None,
                                 is_above_horizon=rng.choice((-1, 0, 1)))

        yield FlightMeta(fid, FRAMES_PER_FLIGHT, 2448, 2048), entities()


def write_input(path: Path, size_mib: float, seed: int) -> None:
    """A ground truth of about ``size_mib``: flights are added until the size is reached (measured on one)."""
    from pipeline.aot.groundtruth import write_groundtruth

    probe = path.with_suffix(".probe")
    with open(probe, "w", encoding="utf-8") as fh:
        write_groundtruth(fh, _flights(1, seed))
    per_flight = probe.stat().st_size
    probe.unlink()
    n = max(1, round(size_mib * 2**20 / per_flight))
    with open(path, "w", encoding="utf-8") as fh:
        write_groundtruth(fh, _flights(n, seed))


def child(kind: str, path: str, out: str, workers: int) -> None:
    """Runs one contender and prints its figures as JSON (called in a fresh subprocess)."""
    if kind == "official":
        import pandas as pd

        wall, cpu = time.perf_counter(), time.process_time()
        with open(path, encoding="utf-8") as fh:
            doc = json.load(fh)
        df = pd.json_normalize(list(doc["samples"].values()), record_path="entities")
        rows = len(df)
    else:
        from pipeline.curation.ingest import ingest_file

        wall, cpu = time.perf_counter(), time.process_time()
        m = ingest_file(path, "part1", out, workers=workers)
        rows = m["records_in"]
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # KiB on Linux
    print(json.dumps({"kind": kind, "seconds": wall, "cpu_seconds": cpu, "rows": rows, "peak_rss_mib": peak}))


def run(kind: str, path: Path, out: Path, workers: int) -> dict:
    load = os.getloadavg()[0]
    proc = subprocess.run([sys.executable, __file__, "--child", kind, str(path), str(out), str(workers)],
                          capture_output=True, text=True, check=True)
    return {**json.loads(proc.stdout.strip().splitlines()[-1]), "load_before": load}


def rows(report: dict) -> list[Row]:
    """The table's row: throughput and memory against the official flattening (targets: >= 5x, <= 0.5x)."""
    met = report["speedup_wall"] >= 5 and report["memory_ratio"] <= 0.5
    return [Row(f"ingest of a {report['input_mib']:,.0f} MiB labels-only ground truth ({report['entities']:,} "
                f"entities; {report['workers']} parsing threads)",
                f"{report['ingest_mib_per_s']:.1f} MiB/s, {report['ingest_seconds']:.1f} s, peak "
                f"{report['ingest_peak_rss_mib']:,.0f} MiB",
                f"official `json.load` + `json_normalize`: {report['official_mib_per_s']:.1f} MiB/s, "
                f"{report['official_seconds']:.1f} s, peak {report['official_peak_rss_mib']:,.0f} MiB",
                f"{x(report['speedup_wall'])} faster ({x(report['speedup_cpu'])} in CPU time), "
                f"{x(report['memory_ratio'])} memory",
                ">= 5x faster at <= 0.5x memory", met)]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.bench_ingest", description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--size-mib", type=float, default=434.0, help="ground-truth size to ingest (default: %(default)s)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workdir", type=Path, help="keep the input and outputs here (default: a temporary folder)")
    ap.add_argument("--workers", type=int, default=2, help="ingest's parsing threads (default: %(default)s)")
    ap.add_argument("--json", type=Path, help="also write the figures to this JSON file")
    add_option(ap)
    ap.add_argument("--child", nargs=4, metavar=("KIND", "PATH", "OUT", "WORKERS"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        kind, path, out, workers = args.child
        child(kind, path, out, int(workers))
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        work = args.workdir or Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        gt = work / "groundtruth.json"
        if not gt.exists() or abs(gt.stat().st_size / 2**20 - args.size_mib) > 0.05 * args.size_mib:
            print(f"writing a {args.size_mib:.0f} MiB ground truth ...", file=sys.stderr)
            write_input(gt, args.size_mib, args.seed)
        size_mib = gt.stat().st_size / 2**20
        results = {k: run(k, gt, work / "out", args.workers) for k in ("official", "ingest")}
    off, ours = results["official"], results["ingest"]
    if off["rows"] != ours["rows"]:
        raise SystemExit(f"row counts differ: official {off['rows']}, ingest {ours['rows']}")
    report = {
        "input_mib": round(size_mib, 1), "entities": ours["rows"],
        **{f"{k}_{m}": round(v[m], 2) for k, v in results.items()
           for m in ("seconds", "cpu_seconds", "peak_rss_mib", "load_before")},
        **{f"{k}_mib_per_s": round(size_mib / v["seconds"], 1) for k, v in results.items()},
        "speedup_wall": round(off["seconds"] / ours["seconds"], 2),
        "speedup_cpu": round(off["cpu_seconds"] / ours["cpu_seconds"], 2),
        "memory_ratio": round(ours["peak_rss_mib"] / off["peak_rss_mib"], 3),
        "cpus": os.cpu_count(), "workers": args.workers,
    }
    print(f"input {report['input_mib']} MiB, {report['entities']} entities")
    print(f"{'':10s}{'MiB/s':>8s}{'wall s':>9s}{'CPU s':>8s}{'peak RSS MiB':>14s}{'load':>7s}")
    for k in ("official", "ingest"):
        print(f"{k:10s}{report[f'{k}_mib_per_s']:8.1f}{report[f'{k}_seconds']:9.2f}{report[f'{k}_cpu_seconds']:8.2f}"
              f"{report[f'{k}_peak_rss_mib']:14.0f}{report[f'{k}_load_before']:7.2f}")
    print(f"speed-up {report['speedup_wall']}x wall ({report['speedup_cpu']}x CPU), memory {report['memory_ratio']:.2f}x "
          f"(target: >= 5x throughput at <= 0.5x memory)")
    if args.json:
        args.json.write_text(json.dumps(report, indent=2) + "\n")
    write(args.record, "bench_ingest", rows(report), argv, figures=report)
    return 0


if __name__ == "__main__":
    sys.exit(main())
