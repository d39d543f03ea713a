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

    Variance components: ``within`` = the mean over variants of the sample variance over seeds; ``between`` = the
    sample variance of the variant means less within / seeds (clipped at 0), both unbiased before the clip. Two
    seeds' values of variant v are m_v + e_1 and m_v + e_2, correlated by rho = between / (between + within); for
    normal effects Kendall's tau between them is (2 / pi) asin(rho) (Greiner's relation; a sample tau is unbiased
    for it), and a ``target_tau`` needs rho >= sin(pi / 2 * target). ``sd_factor``: what the seed sd would have to
    be multiplied by for that; ``trainings``: how many independent trainings averaged per ranked value would get
    there."""
    v = np.asarray(values, np.float64)
    if v.ndim != 2 or v.shape[0] < 2 or v.shape[1] < 2 or not (np.isfinite(v) & (v > 0)).all():
        raise ValueError(f"ranking_agreement needs >= 2 variants x >= 2 seeds of positive values, got {v.shape}")
    x = np.log(v)
    seeds = x.shape[1]
    within = float(x.var(axis=1, ddof=1).mean())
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
