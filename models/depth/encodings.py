"""Depth encodings of the regression head: encode a range in metres into the target y the network regresses,
decode the network output x back into metres (PAPER.md "Depth variants", paper section 3.2).

- Direct      y = d                                  d = x (may be negative, as the paper says of it)
- Inverse     y = 1/d  (optionally scale_m/d)        d = 1/x
- Log         y = log d                              d = exp(x)
- Sigmoid     y = logit((d - dmin)/(dmax - dmin))    d = (dmax - dmin) * sigmoid(x) + dmin
              (the paper prints "- dmin"; + is the inverse of the encoding; with dmin = 0 both agree)
- ReLU-like   y = (d - b)/a                          d = max(dmin, a*x + b)

Guards (decided here): Inverse/Log encode ranges below `d_floor` (1 m) as `d_floor`, so d <= 0 can never give an
infinite or NaN target; their decodings cap the depth at MAX_DECODED_M so a wild output stays a finite number in the
predictions table. Sigmoid clamps the normalised target into [eps, 1 - eps] before the logit, so targets at or
beyond (dmin, dmax) — a range of exactly 700 m, or an overflow object — get a finite target of about +-6.9.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import torch
from torch import Tensor

MAX_DECODED_M = 1.0e4       # 10 km: far beyond any AOT range, keeps decoded Inverse/Log depths finite


@dataclass(frozen=True)
class Encoding:
    name: str
    encode: Callable[[Tensor], Tensor]  # depth [m] -> regression target y
    decode: Callable[[Tensor], Tensor]  # network output x -> depth [m]


def direct() -> Encoding:
    return Encoding("direct", encode=lambda d: d, decode=lambda x: x)


def inverse(d_floor: float = 1.0, scale_m: float = 1.0) -> Encoding:
    """y = scale_m / d. scale_m = 1 is the paper's 1/d; a larger unit (e.g. 100 m) only rescales the targets,
    a lever for the badly scaled far range (1/300 - 1/600 = 0.0017) should training need it."""
    if not (d_floor > 0 and scale_m > 0):
        raise ValueError(f"inverse encoding needs d_floor > 0 and scale_m > 0, got {d_floor}, {scale_m}")

    def encode(d: Tensor) -> Tensor:
        return scale_m / d.clamp(min=d_floor)

    def decode(x: Tensor) -> Tensor:
        # x <= scale_m/MAX_DECODED_M (including x <= 0, a "negative inverse depth") means "very far".
        return scale_m / x.clamp(min=scale_m / MAX_DECODED_M)

    return Encoding("inverse", encode, decode)


def log(d_floor: float = 1.0) -> Encoding:
    if not d_floor > 0:
        raise ValueError(f"log encoding needs d_floor > 0, got {d_floor}")

    def encode(d: Tensor) -> Tensor:
        return torch.log(d.clamp(min=d_floor))

    def decode(x: Tensor) -> Tensor:
        return torch.exp(x.clamp(max=math.log(MAX_DECODED_M)))

    return Encoding("log", encode, decode)


def sigmoid(d_min: float = 0.0, d_max: float = 700.0, eps: float = 1e-3) -> Encoding:
    if not d_max > d_min:
        raise ValueError(f"sigmoid encoding needs d_max > d_min, got ({d_min}, {d_max})")
    if not 0.0 < eps < 0.5:
        raise ValueError(f"sigmoid encoding needs 0 < eps < 0.5, got {eps}")
    span = d_max - d_min

    def encode(d: Tensor) -> Tensor:
        return torch.logit(((d - d_min) / span).clamp(eps, 1.0 - eps))

    def decode(x: Tensor) -> Tensor:
        return span * torch.sigmoid(x) + d_min

    return Encoding("sigmoid", encode, decode)


def relu(a: float = 100.0, b: float = 350.0, d_min: float = 0.0) -> Encoding:
    if not a > 0:
        raise ValueError(f"relu encoding needs a > 0, got {a}")

    def encode(d: Tensor) -> Tensor:
        return (d - b) / a

    def decode(x: Tensor) -> Tensor:
        return (a * x + b).clamp(min=d_min)

    return Encoding("relu", encode, decode)


ENCODINGS: dict[str, Callable[..., Encoding]] = {
    "direct": direct,
    "inverse": inverse,
    "log": log,
    "sigmoid": sigmoid,
    "relu": relu,
}
