"""Paired comparisons of variants on the same flight resamples (``results/bootstrap/<variant>.json``).

Every evaluate@ draws its resamples from (seed, samples, sorted test flights) alone, so resample r of one variant
and resample r of another hold the same flights: the paired difference a[r] - b[r] keeps what the two share (the
difficulty of those flights) out of its spread. A difference is *distinguishable from zero* when its 95 %
percentile interval excludes 0.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from pipeline.core.errors import AOTFormatError
from pipeline.metrics.bootstrap import interval


@dataclass(frozen=True)
class Difference:
    value: float | None         # the difference of the point estimates
    lo: float | None
    hi: float | None
    n: int                      # resamples where both are defined

    @property
    def distinguishable(self) -> bool:
        return self.lo is not None and (self.lo > 0 or self.hi < 0)


def draws_of(boot: dict[str, Any]) -> tuple:
    return boot.get("seed"), boot.get("samples"), tuple(boot.get("flights") or ()), boot.get("split")


def values(boot: dict[str, Any] | None, metric: str) -> np.ndarray | None:
    """Per-resample values of ``metric`` ("fitness", "map", "male", "male_constant", ...;
    "interpolation.<name>.male" for a bin interpolation); None when absent."""
    if not boot:
        return None
    if metric.startswith("interpolation."):
        _, name, key = metric.split(".")
        v = ((boot.get("interpolation") or {}).get(name) or {}).get(key)
    else:
        v = (boot.get("values") or {}).get(metric)
    if v is None or isinstance(v, dict):
        return None
    return np.array([np.nan if x is None else x for x in v], np.float64)


def paired(a: np.ndarray | None, b: np.ndarray | None, point_a: float | None, point_b: float | None) -> Difference:
    """a - b on the same resamples."""
    value = None if point_a is None or point_b is None else round(point_a - point_b, 6)
    if a is None or b is None or len(a) != len(b):
        return Difference(value, None, None, 0)
    ci = interval(a - b)
    return Difference(value, ci["lo"], ci["hi"], ci["n"])
