"""Bin interpolation: refine a bin classifier's depth from the probabilities of the predicted bin and its
neighbours (paper section 4.3, after Miclea & Nedevschi). NumPy only: the evaluation applies it to the stored
`depth_probs` of the predictions table, without torch and without re-running the model.

For the predicted bin i (argmax) with centre c_i and width s_i:
    x = (p_i - p_{i-1}) / (p_i - p_{i+1})
    d = c_i - s_i/2 * (1 - f(x))     if p_{i-1} > p_{i+1}      (towards the previous bin)
    d = c_i + s_i/2 * (1 - f(1/x))   otherwise                 (towards the next bin)
with f: [0, 1] -> [0, 1], f(0) = 0 (neighbour as likely as bin i: move to the shared edge) and f(1) = 1
(neighbours equally likely: stay at the centre).

Edges, decided here:
- A missing neighbour (before bin 0, after the overflow bin) has probability 0.
- Both branches use the same ratio r = (p_i - p_near) / (p_i - p_far) in [0, 1], with near/far the larger/smaller
  neighbour; r = x in the first branch and 1/x in the second, so x = +-inf never has to be formed.
- p_i = p_{i+1} (the paper's x = (p_i - p_{i-1}) / 0): r = 0, the depth moves to the edge shared with bin i+1.
- Equal neighbours p_{i-1} = p_{i+1}: no shift, whatever f is (SinAtanFit(1) = 0.99998, not exactly 1; the paper
  requires "unchanged" here). This also covers p_i = p_{i-1} = p_{i+1} (r = 0/0).
- The overflow bin (>= 700 m) is treated as one more 100 m bin [700, 800) with centre 750 m, as
  pipeline.depthbins.CENTRES_M already does; its missing upper neighbour has probability 0, so it only ever
  moves down towards 700 m. Bin 6 uses the overflow probability as its upper neighbour.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from pipeline import depthbins

InterpolationFn = Callable[[np.ndarray], np.ndarray]


def equiangular(x: np.ndarray) -> np.ndarray:
    return np.asarray(x, dtype=np.float64)


def parabola(x: np.ndarray) -> np.ndarray:
    x = np.asarray(x, dtype=np.float64)
    return 2.0 * x / (x + 1.0)


def sin_fit(x: np.ndarray) -> np.ndarray:
    return np.sin(np.pi / 2.0 * (np.asarray(x, dtype=np.float64) - 1.0)) + 1.0


def max_fit(x: np.ndarray) -> np.ndarray:
    x = np.asarray(x, dtype=np.float64)
    return np.maximum(0.5 * (x**4 + x), 1.0 - np.cos(np.pi * x / 2.0))


def sin_atan_fit(x: np.ndarray) -> np.ndarray:
    return np.sin(np.pi / 2.0 * np.arctan(np.pi * np.asarray(x, dtype=np.float64) / 2.0))


# name -> f; "none" keeps the bin centre. Names as params/CLI spell them; DISPLAY_NAMES as the paper's table does.
INTERPOLATIONS: dict[str, InterpolationFn | None] = {
    "none": None,
    "equiangular": equiangular,
    "parabola": parabola,
    "sinfit": sin_fit,
    "maxfit": max_fit,
    "sinatanfit": sin_atan_fit,
}
DISPLAY_NAMES = {"none": "None", "equiangular": "Equiangular", "parabola": "Parabola", "sinfit": "SinFit",
                 "maxfit": "MaxFit", "sinatanfit": "SinAtanFit"}


def refine(probs: np.ndarray, fn: str | InterpolationFn | None) -> np.ndarray:
    """Depth [m] per row of probs [N, 8] (the classes of pipeline.depthbins), refined by f = fn.

    fn is a name of INTERPOLATIONS, a function, or None/"none" (the argmax bin's centre, no refinement).
    """
    if isinstance(fn, str):
        if fn not in INTERPOLATIONS:
            raise ValueError(f"unknown interpolation {fn!r} (one of {list(INTERPOLATIONS)})")
        fn = INTERPOLATIONS[fn]
    p = np.asarray(probs, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != depthbins.NUM_CLASSES:
        raise ValueError(f"bin probabilities must be [N, {depthbins.NUM_CLASSES}], got {list(p.shape)}")
    if not np.isfinite(p).all() or (p < 0).any():
        raise ValueError("bin probabilities must be finite and non-negative")

    rows = np.arange(p.shape[0])
    i = p.argmax(axis=1)
    centre = depthbins.CENTRES_M[i]
    if fn is None or p.shape[0] == 0:
        return centre

    padded = np.pad(p, ((0, 0), (1, 1)))            # missing neighbours have probability 0
    p_prev, p_i, p_next = padded[rows, i], padded[rows, i + 1], padded[rows, i + 2]
    down = p_prev > p_next
    near = np.where(down, p_prev, p_next)
    far = np.where(down, p_next, p_prev)
    den = p_i - far
    # den == 0 means p_i == far, and far <= near <= p_i, so all three are equal: no shift (r = 1, masked below).
    ratio = np.clip(np.divide(p_i - near, den, out=np.ones_like(den), where=den > 0), 0.0, 1.0)
    shift = 0.5 * depthbins.BIN_WIDTH_M * (1.0 - np.asarray(fn(ratio), dtype=np.float64))
    shift = np.where(near == far, 0.0, shift)
    return centre + np.where(down, -shift, shift)
