"""The one Jensen-Shannon divergence of the project: the split search and the datasheet both measure with it."""

from __future__ import annotations

import numpy as np


def js_divergence(p_counts: np.ndarray, q_counts: np.ndarray) -> float | None:
    """Jensen-Shannon divergence in bits (0 = same distribution, 1 = disjoint) of two histograms (counts or
    weights); None when either is empty (an empty histogram has no distribution)."""
    p, q = np.asarray(p_counts, dtype=np.float64), np.asarray(q_counts, dtype=np.float64)
    if p.sum() <= 0 or q.sum() <= 0:
        return None
    p, q = p / p.sum(), q / q.sum()
    m = 0.5 * (p + q)

    def kl(a: np.ndarray) -> float:
        nz = a > 0
        return float(np.sum(a[nz] * np.log2(a[nz] / m[nz])))

    return max(0.0, 0.5 * kl(p) + 0.5 * kl(q))


def js_score(p_counts: np.ndarray, q_counts: np.ndarray) -> float:
    """:func:`js_divergence` as a number to minimise: an empty side against a non-empty one scores the maximum
    (1), two empty sides 0 (nothing to differ)."""
    d = js_divergence(p_counts, q_counts)
    if d is not None:
        return d
    return 0.0 if np.sum(p_counts) == np.sum(q_counts) else 1.0
