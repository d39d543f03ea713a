"""Benchmark: the suspects queue's model-free checks (one label's physics and the track checks) on a large
generated table -- N straight tracks of 100 frames at 2 Hz, every other one a ranged helicopter, two per flight,
one label in 200 missing -- wall time and peak memory of prepare_objects, the checks and the ranking.

    python -m bench.bench_queue_scale                  # 50,000 tracks: 5 M object rows
    python -m bench.bench_queue_scale --tracks 10000   # 1 M

Peak memory is the process's (``ru_maxrss``), the table's own construction included (printed apart).
"""

from __future__ import annotations

import argparse
import resource
import sys
import time

import numpy as np
import polars as pl

from bench.record import Row, add_option, write


def table(n_tracks: int, n: int = 100) -> tuple[pl.DataFrame, pl.DataFrame, pl.DataFrame, pl.DataFrame]:
    rng = np.random.default_rng(0)
    tr, k = np.repeat(np.arange(n_tracks), n), np.tile(np.arange(n), n_tracks)
    fid = np.array([f"{f:032x}" for f in range(n_tracks // 2 + 1)])
    r = rng.uniform(200, 900, n_tracks)[tr] - 2.0 * k
    side = 1821 * 11 / r
    planned = tr % 2 == 0
    objects = pl.DataFrame({
        "part": "part1", "flight_id": fid[tr // 2], "frame": 5 * k, "time_ns": 10**18 + k * 500_000_000,
        "object_id": np.where(planned, "Helicopter1", "Bird2"), "class": np.where(planned, "Helicopter", "Bird"),
        "x": 500 + 2.0 * k + 600 * (tr % 2), "y": np.full(len(k), 500.0), "w": side, "h": side * 0.5,
        "range_m": np.where(planned, r, np.nan), "placeholder_box": False,
    }).with_columns(pl.col("range_m").fill_nan(None)).filter(pl.col("frame") % 1000 != 500)
    kf = np.tile(np.arange(n), n_tracks // 2)
    frames = pl.DataFrame({"part": "part1", "flight_id": fid[np.repeat(np.arange(n_tracks // 2), n)],
                           "frame": 5 * kf, "time_ns": 10**18 + kf * 500_000_000, "width": np.int32(2448)})
    splits = frames.select("part", "flight_id").unique().with_columns(pl.lit("train").alias("split"))
    fixes = pl.DataFrame(schema={"part": pl.String, "flight_id": pl.String, "frame": pl.Int64,
                                 "object_id": pl.String, "rule": pl.String})
    return objects, frames, splits, fixes


def peak_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def main(argv: list[str] | None = None) -> int:
    from pipeline.review.physics import PhysicsOptions, prepare_objects
    from pipeline.review.suspects import physics_suspects, rank_suspects
    from pipeline.review.tracks import TrackOptions

    ap = argparse.ArgumentParser(prog="python -m bench.bench_queue_scale", description=__doc__.split("\n\n")[0])
    ap.add_argument("--tracks", type=int, default=50_000, help="tracks of 100 frames (default: %(default)s)")
    add_option(ap)
    args = ap.parse_args(argv)
    objects, frames, splits, fixes = table(args.tracks)
    built = peak_mib()
    start = time.perf_counter()
    labels = prepare_objects(objects, frames, splits, fixes, 67.8)
    queue = rank_suspects(physics_suspects(labels, PhysicsOptions(), TrackOptions()))
    seconds, peak = time.perf_counter() - start, peak_mib()
    print(f"{objects.height:,} object rows: {seconds:.1f} s, peak {peak:,.0f} MiB (the table alone {built:,.0f} MiB), "
          f"{queue.height} suspects")
    write(args.record, "bench_queue_scale",
          [Row(f"the suspects queue's model-free checks on {objects.height:,} generated object rows",
               f"{seconds:.1f} s, peak {peak:,.0f} MiB ({built:,.0f} MiB the table itself)")], argv,
          figures={"rows": objects.height, "seconds": round(seconds, 2), "peak_mib": round(peak),
                   "table_mib": round(built)})
    return 0


if __name__ == "__main__":
    sys.exit(main())
