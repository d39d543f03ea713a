"""Mean entropy of a bin model's probabilities (``depth_probs``): how peaked they are, which decides how far bin
interpolation can move a depth (a one-hot distribution has entropy 0 and every interpolation leaves it at the bin
centre; a uniform one over the K = 8 classes has ln 8 = 2.079 nats).

Evaluated on the same detections as MALE: the kept (score >= t_c), matched detections whose truth has a range, at
the Fitness operating point (pipeline.metrics.male.matched_with_range).
"""

from __future__ import annotations

import math

import numpy as np


def row_entropy(probs: np.ndarray) -> np.ndarray:
    """Shannon entropy in nats of each row of probs [N, K] (0 log 0 = 0)."""
    p = np.asarray(probs, dtype=np.float64)
    if p.ndim != 2:
        raise ValueError(f"bin probabilities must be [N, K], got shape {list(p.shape)}")
    logp = np.log(np.where(p > 0, p, 1.0))
    return -(p * logp).sum(axis=1)


def mean_entropy(probs: np.ndarray) -> dict[str, float | int | None]:
    """{"nats": mean entropy, "fraction": nats / ln K (1: uniform, 0: one-hot), "n": rows}; None without rows."""
    p = np.asarray(probs, dtype=np.float64)
    if p.ndim != 2 or p.shape[0] == 0:
        return {"nats": None, "fraction": None, "n": 0}
    nats = float(row_entropy(p).mean())
    return {"nats": nats, "fraction": nats / math.log(p.shape[1]) if p.shape[1] > 1 else None, "n": int(len(p))}
