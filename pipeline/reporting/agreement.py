"""What a variants x seeds matrix of one metric allows two seeds' rankings of the variants to agree on: REPORT.md's
acceptance (b) states it beside the measured Kendall's tau: whether a low tau is a lack of power (too little spread
between the variants for the seed noise), and how much less seed noise the target would need."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np


def ranking_agreement(values: Sequence[Sequence[float]], target_tau: float) -> dict[str, float]:
    """What the spread of a variants x seeds matrix of a positive metric (MALE) allows two seeds' rankings to
    agree on, on the log scale (seed noise on an error is roughly proportional to it).

    Variance components: ``within`` = the variants x seeds interaction, the variance of the values once each
    variant's and each seed's mean are taken out (a seed that is better or worse for every variant alike -- its
    detector -- moves no ranking); ``between`` = the sample variance of the variant means less within / seeds
    (clipped at 0), both unbiased before the clip. Two seeds' values of variant v are m_v + e_1 and m_v + e_2,
    correlated by rho = between / (between + within); for normal effects Kendall's tau between them is
    (2 / pi) asin(rho) (Greiner's relation; a sample tau is unbiased for it), and a ``target_tau`` needs
    rho >= sin(pi / 2 * target). ``sd_factor``: what the seed sd would have to be multiplied by for that;
    ``trainings``: how many independent trainings averaged per ranked value would get there."""
    v = np.asarray(values, np.float64)
    if v.ndim != 2 or v.shape[0] < 2 or v.shape[1] < 2 or not (np.isfinite(v) & (v > 0)).all():
        raise ValueError(f"ranking_agreement needs >= 2 variants x >= 2 seeds of positive values, got {v.shape}")
    x = np.log(v)
    seeds = x.shape[1]
    resid = x - x.mean(axis=1, keepdims=True) - x.mean(axis=0, keepdims=True) + x.mean()
    within = float((resid ** 2).sum()) / ((x.shape[0] - 1) * (seeds - 1))
    between = max(float(x.mean(axis=1).var(ddof=1)) - within / seeds, 0.0)
    total = between + within
    rho = between / total if total > 0 else math.nan
    needed = math.sin(math.pi / 2 * target_tau)
    factor = math.inf if within == 0 or needed <= 0 else math.sqrt(between * (1 - needed) / needed / within)
    if factor >= 1:
        trainings = 1
    else:   # averaging k trainings divides the seed variance by k
        trainings = math.inf if factor == 0 else math.ceil(1 / factor ** 2 - 1e-9)
    return {"between_sd": math.sqrt(between), "within_sd": math.sqrt(within), "rho": rho,
            "expected_tau": 2 / math.pi * math.asin(rho) if rho == rho else math.nan, "rho_needed": needed,
            "sd_factor": factor, "trainings": trainings}


def group_pairs(seeds: int, group: int) -> list[tuple[tuple[int, ...], tuple[int, ...]]]:
    """Every unordered pair of disjoint seed groups of ``group`` seeds each (indices), in a fixed order: the
    rankings compared when each side averages ``group`` trainings."""
    from itertools import combinations

    out = []
    for a in combinations(range(seeds), group):
        rest = [s for s in range(seeds) if s not in a]
        out += [(a, b) for b in combinations(rest, group) if a < b]
    return out


def mean_tau(values: np.ndarray, group: int = 1) -> float:
    """The mean Kendall's tau between the rankings of every pair of disjoint ``group``-seed averages of a
    variants x seeds matrix (log scale; NaN without such a pair)."""
    from pipeline.metrics.hierarchical import kendall_tau

    x = np.log(np.asarray(values, np.float64))
    pairs = group_pairs(x.shape[1], group)
    taus = [kendall_tau(x[:, list(a)].mean(axis=1), x[:, list(b)].mean(axis=1)) for a, b in pairs]
    taus = [t for t in taus if t == t]
    return float(np.mean(taus)) if taus else math.nan


def expected_tau(between_sd: float, within_sd: float, group: int = 1) -> float:
    """Greiner's (2 / pi) asin(rho) for two averages of ``group`` seeds each: rho = b / (b + w / group)."""
    b, w = between_sd ** 2, within_sd ** 2
    return math.nan if b + w == 0 else 2 / math.pi * math.asin(b / (b + w / group))


def simulated_tau(between_sd: float, within_sd: float, variants: int, seeds: int, group: int = 1, *,
                  draws: int = 2000, seed: int = 0, level: float = 0.95) -> tuple[float, float, float]:
    """(mean, low, high): ``mean_tau`` of runs simulated with normal variant effects (sd ``between_sd``) and seed
    noise (``within_sd``) on the log scale, ``variants`` x ``seeds``; low/high the central ``level`` range. Seeded:
    the same arguments give the same numbers."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(draws):
        m = rng.normal(0.0, between_sd, (variants, 1))
        x = np.exp(m + rng.normal(0.0, within_sd, (variants, seeds)))
        out.append(mean_tau(x, group))
    lo, hi = np.quantile(out, [(1 - level) / 2, (1 + level) / 2])
    return float(np.mean(out)), float(lo), float(hi)
