"""What it would take to decide an undecided claim: the training seeds (at this run's test flights) and the test
flights (at this run's seeds) at which its paired difference's interval would exclude 0 with 80 % probability, were
the observed difference the true one.

The model is the one the intervals assume (pipeline.metrics.hierarchical): seed s and flight f's difference is
``d_sf = delta + a_s + b_f + c_sf``, with seed effects a (variance ``seed``), flight effects b (``flight``) and their
interaction c (``interaction``), the metric averaging over the flights. The run's own numbers estimate the three
(``components``): the seeds' points spread as ``seed + interaction / F``; one seed's flight bootstrap as
``(flight + interaction) / F``; the seed-averaged bootstrap as ``(flight + interaction / k) / F``. With k seeds and
F flights the interval ``combine`` forms has half-width ``t * sqrt(se2)``, ``se2 = (seed + interaction / F) / k +
(flight + interaction / k) / F`` (Welch-Satterthwaite df of the two parts), while the difference itself varies as
``seed / k + flight / F + interaction / (k F)``. ``power`` is then the normal probability that the estimate lies
beyond the half-width; ``seeds_needed`` / ``flights_needed`` the smallest count reaching ``POWER``.

Where it breaks: the observed difference is a noisy stand-in for the true one, so a small observed effect from few
seeds gives a count that is itself uncertain (tests/test_sample_size.py and bench/bench_coverage.py simulate it);
and where the flights' part alone keeps the interval wider than the effect, no number of seeds decides it
(``None``: "not with seeds alone").
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from statistics import NormalDist

import numpy as np

from pipeline.metrics.hierarchical import LEVEL, t_quantile

POWER = 0.8
MAX_SEEDS = 1000
MAX_FLIGHTS = 100_000


@dataclass(frozen=True)
class Components:
    """Variance components of a seeds x flights difference (per seed, per flight, their interaction, per flight)
    and the run's size they were measured at."""
    seed: float
    flight: float
    interaction: float
    seeds: int
    flights: int


def components(points: Sequence[float], draws: np.ndarray, flights: int) -> Components:
    """The three components from the seeds' points and their flight-bootstrap draws ([seeds, resamples], the same
    resample in every seed), on the scale ``combine`` uses (the draws' variance times F / (F - 1)); each clipped at
    0 where the estimate falls below it."""
    p = np.asarray(points, np.float64)
    d = np.asarray(draws, np.float64)
    k = len(p)
    if k < 2 or d.ndim != 2 or d.shape[0] != k or flights < 2:
        raise ValueError(f"components need >= 2 seeds, their [seeds, resamples] draws and >= 2 flights "
                         f"(got {k} points, draws {d.shape}, {flights} flights)")
    ok = np.isfinite(d).all(axis=0)
    d = d[:, ok]
    small = flights / (flights - 1)
    per_seed = float(d.var(axis=1, ddof=1).mean()) * small            # (flight + interaction) / F
    averaged = float(d.mean(axis=0).var(ddof=1)) * small             # (flight + interaction / k) / F
    interaction = max((per_seed - averaged) * k / (k - 1), 0.0) * flights
    flight = max(averaged * flights - interaction / k, 0.0)
    seed = max(float(p.var(ddof=1)) - interaction / flights, 0.0)
    return Components(seed, flight, interaction, k, flights)


def interval_variance(c: Components, seeds: int, flights: int) -> tuple[float, float]:
    """(variance of the interval's centre as ``combine`` estimates it, its Welch-Satterthwaite df)."""
    seeds_part = (c.seed + c.interaction / flights) / seeds
    flights_part = (c.flight + c.interaction / seeds) / flights
    total = seeds_part + flights_part
    denom = (seeds_part ** 2 / (seeds - 1) if seeds > 1 else 0.0) + flights_part ** 2 / (flights - 1)
    return total, (math.inf if denom == 0 else max(1.0, total * total / denom))


def power(delta: float, c: Components, seeds: int, flights: int, level: float = LEVEL) -> float:
    """The probability that the interval of a difference whose truth is ``delta`` excludes 0, at that size."""
    if seeds < 2 or flights < 2:
        return 0.0
    se2, df = interval_variance(c, seeds, flights)
    true_var = c.seed / seeds + c.flight / flights + c.interaction / (seeds * flights)
    if se2 <= 0 or true_var <= 0:
        return 1.0 if delta != 0 else 0.0
    half = t_quantile((1 + level) / 2, df) * math.sqrt(se2)
    sd = math.sqrt(true_var)
    n = NormalDist()
    return n.cdf((abs(delta) - half) / sd) + n.cdf((-abs(delta) - half) / sd)


def _smallest(fn, start: int, limit: int) -> int | None:
    """The smallest n in [start, limit] with fn(n) >= POWER (fn rises with n), by doubling then bisection."""
    if fn(limit) < POWER:
        return None
    lo, hi = start, start
    while fn(hi) < POWER:
        lo, hi = hi, min(2 * hi, limit)
    while lo < hi:
        mid = (lo + hi) // 2
        if fn(mid) >= POWER:
            hi = mid
        else:
            lo = mid + 1
    return hi


def seeds_needed(delta: float, c: Components, flights: int | None = None) -> int | None:
    """Seeds at ``flights`` (default: the run's) for ``POWER``; None when the flights alone keep it below."""
    f = c.flights if flights is None else flights
    return _smallest(lambda k: power(delta, c, k, f), 2, MAX_SEEDS)


def flights_needed(delta: float, c: Components, seeds: int | None = None) -> int | None:
    """Test flights at ``seeds`` (default: the run's) for ``POWER``; None when the seeds alone keep it below."""
    k = c.seeds if seeds is None else seeds
    return _smallest(lambda f: power(delta, c, k, f), 2, MAX_FLIGHTS)
