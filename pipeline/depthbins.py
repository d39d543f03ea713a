"""The paper's depth discretisation: K = 7 bins of 100 m over [0, 700) plus one overflow bin for >= 700 m.

Shared by the classification/ordinal heads (targets and decoding), the Fitness score (depth-bin F1) and the
figures (the 100 m histogram), so the bin of a distance is decided in exactly one place.
"""

from __future__ import annotations

import numpy as np

BIN_WIDTH_M = 100.0
D_MIN_M = 0.0
D_MAX_M = 700.0
NUM_BINS = 7                    # in-range bins [0,100) ... [600,700)
NUM_CLASSES = NUM_BINS + 1      # plus the overflow bin [700, inf)
EDGES_M = np.arange(NUM_BINS + 1, dtype=np.float64) * BIN_WIDTH_M
# Centre of every class; the overflow bin is given the centre it would have as one more 100 m bin.
CENTRES_M = (np.arange(NUM_CLASSES, dtype=np.float64) + 0.5) * BIN_WIDTH_M
LABELS = tuple(f"[{int(lo)},{int(lo + BIN_WIDTH_M)})" for lo in EDGES_M[:-1]) + (f">={int(D_MAX_M)}",)


def bin_index(range_m: np.ndarray | float) -> np.ndarray:
    """Class index of each distance: floor(d / 100) clipped to [0, 7]; NaN (unknown range) gives -1."""
    d = np.asarray(range_m, dtype=np.float64)
    known = np.isfinite(d)
    idx = np.clip(np.floor((np.where(known, d, 0.0) - D_MIN_M) / BIN_WIDTH_M), 0, NUM_BINS).astype(np.int64)
    return np.where(known, idx, -1)
