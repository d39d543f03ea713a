"""Confidence intervals by flight: a seeded bootstrap that resamples the test FLIGHTS (frames of one flight are
not independent), for Fitness, mAP, MALE, per-bin MALE and per-bin recall, plus the same numbers of the
constant-range predictor on the same detections.

The operating point (t_c, t_IoU) is FIXED: chosen once, on the full sample (the point estimate's arg-max of
F1_comb; a 2D-only model: of mF1_OD), and every resample is scored there. Re-optimising it inside each resample
adds the optimiser's upward bias to every resample (~+4 pp of Fitness at 12 flights) and measures the spread of
a different statistic than the one reported. The interval is the basic ("reverse percentile") bootstrap
[2 p - q_hi, 2 p - q_lo] around the full-sample point p (q: the resamples' quantiles): it removes the small-split
bias the percentile interval inherits (Fitness biased down, mAP up, as cells thin out); bench/bench_coverage.py
measured both (docs/BENCHMARKS.md).

Speed: the per-frame matching is done once, and a resample drawn several times is scored once. Every count that
Fitness, MALE and recall need is a sum over flights, so each is tallied once per flight (``FlightTallies``); a
resample is a vector of flight multiplicities and its counts are one product with it. Only mAP needs a sort,
which is done once too (``pipeline.metrics.ap``).

The draws depend only on (seed, samples, the sorted flight ids), so every variant evaluated on the same split gets
the same resamples and two variants can be compared resample by resample (paired differences).
A flight is its flight id: AOT's part3 re-records flights of part1/2 under the same id, so they are one flight.
"""

from __future__ import annotations

from dataclasses import dataclass
from statistics import NormalDist
from typing import Any

import numpy as np

from pipeline.depthbins import LABELS, NUM_BINS, NUM_CLASSES, bin_index
from pipeline.metrics.ap import APInputs, average_precision, mean_ap
from pipeline.metrics.hierarchical import t_quantile
from pipeline.metrics.fitness import NO_DEPTH, _counts_above, _mean_f1, harmonic_mean, kept_from

LEVEL = 0.95   # the interval's coverage
METHOD = "t"   # the interval of ``interval`` given a point and the flights (see ``interval``)
METHODS = ("t", "basic", "bc", "percentile")
CHUNK = 64     # resamples evaluated together (bounds memory: CHUNK x K x T x C floats)


def flight_of_key(key: str) -> str:
    """The flight id of a sample key ``<part>_<flight_id>_<frame>``."""
    return key.rsplit("_", 1)[0].split("_", 1)[1]


def frame_flights(keys: tuple[str, ...]) -> tuple[list[str], np.ndarray]:
    """(sorted flight ids, flight index of every frame)."""
    ids = [flight_of_key(k) for k in keys]
    flights = sorted(set(ids))
    index = {f: i for i, f in enumerate(flights)}
    return flights, np.array([index[f] for f in ids], np.int64)


def draw(n_flights: int, samples: int, seed: int) -> np.ndarray:
    """(samples, n_flights) multiplicities: each resample draws n_flights flights with replacement."""
    rng = np.random.default_rng(seed)
    picks = rng.integers(0, n_flights, size=(samples, n_flights)) if n_flights else np.zeros((samples, 0), int)
    rows = np.arange(samples)[:, None] * max(n_flights, 1) + picks
    return np.bincount(rows.ravel(), minlength=samples * max(n_flights, 1)).reshape(samples, -1)[:, :n_flights]


def _per_flight(level, cell, flight, n_cells, n_flights, n_levels, weights=None) -> np.ndarray:
    """(F, K, n_cells) counts of items with level > k, per flight."""
    c = _counts_above(level, flight * n_cells + cell, n_flights * n_cells, n_levels, weights)
    return c.reshape(n_levels, n_flights, n_cells).transpose(1, 0, 2)


@dataclass(frozen=True)
class FlightTallies:
    """Per flight f, threshold index k (t_c) and t (t_IoU): every additive count of the metrics."""

    n_gt: np.ndarray         # (F, C) ground-truth objects per class
    kept: np.ndarray         # (F, K, C) kept detections per class
    tp: np.ndarray           # (F, K, T, C) kept matched detections per class
    de_tp: np.ndarray | None  # (F, K, T, 7) kept matches in the true in-range bin (None: no depth model)
    de_den: np.ndarray | None  # (F, K, T, 7) truths + predictions per in-range bin among kept matches
    err_sum: np.ndarray      # (F, K, T, 8) sum of |depth error| of kept matches with range, by true bin
    err_n: np.ndarray        # (F, K, T, 8) their number
    gt_bin: np.ndarray       # (F, 8) ground-truth objects with a range, by bin
    found_bin: np.ndarray    # (F, K, T, 8) of those, matched by a kept detection


def tally(gt_labels, gt_range, gt_flight, det_labels, det_scores, det_depth, det_flight, det_match, t_c,
          num_classes: int, n_flights: int) -> FlightTallies:
    """``det_depth`` None: a 2D-only model (no depth F1, no depth error)."""
    level = kept_from(det_scores, t_c)
    n_levels, n_thr = len(t_c), det_match.shape[1]
    F = n_flights
    n_gt = np.bincount(gt_flight * num_classes + gt_labels, minlength=F * num_classes).reshape(F, num_classes)
    kept = _per_flight(level, det_labels, det_flight, num_classes, F, n_levels)
    tp = np.zeros((F, n_levels, n_thr, num_classes))
    de_tp = np.zeros((F, n_levels, n_thr, NUM_BINS))
    de_den = np.zeros_like(de_tp)
    err_sum = np.zeros((F, n_levels, n_thr, NUM_CLASSES))
    err_n = np.zeros_like(err_sum)
    found = np.zeros_like(err_sum)
    gt_b = bin_index(gt_range)
    has_range = gt_b >= 0
    gt_bin = np.bincount(gt_flight[has_range] * NUM_CLASSES + gt_b[has_range],
                         minlength=F * NUM_CLASSES).reshape(F, NUM_CLASSES).astype(np.float64)
    pred_bin = None if det_depth is None else bin_index(det_depth)
    for t in range(n_thr):
        m = det_match[:, t]
        sel = m >= 0
        tp[:, :, t] = _per_flight(level[sel], det_labels[sel], det_flight[sel], num_classes, F, n_levels)
        tb = gt_b[m[sel]]
        known = tb >= 0
        lv, fl, tb = level[sel][known], det_flight[sel][known], tb[known]
        found[:, :, t] = _per_flight(lv, tb, fl, NUM_CLASSES, F, n_levels)
        if pred_bin is None:
            continue
        # mF1_DE as fitness.depth_f1 reads the confusion: per in-range bin, 2 x diagonal / (row + column sum),
        # where a missing depth or one >= 700 m is a miss of the true bin and no prediction of a bin of its own
        pb = np.where(pred_bin < 0, NO_DEPTH, pred_bin)[sel][known]
        hit = (pb == tb) & (tb < NUM_BINS)
        de_tp[:, :, t] = _per_flight(lv[hit], tb[hit], fl[hit], NUM_BINS, F, n_levels)
        rows = tb < NUM_BINS
        cols = pb < NUM_BINS
        de_den[:, :, t] = (_per_flight(lv[rows], tb[rows], fl[rows], NUM_BINS, F, n_levels)
                           + _per_flight(lv[cols], pb[cols], fl[cols], NUM_BINS, F, n_levels))
        depth = np.asarray(det_depth, np.float64)[sel][known]
        truth = np.asarray(gt_range, np.float64)[m[sel]][known]
        ok = np.isfinite(depth)
        err = np.abs(depth - truth)
        err_sum[:, :, t] = _per_flight(lv[ok], tb[ok], fl[ok], NUM_CLASSES, F, n_levels, err[ok])
        err_n[:, :, t] = _per_flight(lv[ok], tb[ok], fl[ok], NUM_CLASSES, F, n_levels)
    depth_model = det_depth is not None
    return FlightTallies(n_gt.astype(np.float64), kept, tp, de_tp if depth_model else None,
                         de_den if depth_model else None, err_sum, err_n, gt_bin, found)


def _ratio(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.divide(a, b, out=np.full(np.broadcast(a, b).shape, np.nan), where=b > 0)


def _sum_flights(w: np.ndarray, x: np.ndarray) -> np.ndarray:
    """(r, ...) = sum over flights of w[r, f] * x[f, ...], as one matrix product."""
    return (w @ x.reshape(len(x), -1)).reshape((len(w),) + x.shape[1:])


def _scores(tallies: FlightTallies, w: np.ndarray, k=slice(None), t=slice(None)) -> np.ndarray:
    """F1_comb (a 2D-only model: mF1_OD) per resample, (r, K', T') on the t_c and t_IoU slices k and t."""
    tp = _sum_flights(w, tallies.tp[:, k, t])                                       # (r, K', T', C)
    denom = _sum_flights(w, tallies.kept[:, k])[:, :, None, :] + (w @ tallies.n_gt)[:, None, None, :]
    score = _mean_f1(tp, np.broadcast_to(denom, tp.shape))                     # mF1_OD
    if tallies.de_tp is not None:
        score = harmonic_mean(score, _mean_f1(_sum_flights(w, tallies.de_tp[:, k, t]),
                                              _sum_flights(w, tallies.de_den[:, k, t])))
    return score


def best_points(tallies: FlightTallies, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per row of ``weights``: (Fitness, k, t) of the arg-max of F1_comb (a 2D-only model: of mF1_OD, Fitness
    NaN). The full sample (one row of ones) gives the operating point every resample is scored at."""
    fit, ks, ts = [], [], []
    for s in range(0, len(weights), CHUNK):
        w = np.asarray(weights[s:s + CHUNK], np.float64)
        score = _scores(tallies, w)                                                   # (r, K, T)
        flat = score.reshape(len(w), -1)
        best = np.argmax(flat, axis=1)   # the first maximum: lowest t_c, then lowest t_IoU, as FitnessGrid.best
        n_t = score.shape[2]
        fit.append(flat[np.arange(len(w)), best] if tallies.de_tp is not None else np.full(len(w), np.nan))
        ks.append(best // n_t)
        ts.append(best % n_t)
    return np.concatenate(fit), np.concatenate(ks), np.concatenate(ts)


def operating_point(tallies: FlightTallies) -> tuple[int, int]:
    """(k, t): the full sample's arg-max, where every resample is scored (see the module docstring)."""
    _, k, t = best_points(tallies, np.ones((1, len(tallies.n_gt))))
    return int(k[0]), int(t[0])


def fitness_at(tallies: FlightTallies, weights: np.ndarray, k: int, t: int) -> np.ndarray:
    """Per resample: F1_comb at the fixed operating point (k, t); NaN for a 2D-only model."""
    if tallies.de_tp is None:
        return np.full(len(weights), np.nan)
    w = np.asarray(weights, np.float64)
    return _scores(tallies, w, slice(k, k + 1), slice(t, t + 1))[:, 0, 0]


def scores_at(tallies: FlightTallies, weights: np.ndarray, k: np.ndarray, t: np.ndarray) -> dict[str, np.ndarray]:
    """Per resample at its operating point (k, t): MALE, per-bin MALE, per-bin recall."""
    w = np.asarray(weights, np.float64)
    k, t = np.broadcast_to(k, len(w)), np.broadcast_to(t, len(w))

    def at(x: np.ndarray) -> np.ndarray:   # (F, K, T, B) -> (R, B): row r at (k[r], t[r])
        return np.einsum("rf,frb->rb", w, x[:, k, t])

    err, n, found = at(tallies.err_sum), at(tallies.err_n), at(tallies.found_bin)
    return {"male": _ratio(err.sum(1), n.sum(1)), "male_per_bin": _ratio(err, n),
            "recall_per_bin": _ratio(found, w @ tallies.gt_bin)}


def resample_scores(tallies: FlightTallies, weights: np.ndarray, k: int | None = None,
                    t: int | None = None) -> dict[str, np.ndarray]:
    """Per resample (rows of ``weights``, (R, F)): Fitness, MALE, per-bin MALE and recall at the fixed operating
    point (k, t) (None: the full sample's, ``operating_point``)."""
    if k is None or t is None:
        k, t = operating_point(tallies)
    return {"fitness": fitness_at(tallies, weights, k, t), **scores_at(tallies, weights, k, t)}


def _quantiles(v: np.ndarray, probs: tuple[float, float]) -> tuple[float, float]:
    lo, hi = np.percentile(v, [100 * probs[0], 100 * probs[1]])
    return float(lo), float(hi)


def interval(values: np.ndarray, point: float | None = None, method: str | None = None,
             level: float = LEVEL, flights: int | None = None) -> dict[str, Any]:
    """{"lo", "hi", "n"} over the resamples where the value is defined. Without ``point``: the percentile
    interval; with it, ``method`` (default ``METHOD``): "t" (needs ``flights`` = n >= 2; else "basic"): the
    bias-corrected point 2p - mean(resamples) +- t_{n-1} x sd(resamples) x sqrt(n / (n-1)) -- the flight
    bootstrap's sd is that of n draws from the n flights seen, short by sqrt((n-1)/n), and n - 1 df widen it for
    few flights; "basic" [2p - q_hi, 2p - q_lo]; "bc" (the percentile interval at the levels shifted by
    z0 = Phi^-1(share of resamples below p)); "percentile"."""
    v = np.asarray(values, np.float64)
    v = v[np.isfinite(v)]
    method = METHOD if method is None else method
    if method not in METHODS:
        raise ValueError(f"unknown interval method {method!r} (known: {', '.join(METHODS)})")
    tail = (1 - level) / 2
    if not len(v):
        return {"lo": None, "hi": None, "n": 0}
    if method == "t" and (flights is None or flights < 2):
        method = "basic"
    if point is None or not np.isfinite(point) or method == "percentile":
        lo, hi = _quantiles(v, (tail, 1 - tail))
    elif method == "t":
        sd = float(v.std(ddof=1)) if len(v) > 1 else 0.0
        half = t_quantile(1 - tail, flights - 1) * sd * float(np.sqrt(flights / (flights - 1)))
        centre = 2 * point - float(v.mean())
        lo, hi = centre - half, centre + half
    elif method == "basic":
        q_lo, q_hi = _quantiles(v, (tail, 1 - tail))
        lo, hi = 2 * point - q_hi, 2 * point - q_lo
    else:
        share = (np.sum(v < point) + 0.5 * np.sum(v == point)) / len(v)
        share = min(max(share, 0.5 / len(v)), 1 - 0.5 / len(v))
        nd = NormalDist()
        z0, z = nd.inv_cdf(share), nd.inv_cdf(1 - tail)
        lo, hi = _quantiles(v, (nd.cdf(2 * z0 - z), nd.cdf(2 * z0 + z)))
    return {"lo": round(lo, 6), "hi": round(hi, 6), "n": int(len(v))}


@dataclass(frozen=True)
class Bootstrap:
    """The resamples of one evaluation: ``values[name]`` has one entry per resample (NaN: undefined there);
    ``point[name]`` the full sample's value (per-bin metrics: one per bin), the centre of the basic interval."""

    seed: int
    flights: list[str]
    weights: np.ndarray                  # (R, F)
    values: dict[str, np.ndarray]        # fitness, map, map50, male, male_constant, fitness_constant (R,);
                                         # male_per_bin, recall_per_bin (R, 8)
    point: dict[str, Any] = None         # the same names on the whole split (every flight once); None: undefined
    operating_point: tuple[int, int] | None = None   # (t_c index, t_IoU index) every resample is scored at
    t_c: float | None = None             # the t_c of that index

    def intervals(self) -> dict[str, Any]:
        point = self.point or {}
        out: dict[str, Any] = {}
        for name, v in self.values.items():
            p = point.get(name)
            if v.ndim == 1:
                out[name] = interval(v, _finite(p), flights=len(self.flights))
            else:
                out[name] = {label: interval(v[:, b], _finite((p or {}).get(label)), flights=len(self.flights))
                             for b, label in enumerate(LABELS)}
        return out

    def to_json(self) -> dict[str, Any]:
        """What the tables stage needs for paired differences: the draws, every resample's values, the points."""
        def col(v: np.ndarray) -> list:
            return [None if not np.isfinite(x) else round(float(x), 6) for x in v]

        k, t = self.operating_point if self.operating_point is not None else (None, None)
        return {
            "seed": self.seed, "samples": int(len(self.weights)), "flights": list(self.flights),
            "level": LEVEL, "interval": METHOD,
            "operating_point": {"k": k, "t": t, "t_c": None if self.t_c is None else round(float(self.t_c), 9)},
            "point": dict(sorted((self.point or {}).items())),
            "values": {name: (col(v) if v.ndim == 1 else {label: col(v[:, b]) for b, label in enumerate(LABELS)})
                       for name, v in sorted(self.values.items())},
        }


def _finite(x: float | None) -> float | None:
    return None if x is None or not np.isfinite(x) else x


def _point_json(v: np.ndarray) -> Any:
    """The full-sample row of a metric, JSON-ready: a rounded float (None when undefined), per bin a dict."""
    if v.ndim == 1:
        return None if not np.isfinite(v[0]) else round(float(v[0]), 6)
    return {label: (None if not np.isfinite(x) else round(float(x), 6)) for label, x in zip(LABELS, v[0])}


def run_bootstrap(*, gt_labels, gt_range, gt_frame, keys, det_labels, det_scores, det_depth, det_frame,
                  det_match, t_c, num_classes: int, samples: int, seed: int, constant_m: float | None = None,
                  ap: APInputs | None = None, ap_thresholds: np.ndarray | None = None) -> Bootstrap:
    """``det_match`` (N, T) on the Fitness grid's t_IoU; ``ap`` (with ``ap_thresholds``) for mAP per resample;
    ``constant_m``: the constant-range predictor scored on the same detections (depth models only), at ITS OWN
    full-sample operating point for Fitness and at the model's for MALE (the same objects)."""
    flights, flight_of_frame = frame_flights(keys)
    drawn = draw(len(flights), samples, seed)
    # A resample is a multiset of flights: with few flights many repeat (5 flights: at most 126 distinct), so
    # each distinct one is scored once and copied back to its resamples. Row 0 is the full sample (the point).
    full = np.ones((1, len(flights)), drawn.dtype)
    weights, inverse = np.unique(drawn, axis=0, return_inverse=True)
    weights = np.concatenate([full, weights])
    inverse = inverse.reshape(-1) + 1
    gt_flight, det_flight = flight_of_frame[gt_frame], flight_of_frame[det_frame]
    common = dict(gt_labels=gt_labels, gt_range=gt_range, gt_flight=gt_flight, det_labels=det_labels,
                  det_scores=det_scores, det_flight=det_flight, det_match=det_match, t_c=t_c,
                  num_classes=num_classes, n_flights=len(flights))
    tallies = tally(det_depth=det_depth, **common)
    k, t = operating_point(tallies)
    values = resample_scores(tallies, weights, k, t)
    if det_depth is None:
        values = {key: v for key, v in values.items() if key == "recall_per_bin"}
    elif constant_m is not None and np.isfinite(constant_m):
        const_tally = tally(det_depth=np.full(len(det_scores), constant_m), **common)
        values["fitness_constant"] = fitness_at(const_tally, weights, *operating_point(const_tally))
        # MALE on the same objects as the model's: at the model's operating point
        values["male_constant"] = scores_at(const_tally, weights, k, t)["male"]
    if ap is not None:
        maps = [mean_ap(average_precision(ap, row[flight_of_frame]), ap_thresholds) for row in weights]
        for key in ("map", "map50"):
            values[key] = np.array([np.nan if m[key] is None else m[key] for m in maps])
    point = {key: _point_json(v) for key, v in values.items()}
    values = {key: v[inverse] for key, v in values.items()}
    return Bootstrap(seed, flights, drawn, values, point, (k, t), float(np.asarray(t_c)[k]))
