"""Benchmark: the Fitness grid (matching at 10 IoU thresholds + 101 x 10 operating points) and MALE on
20,000 frames with 50,000 detections. Run: python -m bench.bench_fitness [--frames N --detections M].

``--bootstrap R``: instead, the whole evaluation of one variant as evaluate@ runs it (COCO mAP, Fitness grid, the
flight bootstrap with R resamples incl. mAP and the constant predictor, centre matching) on a test split like the
default's: e.g. ``--bootstrap 1000 --frames 375 --detections 5000 --flights 5``."""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from bench.record import Row, add_option, write, x
from pipeline.aot.classes import CLASSES
from pipeline.metrics.evaluate import run_evaluation
from pipeline.metrics.fitness import fitness_grid
from pipeline.metrics.groundtruth import GroundTruth
from pipeline.metrics.male import depth_pairs, male
from pipeline.metrics.matching import IOU_THRESHOLDS, match
from pipeline.predictions import SCHEMA


def synthetic(frames: int, detections: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    n_gt = int(detections * 0.6)
    gt_frame = rng.integers(0, frames, n_gt)
    gt_labels = rng.integers(0, len(CLASSES), n_gt)
    gt_boxes = np.column_stack([rng.uniform(0, 2400, (n_gt, 2)), rng.uniform(4, 80, (n_gt, 2))])
    gt_range = np.where(rng.random(n_gt) < 0.5, rng.uniform(10, 700, n_gt), np.nan)
    # Most detections near a ground truth (jittered, sometimes the wrong class), the rest anywhere.
    src = rng.integers(0, n_gt, detections)
    near = rng.random(detections) < 0.8
    boxes = gt_boxes[src] + rng.normal(0, 0.1, (detections, 4)) * gt_boxes[src][:, [2, 3, 2, 3]]
    boxes[:, 2:] = np.maximum(boxes[:, 2:], 1.0)
    far = np.column_stack([rng.uniform(0, 2400, (detections, 2)), rng.uniform(4, 80, (detections, 2))])
    boxes = np.where(near[:, None], boxes, far)
    frame = np.where(near, gt_frame[src], rng.integers(0, frames, detections))
    labels = np.where(rng.random(detections) < 0.9, gt_labels[src], rng.integers(0, len(CLASSES), detections))
    depth = np.abs(np.nan_to_num(gt_range[src], nan=300.0) + rng.normal(0, 60, detections))
    return gt_frame, gt_labels, gt_boxes, gt_range, frame, labels, boxes, rng.random(detections), depth


GRID_TARGET_S = 2.0          # "a couple of seconds" for the grid on a split far larger than the default's
BOOTSTRAP_TARGET_S = 5.0     # "a few seconds" for one variant's whole evaluation with its bootstrap


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.bench_fitness", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=20_000)
    ap.add_argument("--detections", type=int, default=50_000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--bootstrap", type=int, default=0, help="resamples (0: the plain grid benchmark)")
    ap.add_argument("--flights", type=int, default=5, help="flights of the split (bootstrap case)")
    add_option(ap)
    args = ap.parse_args(argv)
    rows, figures = bench_bootstrap(args) if args.bootstrap else bench_grid(args)
    write(args.record, "bench_fitness", rows, argv, figures=figures)
    return 0


def bench_grid(args) -> tuple[list[Row], dict]:
    gf, gl, gb, gr, df, dl, db, ds, dd = synthetic(args.frames, args.detections)
    c = len(CLASSES)
    times = []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        m = match(gf * c + gl, gb, df * c + dl, db, ds, IOU_THRESHOLDS)
        t1 = time.perf_counter()
        grid = fitness_grid(gl, gr, dl, ds, dd, m, IOU_THRESHOLDS, c)
        k, t = grid.best
        err = male(*depth_pairs(gr, dd, ds, m[:, t], grid.t_c[k]))
        t2 = time.perf_counter()
        times.append((t1 - t0, t2 - t1))
    match_s, grid_s = np.median(np.array(times), axis=0)
    print(f"{args.frames} frames, {len(gl)} ground-truth objects, {args.detections} detections")
    print(f"matching (10 IoU thresholds): {match_s:.3f} s; Fitness grid 101 x 10 + MALE: {grid_s:.3f} s; "
          f"total {match_s + grid_s:.3f} s (median of {args.repeat})")
    print(f"Fitness {grid.fitness:.4f} at t_c {grid.t_c[k]:.2f}, t_IoU {grid.t_iou[t]:.2f}; MALE {err:.1f} m")

    # The whole evaluate path without COCO mAP: predictions table -> arrays -> grid -> summary dict.
    keys = tuple(f"part1_{'0' * 32}_{i:06d}" for i in range(args.frames))
    gt, table = _evaluation_inputs(keys, gf, gl, gb, gr, df, dl, db, ds, dd)
    t0 = time.perf_counter()
    res = run_evaluation(table, gt, with_map=False).summary
    evaluate_s = time.perf_counter() - t0
    print(f"evaluate() without mAP, table to summary: {evaluate_s:.3f} s "
          f"(Fitness {res['fitness']:.4f}, MALE {res['male']:.1f} m)")
    total = float(match_s + grid_s)
    what = (f"Fitness grid (matching at 10 IoU thresholds, 101 x 10 operating points) + MALE, {args.frames:,} frames, "
            f"{args.detections:,} detections, median of {args.repeat}")
    rows = [Row(what, f"{total:.3f} s (matching {match_s:.3f} s)", target=f"<= {GRID_TARGET_S:g} s",
                met=total <= GRID_TARGET_S),
            Row(f"the evaluate path without mAP (predictions table to summary), {args.frames:,} frames",
                f"{evaluate_s:.3f} s", target=f"<= {GRID_TARGET_S:g} s", met=evaluate_s <= GRID_TARGET_S)]
    return rows, {"match_s": float(match_s), "grid_s": float(grid_s), "evaluate_s": evaluate_s,
                  "fitness": float(grid.fitness), "male": float(err)}


def _evaluation_inputs(keys, gf, gl, gb, gr, df, dl, db, ds, dd):
    """The synthetic arrays as the evaluate path takes them: a GroundTruth and a predictions table."""
    import pyarrow as pa

    order = np.argsort(gf, kind="stable")
    n = len(keys)
    gt = GroundTruth("test", keys, np.full(n, 2448), np.full(n, 2048), gf[order], gb[order], gl[order], gr[order])
    table = pa.table({"key": [keys[i] for i in df], "x": db[:, 0], "y": db[:, 1], "w": db[:, 2], "h": db[:, 3],
                      "score": ds, "class": [CLASSES[i] for i in dl], "depth_m": dd,
                      "depth_probs": pa.nulls(len(ds), pa.list_(pa.float64()))}, schema=SCHEMA)
    return gt, table


def bench_bootstrap(args) -> tuple[list[Row], dict]:
    gf, gl, gb, gr, df, dl, db, ds, dd = synthetic(args.frames, args.detections)
    # frames i belong to flight i * flights // frames (AOT's flights are runs of consecutive frames)
    keys = tuple(f"part1_{i * args.flights // args.frames:032d}_{i:06d}" for i in range(args.frames))
    gt, table = _evaluation_inputs(keys, gf, gl, gb, gr, df, dl, db, ds, dd)
    t0 = time.perf_counter()
    point = run_evaluation(table, gt, has_depth=True)
    t1 = time.perf_counter()
    res = run_evaluation(table, gt, has_depth=True, bootstrap=(args.bootstrap, 0), constant_m=300.0)
    t2 = time.perf_counter()
    run_evaluation(table, gt, has_depth=True, matching="centre")
    t3 = time.perf_counter()
    iv = res.summary["bootstrap"]["intervals"]
    print(f"{args.frames} frames in {args.flights} flights, {len(gl)} objects, {args.detections} detections")
    print(f"evaluation without bootstrap {t1 - t0:.2f} s; with {args.bootstrap} flight resamples {t2 - t1:.2f} s "
          f"(bootstrap {t2 - t1 - (t1 - t0):.2f} s); centre matching evaluation {t3 - t2:.2f} s")
    print(f"Fitness {point.summary['fitness']:.4f} [{iv['fitness']['lo']:.4f}, {iv['fitness']['hi']:.4f}], "
          f"mAP {point.summary['map']:.4f} [{iv['map']['lo']:.4f}, {iv['map']['hi']:.4f}]")
    plain, boot = t1 - t0, t2 - t1
    rows = [Row(f"one variant's evaluation with the flight bootstrap ({args.bootstrap} resamples: Fitness, mAP, MALE, "
                f"per bin, the constant predictor), {args.frames:,} frames in {args.flights} flights, "
                f"{args.detections:,} detections",
                f"{boot:.2f} s", f"the evaluation without the bootstrap {plain:.2f} s",
                f"{x(boot / plain)} the plain evaluation",
                f"<= {BOOTSTRAP_TARGET_S:g} s", boot <= BOOTSTRAP_TARGET_S)]
    return rows, {"evaluation_s": plain, "with_bootstrap_s": boot, "centre_matching_s": t3 - t2}


if __name__ == "__main__":
    sys.exit(main())
