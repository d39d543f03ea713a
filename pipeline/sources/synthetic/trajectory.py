"""Smooth paths, vectorised over frame times: range over time and position in the image.

Planned encounters are straight fly-bys, ``range(t) = hypot(d_min, v (t - t_closest))``: approaching when the
closest point lies at (or after) the end of the visible window, receding at (or before) its start, crossing in
between. The camera
is aimed at the encounter, so the image position drifts smoothly inside the frame instead of sweeping across.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class RangeLaw:
    kind: str            # "flyby" | "drift"
    a: float             # flyby: closest distance (m); drift: range at t0 (m)
    b: float             # flyby: speed (m/s);          drift: range rate (m/s)
    t0: float            # flyby: time of closest approach (s); drift: reference time (s)
    floor_m: float = 1.0

    def __call__(self, t: np.ndarray) -> np.ndarray:
        if self.kind == "flyby":
            return np.hypot(self.a, self.b * (t - self.t0))
        if self.kind == "drift":
            return np.maximum(self.floor_m, self.a + self.b * (t - self.t0))
        raise ValueError(f"unknown range law {self.kind!r}")


@dataclass(frozen=True)
class ImagePath:
    """From ``start`` to ``end`` (pixels) over [t_in, t_out] with a smoothstep, plus camera-sway wobble."""

    start: tuple[float, float]
    end: tuple[float, float]
    t_in: float
    t_out: float
    wobble: tuple[float, float]   # amplitude in pixels (x, y)
    period_s: float
    phase: float

    def __call__(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        span = max(self.t_out - self.t_in, 1e-6)
        s = np.clip((t - self.t_in) / span, 0.0, 1.0)
        s = s * s * (3.0 - 2.0 * s)
        w = 2 * math.pi * t / self.period_s + self.phase
        x = self.start[0] + (self.end[0] - self.start[0]) * s + self.wobble[0] * np.sin(w)
        y = self.start[1] + (self.end[1] - self.start[1]) * s + self.wobble[1] * np.sin(1.3 * w + 0.7)
        return x, y


@dataclass(frozen=True)
class Horizon:
    """The horizon line ``y(x, t) = y0 + amp sin(2 pi t / period + phase) + tilt (x - width / 2)``."""

    y0: float
    amp: float
    period_s: float
    phase: float
    tilt: float
    width: int

    def y_at(self, x: np.ndarray | float, t: float) -> np.ndarray | float:
        return self.y0 + self.amp * math.sin(2 * math.pi * t / self.period_s + self.phase) + self.tilt * (
            np.asarray(x) - self.width / 2)
