"""Intervals over BOTH sources of variance of a benchmark figure: the training seed and the test flights.

A variant trained with k seeds and evaluated on one test split gives k point estimates and, per seed, B flight
bootstrap values (``results/bootstrap/<V>/seed<S>.json``); draw b is the same flight resample for every seed and
variant (paired). The figure reported is the mean over seeds. Its variance has two parts:

- the seeds: s^2_seeds / k, the sample variance of the k points over k;
- the flights: the bootstrap variance of the seed-AVERAGED metric (draw b averaged over the seeds first, so the
  flight effect every seed shares is counted once, not k times).

The interval is centre +- t * sqrt(s^2/k + v_flights), with the Welch-Satterthwaite degrees of freedom of the two
parts (k - 1 for the seeds; ``flights - 1`` for the flights when the number of flights is given, else infinite).
Why not a hierarchical bootstrap: with k = 3 seeds resampling the seeds sees at most 10 distinct seed sets and
its spread is ~(k-1)/k of the seed variance, so it under-covers; the t quantile with few df does not. The centre
is the mean minus the bootstrap's estimate of the metric's small-split bias (mean of the averaged draws minus
the mean of the points), as the flight-level basic bootstrap does (``pipeline.metrics.bootstrap``).

With k = 1 there is no seed variance to estimate: the interval is the flight bootstrap's alone (the basic
bootstrap interval of that seed's draws) and ``method`` says so. Without draws it is the seeds' t interval alone.
Every function is deterministic (no resampling here: the draws come in).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from statistics import NormalDist

import numpy as np

LEVEL = 0.95


def _student_cdf_above_zero(q: float, df: float) -> float:
    """P(0 <= T <= q) for q >= 0, by Simpson's rule on the density (smooth: 4001 points are ample)."""
    u = np.linspace(0.0, q, 4001)
    log_c = math.lgamma((df + 1) / 2) - math.lgamma(df / 2) - 0.5 * math.log(df * math.pi)
    f = np.exp(log_c - (df + 1) / 2 * np.log1p(u * u / df))
    h = q / 4000
    return float(h / 3 * (f[0] + f[-1] + 4 * f[1:-1:2].sum() + 2 * f[2:-1:2].sum()))


def t_quantile(p: float, df: float) -> float:
    """The p-quantile (p in (0.5, 1)) of Student's t with ``df`` >= 1 degrees of freedom (inf: the normal's).
    Own code, so the package needs no scipy; bisection on the CDF to ~1e-9."""
    if not 0.5 < p < 1:
        raise ValueError(f"t_quantile needs 0.5 < p < 1, got {p}")
    if not df >= 1:
        raise ValueError(f"t_quantile needs df >= 1, got {df}")
    if math.isinf(df) or df > 1e7:
        return NormalDist().inv_cdf(p)
    target = p - 0.5
    lo, hi = 0.0, max(1.0, NormalDist().inv_cdf(p))
    while _student_cdf_above_zero(hi, df) < target:
        lo, hi = hi, 2 * hi
    for _ in range(60):
        mid = (lo + hi) / 2
        if _student_cdf_above_zero(mid, df) < target:
            lo = mid
        else:
            hi = mid
        if hi - lo < 1e-10:
            break
    return (lo + hi) / 2


def _points(points: Sequence[float]) -> np.ndarray:
    p = np.asarray([np.nan if v is None else v for v in points], np.float64).reshape(-1)
    if not len(p):
        raise ValueError("combine needs at least one seed's point estimate")
    return p


def _averaged_draws(draws: np.ndarray | None, k: int) -> np.ndarray | None:
    """The seed-averaged metric of each flight resample defined for every seed; None without draws."""
    if draws is None:
        return None
    d = np.asarray(draws, np.float64)
    if d.ndim == 1 and k == 1:
        d = d[None, :]
    if d.ndim != 2 or d.shape[0] != k:
        raise ValueError(f"draws must be [seeds={k}, resamples], got shape {d.shape}")
    ok = np.isfinite(d).all(axis=0)
    return d[:, ok].mean(axis=0) if ok.any() else None


def _basic(center: float, avg: np.ndarray, level: float) -> tuple[float, float]:
    """The basic ("reverse percentile") bootstrap interval: 2 * point - the upper and lower quantiles."""
    lo_q, hi_q = np.percentile(avg, [100 * (1 - level) / 2, 100 * (1 + level) / 2])
    return 2 * center - float(hi_q), 2 * center - float(lo_q)


def _welch_df(parts: Sequence[tuple[float, float]]) -> float:
    """Welch-Satterthwaite df of a sum of variance parts given as (variance, df)."""
    total = sum(v for v, _ in parts)
    denom = sum(v * v / df for v, df in parts if v > 0 and not math.isinf(df))
    return math.inf if denom == 0 else max(1.0, total * total / denom)


def combine(points: Sequence[float], draws: np.ndarray | None, level: float = LEVEL, *,
            flights: int | None = None) -> dict:
    """Mean over seeds with an interval covering seed and flight variance (see the module docstring).
    ``points``: one point estimate per seed; ``draws``: [k, B] flight-resample values (NaN/None where undefined;
    draw b the same resample for every seed); ``flights``: the test flights (the df of the flight part).
    Returns {"mean", "low", "high", "sd_seeds", "half_flights", "seeds", "method", "df", "sd_flights"};
    low/high None when they cannot be formed (a seed's point undefined, or one seed and no draws)."""
    p = _points(points)
    k = len(p)
    out = {"mean": None, "low": None, "high": None, "sd_seeds": None, "half_flights": None, "seeds": k,
           "method": "", "df": None, "sd_flights": None}
    if not np.isfinite(p).all():
        out["method"] = "undefined: a seed's point estimate is missing"
        return out
    mean = float(p.mean())
    out["mean"] = mean
    avg = _averaged_draws(draws, k)
    z = NormalDist().inv_cdf((1 + level) / 2)
    small = 1.0 if flights is None or flights < 2 else math.sqrt(flights / (flights - 1))
    df_flights = math.inf if flights is None else max(flights - 1.0, 1.0)
    if avg is not None:
        out["sd_flights"] = (float(avg.std(ddof=1)) if len(avg) > 1 else 0.0) * small
        q = z if math.isinf(df_flights) else t_quantile((1 + level) / 2, df_flights)
        out["half_flights"] = q * out["sd_flights"]
    if k == 1:
        if avg is None:
            out["method"] = "1 seed, no flight draws: no interval"
            return out
        if flights is None or flights < 2:
            out["low"], out["high"] = _basic(mean, avg, level)
            out["method"] = "flights only (1 seed): basic bootstrap"
            return out
        centre = mean - (float(avg.mean()) - mean)
        out.update(low=centre - out["half_flights"], high=centre + out["half_flights"], df=df_flights,
                   method="flights only (1 seed): t(flights-1), bias-corrected")
        return out
    var_seeds = float(p.var(ddof=1)) / k
    out["sd_seeds"] = float(p.std(ddof=1))
    parts = [(var_seeds, k - 1.0)]
    center = mean
    if avg is not None:
        parts.append((out["sd_flights"] ** 2, df_flights))
        center = mean - (float(avg.mean()) - mean)   # the flight bootstrap's bias estimate removed
        method = "seeds + flights: t(Welch-Satterthwaite), bias-corrected"
    else:
        method = "seeds only (no flight draws): t(k-1)"
    df = _welch_df(parts)
    half = t_quantile((1 + level) / 2, df) * math.sqrt(sum(v for v, _ in parts))
    out.update(low=center - half, high=center + half, df=df, method=method)
    return out


def paired_difference(points_a: Sequence[float], draws_a: np.ndarray | None, points_b: Sequence[float],
                      draws_b: np.ndarray | None, level: float = LEVEL, *, flights: int | None = None) -> dict:
    """a - b per seed and per draw (the same seeds and draws for both), combined as ``combine`` does; adds
    "distinguishable": the interval excludes 0. Pairing keeps what a and b share (seed-independent flight
    difficulty, and the seed's data order when the seeds are paired) out of the spread."""
    pa, pb = _points(points_a), _points(points_b)
    if pa.shape != pb.shape:
        raise ValueError(f"paired_difference needs the same seeds: {len(pa)} vs {len(pb)} points")
    if (draws_a is None) != (draws_b is None):
        raise ValueError("paired_difference needs draws for both variants or for neither")
    diff = None
    if draws_a is not None:
        da, db = np.asarray(draws_a, np.float64), np.asarray(draws_b, np.float64)
        if da.shape != db.shape:
            raise ValueError(f"paired_difference needs the same draws: shapes {da.shape} vs {db.shape}")
        diff = da - db
    out = combine(pa - pb, diff, level, flights=flights)
    out["distinguishable"] = out["low"] is not None and (out["low"] > 0 or out["high"] < 0)
    return out


def kendall_tau(a: Sequence[float], b: Sequence[float]) -> float:
    """Kendall's tau-b of two rankings' scores (ties in either count as neither concordant nor discordant and
    shrink the denominator); NaN when either side is constant or there are fewer than 2 items."""
    x, y = np.asarray(a, np.float64), np.asarray(b, np.float64)
    if x.shape != y.shape or x.ndim != 1:
        raise ValueError(f"kendall_tau needs two equal-length sequences, got {x.shape} and {y.shape}")
    i, j = np.triu_indices(len(x), 1)
    sx, sy = np.sign(x[i] - x[j]), np.sign(y[i] - y[j])
    n0 = len(i)
    denom = math.sqrt(float((sx != 0).sum()) * float((sy != 0).sum()))
    if n0 == 0 or denom == 0:
        return math.nan
    return float((sx * sy).sum()) / denom
