"""Coverage of the flight bootstrap's 95 % intervals against a KNOWN truth.

Run: python -m bench.bench_coverage [--flights 4 12 24] [--datasets 100] [--samples 500] [--seed 0] [--json OUT]

A seeded generator draws evaluation splits from one population: flights with one planned object (a range of
50-1000 m that drifts over the flight, Helicopter or Airplane as in AOT) and a few unplanned ones (AOT's class mix,
no range), each seen over a run of frames. Every flight has its own detection-rate shift and depth-bias shift, so
frames of one flight are correlated (why the bootstrap resamples flights). A detector finds an object with a
probability that falls with range, scores it, gets its class right 9 times in 10 and an IoU drawn per detection
(its matches on the t_IoU grid follow), predicts a depth with the flight's bias plus noise, and adds low-scored
false positives. The population truth of each metric (Fitness at the population's own best operating point, MALE
at that point, mAP) is the point estimate on one very large split (--population flights).

For each n in --flights, --datasets splits are drawn and the real ``run_bootstrap`` runs on each; the table gives
how often the 95 % interval of Fitness, MALE and mAP covers the truth (with its binomial standard error), the mean
(point estimate - truth), and, for two EQUAL variants (same flights and flight effects, independent detection
noise, the same draws), how often the paired difference's interval excludes 0 (``Difference.distinguishable``,
the tables stage's rule): a false positive.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass

import numpy as np

from bench.record import Row, add_option, write
from pipeline.aot.classes import CLASSES, CLASS_INDEX
from pipeline.metrics.ap import ap_inputs, average_precision, mean_ap
from pipeline.metrics.bootstrap import LEVEL, METHOD, METHODS, interval, run_bootstrap
from pipeline.metrics.fitness import TC_GRID, fitness_grid
from pipeline.metrics.hierarchical import combine, paired_difference
from pipeline.metrics.male import depth_pairs, male
from pipeline.metrics.matching import IOU_THRESHOLDS
from pipeline.reporting.comparisons import paired

METRICS = ("fitness", "male", "map")
C = len(CLASSES)
# AOT's labelled entities per class (docs/AOT.md): Helicopter 1.22 M, Airplane 0.79 M, Airborne 0.54 M, Bird 0.31 M,
# Flock 16 k, Drone 4 k; the planned (ranged) object is a Helicopter or an Airplane.
MIX = {"Airborne": 0.54, "Airplane": 0.79, "Bird": 0.31, "Drone": 0.004, "Flock": 0.016, "Helicopter": 1.22}
MIX_P = np.array([MIX[c] for c in CLASSES]) / sum(MIX.values())
PLANNED = (CLASS_INDEX["Helicopter"], CLASS_INDEX["Airplane"])
# Detection logit per class: the small-box classes are found less often.
BASE_LOGIT = {"Airborne": 0.0, "Airplane": 1.5, "Bird": -0.5, "Drone": 0.5, "Flock": -0.5, "Helicopter": 1.5}
BASE = np.array([BASE_LOGIT[c] for c in CLASSES])


@dataclass(frozen=True)
class Split:
    """The ground truth of one split and its flights' effects (shared by every variant evaluated on it)."""

    keys: tuple[str, ...]         # one per frame: part1_<flight>_<frame>
    gt_frame: np.ndarray          # (M,) frame index of every object instance
    gt_labels: np.ndarray         # (M,)
    gt_range: np.ndarray          # (M,) metres, NaN for unplanned objects
    gt_flight: np.ndarray         # (M,) flight index
    det_shift: np.ndarray         # (F,) detection-logit shift per flight
    depth_bias: np.ndarray        # (F,) relative depth bias per flight
    frame_flight: np.ndarray      # (frames,) flight index of every frame


@dataclass(frozen=True)
class Detections:
    labels: np.ndarray
    scores: np.ndarray
    depth: np.ndarray
    frame: np.ndarray
    match: np.ndarray             # (N, T) object index per t_IoU of IOU_THRESHOLDS, -1 unmatched


def draw_split(n_flights: int, rng: np.random.Generator) -> Split:
    keys, frame_flight, gf, gl, gr = [], [], [], [], []
    for f in range(n_flights):
        n_frames = int(rng.integers(15, 41))
        first = len(keys)
        name = f"{f:08x}{int(rng.integers(0, 2**32)):08x}"
        keys += [f"part1_{name}_{i:06d}" for i in range(n_frames)]
        frame_flight += [f] * n_frames
        objects = [(int(rng.choice(PLANNED)), True)]
        objects += [(int(rng.choice(C, p=MIX_P)), False) for _ in range(int(rng.poisson(1.0)))]
        for label, planned in objects:
            length = int(rng.integers(5, n_frames + 1))
            start = int(rng.integers(0, n_frames - length + 1))
            if planned:   # a range that drifts linearly over the object's frames
                r0 = rng.uniform(50, 1000)
                r1 = np.clip(r0 + rng.uniform(-300, 300), 50, 1000)
                gr.append(np.linspace(r0, r1, length))
            else:
                gr.append(np.full(length, np.nan))
            gf.append(first + start + np.arange(length))
            gl.append(np.full(length, label))
    return Split(tuple(keys), np.concatenate(gf), np.concatenate(gl).astype(np.int64), np.concatenate(gr),
                 np.array(frame_flight, np.int64)[np.concatenate(gf)], rng.normal(0.0, 0.7, n_flights),
                 rng.normal(0.0, 0.1, n_flights), np.array(frame_flight, np.int64))


@dataclass(frozen=True)
class SeedEffect:
    """What one training seed changes: a detection-logit and a depth-bias shift for every flight, plus a
    seed x flight interaction (per-flight logit shifts); ``depth_noise`` is the variant's (a better variant:
    smaller)."""

    logit: float = 0.0
    depth_bias: float = 0.0
    interaction: np.ndarray | None = None   # (F,)
    depth_noise: float = 0.15


def draw_seed(n_flights: int, rng: np.random.Generator, sd: float, depth_noise: float = 0.15) -> SeedEffect:
    """A training seed of known spread: logit sd ``sd``, depth-bias sd ``sd / 10``, interaction sd ``sd / 2``."""
    return SeedEffect(float(rng.normal(0, sd)), float(rng.normal(0, sd / 10)), rng.normal(0, sd / 2, n_flights),
                      depth_noise)


def detect(split: Split, rng: np.random.Generator, seed: SeedEffect | None = None) -> Detections:
    """One detector's output on ``split``; two calls with independent ``rng`` are two EQUAL variants (the same
    ``seed`` effect: the same training seed)."""
    seed = SeedEffect() if seed is None else seed
    m = len(split.gt_labels)
    distance = np.where(np.isfinite(split.gt_range), split.gt_range, 500.0) / 1000.0
    inter = 0.0 if seed.interaction is None else seed.interaction[split.gt_flight]
    logit = BASE[split.gt_labels] + split.det_shift[split.gt_flight] - 1.5 * distance + seed.logit + inter
    found = rng.random(m) < 1.0 / (1.0 + np.exp(-logit))
    obj = np.flatnonzero(found)
    right_class = rng.random(len(obj)) < 0.9
    labels = np.where(right_class, split.gt_labels[obj], rng.choice(C, size=len(obj), p=MIX_P))
    right_class = labels == split.gt_labels[obj]
    iou = rng.beta(8.0, 3.0, len(obj))
    match = np.where(right_class[:, None] & (iou[:, None] >= IOU_THRESHOLDS[None, :] - 1e-9), obj[:, None], -1)
    truth = np.where(np.isfinite(split.gt_range[obj]), split.gt_range[obj], rng.uniform(50, 1000, len(obj)))
    rel = 1.0 + split.depth_bias[split.gt_flight[obj]] + seed.depth_bias + rng.normal(0.0, seed.depth_noise,
                                                                                       len(obj))
    depth = np.maximum(truth * rel, 1.0)
    # false positives: a few per frame, low scores, anywhere in the class mix
    n_fp = rng.poisson(0.4, len(split.keys))
    fp_frame = np.repeat(np.arange(len(split.keys)), n_fp)
    n = len(fp_frame)
    return Detections(
        labels=np.concatenate([labels, rng.choice(C, size=n, p=MIX_P)]).astype(np.int64),
        scores=np.concatenate([rng.beta(5.0, 2.0, len(obj)), rng.beta(2.0, 5.0, n)]),
        depth=np.concatenate([depth, rng.uniform(50, 1000, n)]),
        frame=np.concatenate([split.gt_frame[obj], fp_frame]).astype(np.int64),
        match=np.concatenate([match, np.full((n, len(IOU_THRESHOLDS)), -1)]).astype(np.int64))


def _ap_inputs(split: Split, det: Detections):
    return ap_inputs(split.gt_labels, split.gt_frame, det.labels, det.frame, det.scores, det.match, C)


def point_scores(split: Split, det: Detections) -> dict[str, float]:
    """The metrics on the whole split, as evaluate@ computes them: Fitness at its best point, MALE there, mAP."""
    grid = fitness_grid(split.gt_labels, split.gt_range, det.labels, det.scores, det.depth, det.match,
                        IOU_THRESHOLDS, C, TC_GRID)
    k, t = grid.best
    err = male(*depth_pairs(split.gt_range, det.depth, det.scores, det.match[:, t], grid.t_c[k]))
    ap = mean_ap(average_precision(_ap_inputs(split, det), np.ones(len(split.keys))), IOU_THRESHOLDS)["map"]
    return {"fitness": float(grid.fitness), "male": float(err), "map": float(ap)}


def population_truth(flights: int, seed: int) -> dict[str, float]:
    """Each metric's value on one very large split of the same population."""
    rng = np.random.default_rng([seed, 1])
    split = draw_split(flights, rng)
    return point_scores(split, detect(split, rng))


def bootstrap(split: Split, det: Detections, samples: int, seed: int):
    return run_bootstrap(gt_labels=split.gt_labels, gt_range=split.gt_range, gt_frame=split.gt_frame,
                         keys=split.keys, det_labels=det.labels, det_scores=det.scores, det_depth=det.depth,
                         det_frame=det.frame, det_match=det.match, t_c=TC_GRID, num_classes=C, samples=samples,
                         seed=seed, ap=_ap_inputs(split, det), ap_thresholds=IOU_THRESHOLDS)


def _intervals(boot, metric: str) -> dict[str, tuple]:
    """The metric's interval by every method of ``pipeline.metrics.bootstrap`` (centred on the full sample)."""
    out = {}
    for method in METHODS:
        ci = interval(boot.values[metric], boot.point.get(metric), method, flights=len(boot.flights))
        out[method] = (ci["lo"], ci["hi"])
    return out


def one_dataset(n_flights: int, index: int, samples: int, seed: int) -> dict[str, dict]:
    """Per metric: the point, its interval by each method and the paired difference with an equal variant (same
    draws): ``distinguishable`` by ``hierarchical.paired_difference`` (one seed: the basic interval),
    ``distinguishable_percentile`` by the percentile rule of ``comparisons.paired``."""
    rng = np.random.default_rng([seed, 2, n_flights, index])
    split = draw_split(n_flights, rng)
    a, b = detect(split, rng), detect(split, rng)
    point_a, point_b = point_scores(split, a), point_scores(split, b)
    boot_a, boot_b = bootstrap(split, a, samples, index), bootstrap(split, b, samples, index)
    out = {}
    for m in METRICS:
        old = paired(boot_a.values[m], boot_b.values[m], point_a[m], point_b[m])
        new = paired_difference([point_a[m]], boot_a.values[m][None], [point_b[m]], boot_b.values[m][None],
                                flights=n_flights)
        out[m] = {"point": point_a[m], "intervals": _intervals(boot_a, m),
                  "resample_mean": float(np.nanmean(boot_a.values[m])), "distinguishable": new["distinguishable"],
                  "distinguishable_percentile": old.distinguishable}
        out[m]["lo"], out[m]["hi"] = out[m]["intervals"][METHOD]
    return out


def covers(lo: float | None, hi: float | None, truth: float) -> bool:
    return lo is not None and lo <= truth <= hi


def rate(hits: int, n: int) -> dict[str, float | int]:
    """A share with its binomial standard error."""
    p = hits / n if n else float("nan")
    return {"hits": hits, "n": n, "rate": p, "se": float(np.sqrt(p * (1 - p) / n)) if n else float("nan")}


def summarise(records: list[dict[str, dict]], truth: dict[str, float]) -> dict[str, dict]:
    """Per metric: coverage of the truth, false positives of the paired test, mean bias and interval width."""
    out = {}
    for m in METRICS:
        rows = [r[m] for r in records]
        out[m] = {
            "coverage": rate(sum(covers(r["lo"], r["hi"], truth[m]) for r in rows), len(rows)),
            "miss_low": rate(sum(r["lo"] is not None and r["hi"] < truth[m] for r in rows), len(rows)),
            "miss_high": rate(sum(r["lo"] is not None and r["lo"] > truth[m] for r in rows), len(rows)),
            "coverage_by_method": {meth: rate(sum(covers(*r["intervals"][meth], truth[m]) for r in rows), len(rows))
                                   for meth in METHODS} if rows and "intervals" in rows[0] else {},
            "paired_false_positive": rate(sum(bool(r["distinguishable"]) for r in rows), len(rows)),
            "paired_false_positive_percentile": rate(sum(bool(r.get("distinguishable_percentile")) for r in rows),
                                                     len(rows)),
            "bias": float(np.mean([r["point"] - truth[m] for r in rows])),
            "resample_minus_point": float(np.mean([r["resample_mean"] - r["point"] for r in rows])),
            "width": float(np.mean([r["hi"] - r["lo"] for r in rows if r["lo"] is not None])),
        }
    return out


def table(results: dict[int, dict], truth: dict[str, float]) -> str:
    scale = {"fitness": 100.0, "male": 1.0, "map": 100.0}
    unit = {"fitness": "pp", "male": "m", "map": "pp"}
    lines = [f"truth: Fitness {100 * truth['fitness']:.2f} %, MALE {truth['male']:.1f} m, mAP {100 * truth['map']:.2f} %",
             f"{'flights':>7} {'metric':>7} {'coverage':>14} {'miss low':>9} {'high':>6} {'bias':>12} "
             f"{'boot-point':>12} {'width':>10} {'paired FP':>14}  coverage by method; paired FP (percentile)"]
    for n, res in results.items():
        for m in METRICS:
            r, s, u = res[m], scale[m], unit[m]
            cov, fp = r["coverage"], r["paired_false_positive"]
            lines.append(f"{n:>7} {m:>7} {100 * cov['rate']:6.1f} ± {100 * cov['se']:4.1f} % "
                         f"{100 * r['miss_low']['rate']:8.1f}% {100 * r['miss_high']['rate']:5.1f}% "
                         f"{s * r['bias']:+9.2f} {u:<2} {s * r['resample_minus_point']:+9.2f} {u:<2} "
                         f"{s * r['width']:7.2f} {u:<2} {100 * fp['rate']:6.1f} ± {100 * fp['se']:4.1f} %  "
                         + " ".join(f"{meth} {100 * c['rate']:.1f}" for meth, c in r["coverage_by_method"].items())
                         + f"; {100 * r['paired_false_positive_percentile']['rate']:.1f}")
    return "\n".join(lines)


def seed_truth(flights: int, seeds: int, sd: float, seed: int, depth_noise: float = 0.15) -> dict[str, float]:
    """The seed-level truth: each metric on one very large split, averaged over ``seeds`` training seeds."""
    rng = np.random.default_rng([seed, 3])
    split = draw_split(flights, rng)
    rows = [point_scores(split, detect(split, rng, draw_seed(flights, rng, sd, depth_noise))) for _ in range(seeds)]
    return {m: float(np.mean([r[m] for r in rows])) for m in METRICS}


def one_seed_dataset(n_flights: int, index: int, samples: int, seed: int, *, seeds: int, sd: float,
                     better_noise: float) -> dict[str, dict]:
    """k seeds x one split: per metric, ``combine`` of variant a, and ``paired_difference`` of a with an equal
    variant b (its own seed effects) and of a better variant c (depth noise ``better_noise``) with a."""
    rng = np.random.default_rng([seed, 4, n_flights, index])
    split = draw_split(n_flights, rng)
    runs = {name: [] for name in "abc"}
    for _ in range(seeds):
        for name in "abc":
            effect = draw_seed(n_flights, rng, sd, better_noise if name == "c" else 0.15)
            det = detect(split, rng, effect)
            runs[name].append((point_scores(split, det), bootstrap(split, det, samples, index)))

    def pts(name, m):
        return [p[m] for p, _ in runs[name]]

    def drs(name, m):
        return np.stack([b.values[m] for _, b in runs[name]])

    out = {}
    for m in METRICS:
        c = combine(pts("a", m), drs("a", m), flights=n_flights)
        eq = paired_difference(pts("a", m), drs("a", m), pts("b", m), drs("b", m), flights=n_flights)
        better = paired_difference(pts("c", m), drs("c", m), pts("a", m), drs("a", m), flights=n_flights)
        out[m] = {"point": c["mean"], "lo": c["low"], "hi": c["high"], "equal_distinguishable": eq["distinguishable"],
                  "better_distinguishable": better["distinguishable"], "better_difference": better["mean"]}
    return out


def summarise_seeds(records: list[dict], truth: dict[str, float], truth_better: dict[str, float]) -> dict:
    """Per metric: coverage of the seed-level truth, equal variants' false positives, the better one's power."""
    out = {}
    for m in METRICS:
        rows = [r[m] for r in records]
        n = len(rows)
        out[m] = {"coverage": rate(sum(covers(r["lo"], r["hi"], truth[m]) for r in rows), n),
                  "paired_false_positive": rate(sum(bool(r["equal_distinguishable"]) for r in rows), n),
                  "power": rate(sum(bool(r["better_distinguishable"]) for r in rows), n),
                  "true_difference": truth_better[m] - truth[m],
                  "width": float(np.mean([r["hi"] - r["lo"] for r in rows if r["lo"] is not None]))}
    return out


def seed_table(res: dict, args) -> str:
    scale = {"fitness": 100.0, "male": 1.0, "map": 100.0}
    lines = [f"seed level: {args.seeds} seeds (logit sd {args.seed_sd}) x {args.seed_flights} flights, "
             f"{args.seed_datasets} splits; better variant: depth noise {args.better_noise} (0.15)",
             f"{'metric':>7} {'coverage':>14} {'equal FP':>14} {'power':>14} {'true diff':>10} {'width':>8}"]
    for m, r in res.items():
        cov, fp, pw = r["coverage"], r["paired_false_positive"], r["power"]
        lines.append(f"{m:>7} {100 * cov['rate']:6.1f} ± {100 * cov['se']:4.1f} % {100 * fp['rate']:6.1f} ± "
                     f"{100 * fp['se']:4.1f} % {100 * pw['rate']:6.1f} ± {100 * pw['se']:4.1f} % "
                     f"{scale[m] * r['true_difference']:+10.2f} {scale[m] * r['width']:8.2f}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    from tqdm import tqdm

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--flights", type=int, nargs="+", default=[4, 12, 24], help="flights per split")
    ap.add_argument("--datasets", type=int, default=100, help="splits drawn per flight count")
    ap.add_argument("--samples", type=int, default=500, help="bootstrap resamples per split")
    ap.add_argument("--population", type=int, default=2000, help="flights of the split that gives the truth")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", help="write the figures here")
    ap.add_argument("--seeds", type=int, default=3, help="seed level: training seeds per variant (0: skip it)")
    ap.add_argument("--seed-sd", type=float, default=0.3, help="seed level: sd of a seed's detection-logit shift")
    ap.add_argument("--seed-flights", type=int, default=12, help="seed level: flights per split")
    ap.add_argument("--seed-datasets", type=int, default=None, help="seed level: splits (default --datasets)")
    ap.add_argument("--truth-seeds", type=int, default=40, help="seed level: seeds averaged for the truth")
    ap.add_argument("--better-noise", type=float, default=0.11,
                    help="seed level: the better variant's relative depth noise (the others': 0.15)")
    add_option(ap)
    args = ap.parse_args(argv)
    args.seed_datasets = args.datasets if args.seed_datasets is None else args.seed_datasets
    t0 = time.perf_counter()
    truth = population_truth(args.population, args.seed)
    results = {}
    for n in args.flights:
        records = [one_dataset(n, i, args.samples, args.seed)
                   for i in tqdm(range(args.datasets), desc=f"{n} flights", leave=False)]
        results[n] = summarise(records, truth)
    print(f"{args.datasets} splits per flight count, {args.samples} resamples, {LEVEL:.0%} intervals, seed "
          f"{args.seed}, truth from {args.population} flights ({time.perf_counter() - t0:.0f} s)")
    print("miss low / high: the interval lies wholly below / above the truth; bias: mean (point - truth); "
          "boot-point: mean (resample mean - point); paired FP: equal variants called distinguishable")
    print(table(results, truth))
    seeds = None
    if args.seeds > 0:
        t1 = time.perf_counter()
        s_truth = seed_truth(args.population, args.truth_seeds, args.seed_sd, args.seed)
        s_better = seed_truth(args.population, args.truth_seeds, args.seed_sd, args.seed, args.better_noise)
        records = [one_seed_dataset(args.seed_flights, i, args.samples, args.seed, seeds=args.seeds,
                                    sd=args.seed_sd, better_noise=args.better_noise)
                   for i in tqdm(range(args.seed_datasets), desc="seed level", leave=False)]
        seeds = {"truth": s_truth, "truth_better": s_better, "results": summarise_seeds(records, s_truth, s_better)}
        print(f"({time.perf_counter() - t1:.0f} s) coverage: combine()'s interval covers the mean over "
              f"{args.truth_seeds} seeds on {args.population} flights; equal FP / power: paired_difference() "
              "distinguishable for an equal / the better variant")
        print(seed_table(seeds["results"], args))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"args": {k: v for k, v in vars(args).items() if k != "record"}, "level": LEVEL, "method": METHOD,
                       "truth": truth, "results": {str(n): r for n, r in results.items()}, "seed_level": seeds}, fh,
                      indent=1, sort_keys=True)
    write(args.record, "bench_coverage", rows(results, seeds, args), argv,
          figures={"truth": truth, "results": {str(n): r for n, r in results.items()}, "seed_level": seeds})


NAMES = {"fitness": "Fitness", "male": "MALE", "map": "mAP"}


def _within(r: dict, p: float, side: str) -> bool:
    """A measured rate consistent with ``p`` at two binomial standard errors (``side``: both, or "at most")."""
    se = float(np.sqrt(p * (1 - p) / r["n"]))
    return abs(r["rate"] - p) <= 2 * se if side == "both" else r["rate"] <= p + 2 * se


def _rates(res: dict, key: str, p: float, side: str) -> tuple[str, bool]:
    parts, ok = [], True
    for m in METRICS:
        r = res[m][key]
        good = _within(r, p, side)
        ok &= good
        parts.append(f"{NAMES[m]} {100 * r['rate']:.1f} ± {100 * r['se']:.1f} %" + ("" if good else " (off)"))
    return ", ".join(parts), ok


def _verdicts(what: str, res: dict) -> list[Row]:
    """Coverage (target 95 % within two binomial standard errors) and the paired test's false positives for equal
    variants (at most 5 % + two standard errors)."""
    level = f"{LEVEL:.0%}"
    coverage, cov_ok = _rates(res, "coverage", LEVEL, "both")
    false_pos, fp_ok = _rates(res, "paired_false_positive", 0.05, "at most")
    return [Row(f"{what}: coverage", coverage, target=f"{level} within 2 standard errors", met=cov_ok),
            Row(f"{what}: two equal variants called distinguishable", false_pos,
                target="<= 5 % (+ 2 standard errors)", met=fp_ok)]


def rows(results: dict[int, dict], seeds: dict | None, args) -> list[Row]:
    """Per flight count, then at the seed level (with the power for a better variant): coverage and false
    positives."""
    out = []
    for n, res in results.items():
        out += _verdicts(f"the flight bootstrap's {LEVEL:.0%} intervals against a known truth, {n} flights, "
                         f"{args.datasets} splits, {args.samples} resamples", res)
    if seeds:
        res = seeds["results"]
        what = (f"seed level: {args.seeds} seeds x {args.seed_flights} flights (`hierarchical.combine`, "
                f"`paired_difference`), {args.seed_datasets} splits")
        out += _verdicts(what, res)
        power = ", ".join(f"{NAMES[m]} {100 * res[m]['power']['rate']:.1f} %" for m in METRICS)
        out.append(Row(f"{what}: power for a better variant (depth noise {args.better_noise} against 0.15)", power))
    return out


if __name__ == "__main__":
    main()
