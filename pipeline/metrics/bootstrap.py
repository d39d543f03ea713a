"""Confidence intervals by flight: a seeded bootstrap that resamples the test FLIGHTS (frames of one flight are
not independent), for Fitness (its operating point recomputed in every resample), mAP, MALE, per-bin MALE and
per-bin recall, plus the same numbers of the constant-range predictor on the same detections.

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
from typing import Any

import numpy as np

from pipeline.depthbins import LABELS, NUM_BINS, NUM_CLASSES, bin_index
from pipeline.metrics.ap import APInputs, average_precision, mean_ap
from pipeline.metrics.fitness import NO_DEPTH, _counts_above, _mean_f1, harmonic_mean, kept_from

LEVEL = 0.95   # the interval's coverage: the 2.5th and 97.5th percentiles of the resamples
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


def best_points(tallies: FlightTallies, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per resample: (Fitness, k, t) of the arg-max of F1_comb (a 2D-only model: of mF1_OD, Fitness NaN)."""
    fit, ks, ts = [], [], []
    for s in range(0, len(weights), CHUNK):
        w = np.asarray(weights[s:s + CHUNK], np.float64)
        tp = _sum_flights(w, tallies.tp)
        denom = _sum_flights(w, tallies.kept)[:, :, None, :] + (w @ tallies.n_gt)[:, None, None, :]
        score = _mean_f1(tp, np.broadcast_to(denom, tp.shape))                       # mF1_OD (r, K, T)
        if tallies.de_tp is not None:
            score = harmonic_mean(score, _mean_f1(_sum_flights(w, tallies.de_tp), _sum_flights(w, tallies.de_den)))
        flat = score.reshape(len(w), -1)
        best = np.argmax(flat, axis=1)   # the first maximum: lowest t_c, then lowest t_IoU, as FitnessGrid.best
        n_t = score.shape[2]
        fit.append(flat[np.arange(len(w)), best] if tallies.de_tp is not None else np.full(len(w), np.nan))
        ks.append(best // n_t)
        ts.append(best % n_t)
    return np.concatenate(fit), np.concatenate(ks), np.concatenate(ts)


def scores_at(tallies: FlightTallies, weights: np.ndarray, k: np.ndarray, t: np.ndarray) -> dict[str, np.ndarray]:
    """Per resample at its operating point (k, t): MALE, per-bin MALE, per-bin recall."""
    w = np.asarray(weights, np.float64)

    def at(x: np.ndarray) -> np.ndarray:   # (F, K, T, B) -> (R, B): row r at (k[r], t[r])
        return np.einsum("rf,frb->rb", w, x[:, k, t])

    err, n, found = at(tallies.err_sum), at(tallies.err_n), at(tallies.found_bin)
    return {"male": _ratio(err.sum(1), n.sum(1)), "male_per_bin": _ratio(err, n),
            "recall_per_bin": _ratio(found, w @ tallies.gt_bin)}


def resample_scores(tallies: FlightTallies, weights: np.ndarray) -> dict[str, np.ndarray]:
    """Per resample (rows of ``weights``, (R, F)): Fitness, its operating point (k, t), MALE, per-bin MALE and
    recall at that operating point."""
    fitness, k, t = best_points(tallies, weights)
    return {"fitness": fitness, "k": k, "t": t, **scores_at(tallies, weights, k, t)}


def interval(values: np.ndarray) -> dict[str, Any]:
    """{"lo", "hi", "n"}: the percentile interval over the resamples where the value is defined."""
    v = np.asarray(values, np.float64)
    v = v[np.isfinite(v)]
    if not len(v):
        return {"lo": None, "hi": None, "n": 0}
    lo, hi = np.percentile(v, [100 * (1 - LEVEL) / 2, 100 * (1 + LEVEL) / 2])
    return {"lo": round(float(lo), 6), "hi": round(float(hi), 6), "n": int(len(v))}


@dataclass(frozen=True)
class Bootstrap:
    """The resamples of one evaluation: ``values[name]`` has one entry per resample (NaN: undefined there)."""

    seed: int
    flights: list[str]
    weights: np.ndarray                  # (R, F)
    values: dict[str, np.ndarray]        # fitness, map, map50, male, male_constant, fitness_constant (R,);
                                         # male_per_bin, recall_per_bin (R, 8)
    point: dict[str, float | None] = None  # fitness_constant on the whole split (every flight once)

    def intervals(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for name, v in self.values.items():
            if v.ndim == 1:
                out[name] = interval(v)
            else:
                out[name] = {label: interval(v[:, b]) for b, label in enumerate(LABELS)}
        return out

    def to_json(self) -> dict[str, Any]:
        """What the tables stage needs for paired differences: the draws and every resample's values."""
        def col(v: np.ndarray) -> list:
            return [None if not np.isfinite(x) else round(float(x), 6) for x in v]

        return {
            "seed": self.seed, "samples": int(len(self.weights)), "flights": list(self.flights),
            "level": LEVEL, "point": dict(sorted((self.point or {}).items())),
            "values": {name: (col(v) if v.ndim == 1 else {label: col(v[:, b]) for b, label in enumerate(LABELS)})
                       for name, v in sorted(self.values.items())},
        }


def run_bootstrap(*, gt_labels, gt_range, gt_frame, keys, det_labels, det_scores, det_depth, det_frame,
                  det_match, t_c, num_classes: int, samples: int, seed: int, constant_m: float | None = None,
                  ap: APInputs | None = None, ap_thresholds: np.ndarray | None = None) -> Bootstrap:
    """``det_match`` (N, T) on the Fitness grid's t_IoU; ``ap`` (with ``ap_thresholds``) for mAP per resample;
    ``constant_m``: the constant-range predictor scored on the same detections (depth models only)."""
    flights, flight_of_frame = frame_flights(keys)
    drawn = draw(len(flights), samples, seed)
    # A resample is a multiset of flights: with few flights many repeat (5 flights: at most 126 distinct), so
    # each distinct one is scored once and copied back to its resamples.
    weights, inverse = np.unique(drawn, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    gt_flight, det_flight = flight_of_frame[gt_frame], flight_of_frame[det_frame]
    common = dict(gt_labels=gt_labels, gt_range=gt_range, gt_flight=gt_flight, det_labels=det_labels,
                  det_scores=det_scores, det_flight=det_flight, det_match=det_match, t_c=t_c,
                  num_classes=num_classes, n_flights=len(flights))
    scores = resample_scores(tally(det_depth=det_depth, **common), weights)
    point: dict[str, float | None] = {}
    values = {k: scores[k] for k in ("fitness", "male", "male_per_bin", "recall_per_bin")}
    if det_depth is None:
        values = {k: v for k, v in values.items() if k == "recall_per_bin"}
    elif constant_m is not None and np.isfinite(constant_m):
        const_tally = tally(det_depth=np.full(len(det_scores), constant_m), **common)
        values["fitness_constant"] = best_points(const_tally, weights)[0]
        point["fitness_constant"] = round(float(best_points(const_tally, np.ones((1, len(flights))))[0][0]), 6)
        # MALE on the same objects as the model's: at the model's operating point of each resample
        values["male_constant"] = scores_at(const_tally, weights, scores["k"], scores["t"])["male"]
    if ap is not None:
        maps = [mean_ap(average_precision(ap, row[flight_of_frame]), ap_thresholds) for row in weights]
        for key in ("map", "map50"):
            values[key] = np.array([np.nan if m[key] is None else m[key] for m in maps])
    values = {k: v[inverse] for k, v in values.items()}
    return Bootstrap(seed, flights, drawn, values, point)
