"""The depth codec: what the detector needs to know about a depth variant, built from its params.yaml `depth` block.

    build_codec(spec) -> DepthCodec | None      (None for 2d_only: no `depth` block)
    codec.num_outputs                           1 regression, 8 classification (7 bins + overflow), 14 ordinal
    codec.kind                                  "regression" | "classification" | "ordinal"
    codec.loss(raw [N, C], target_m [N])        mean over the N rows (all with a known range); N == 0 -> 0.0
    codec.decode(raw [N, C])                    (depth_m [N], bin probabilities [N, 8] or None for regression)
    codec.initial_bias()                        optional start value for the head's last-conv bias (see below)
    codec.initial_weight_gain()                 factor for a fresh head's last-conv weights (see below)

Spec keys (unknown keys are an error, so a typo in params.yaml cannot silently fall back to a default):
    head: regression       encoding: direct | inverse | log | sigmoid | relu     loss: sl1 | mse | berhu
                           sigmoid: d_min (0), d_max (700), eps (1e-3); relu: a (100), b (350), d_min (0);
                           inverse: d_floor (1 m), scale_m (1);
                           log: d_floor (1 m); berhu: c_fraction (0.2)
    head: classification   encoding: bins (optional)      loss: ce | sa_sl1 | sa_mse      beta (3, Soft-Argmax only)
    head: ordinal          encoding: bins (optional)      loss: ordinal (optional)
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import torch
from torch import Tensor

from models.depth import classification, distance_losses, encodings, ordinal
from pipeline import depthbins
from pipeline.core.errors import AOTFormatError

KINDS = ("regression", "classification", "ordinal")
REGRESSION_LOSSES = tuple(distance_losses.LOSSES)                    # sl1, mse, berhu
CLASSIFICATION_LOSSES = ("ce", "sa_sl1", "sa_mse")
# The range every regression head starts at when the trainer applies initial_bias(): the middle of (0, 700).
PRIOR_DEPTH_M = 0.5 * (depthbins.D_MIN_M + depthbins.D_MAX_M)

_ENCODING_PARAMS = {
    "direct": (),
    "inverse": ("d_floor", "scale_m"),
    "log": ("d_floor",),
    "sigmoid": ("d_min", "d_max", "eps"),
    "relu": ("a", "b", "d_min"),
}


@dataclass(frozen=True)
class DepthCodec:
    kind: str
    name: str                                               # e.g. "regression/sigmoid/sl1"
    num_outputs: int
    spec: dict[str, Any]                                    # the spec with every default filled in
    loss_fn: Callable[[Tensor, Tensor], Tensor] = field(repr=False)          # (raw [N, C], target_m [N])
    decode_fn: Callable[[Tensor], tuple[Tensor, Tensor | None]] = field(repr=False)
    bias: tuple[float, ...] = field(repr=False, default=())
    weight_gain: float = field(repr=False, default=1.0)

    def loss(self, raw: Tensor, target_m: Tensor) -> Tensor:
        self._check(raw)
        if target_m.shape != (raw.shape[0],):
            raise ValueError(f"{self.name}: target_m must be [{raw.shape[0]}], got {list(target_m.shape)}")
        if not torch.isfinite(target_m).all():
            raise ValueError(f"{self.name}: depth targets must be finite (drop rows without a range first)")
        # Losses in at least float32: under autocast, squared metres overflow float16 (300^2 > 65504).
        dtype = torch.promote_types(raw.dtype, torch.float32)
        return self.loss_fn(raw.to(dtype), target_m.to(dtype))

    def decode(self, raw: Tensor) -> tuple[Tensor, Tensor | None]:
        self._check(raw)
        return self.decode_fn(raw)

    def initial_bias(self) -> Tensor:
        """Bias for the head's final 1x1 conv so that, with small weights, every anchor starts near PRIOR_DEPTH_M.

        Only matters for Direct (350), Inverse (1/350) and Log (log 350), whose targets are far from 0; it is 0 for
        Sigmoid and ReLU-like (already centred on 350 m) and for the bin heads. Optional: the default w_de values
        in params.yaml are chosen for a zero-initialised bias.
        """
        return torch.tensor(self.bias, dtype=torch.float32)

    def initial_weight_gain(self) -> float:
        """Factor for a fresh head's final 1x1 conv weights (1: keep the default init; 0: start from the bias alone).

        0 for the classification heads, so that they really start uniform. Why: the depth head reads the stem
        features of a trained detector, whose foreground anchors are outliers of the feature map (measured on the
        default's 2d_only checkpoint: raw outputs at the foreground anchors have std 1.8-2.5, max 8, with the
        default init). softmax(beta * raw) with beta = 3 is then one-hot before the first step (entropy 0.23-0.34
        nats of ln 8 = 2.08, p_max 0.87-0.91), and the Soft-Argmax gradient beta * p_j * (j - SA) vanishes on a
        one-hot distribution, right or wrong: the head barely learns and its probabilities stay peaked. CE's
        gradient p - onehot does not vanish on a confident mistake, but the uniform start is its prior too.
        """
        return self.weight_gain

    def _check(self, raw: Tensor) -> None:
        if raw.ndim != 2 or raw.shape[1] != self.num_outputs:
            raise ValueError(f"{self.name}: raw outputs must be [N, {self.num_outputs}], got {list(raw.shape)}")


def _bad(problem: str, source: str | None) -> AOTFormatError:
    return AOTFormatError(problem, file=source, record="depth")


def _take(spec: Mapping[str, Any], allowed: tuple[str, ...], source: str | None) -> dict[str, Any]:
    unknown = sorted(set(spec) - set(allowed))
    if unknown:
        raise _bad(f"unknown key(s) {unknown} for head {spec.get('head')!r} (allowed: {list(allowed)})", source)
    return dict(spec)


def _regression(spec: dict[str, Any], source: str | None) -> DepthCodec:
    enc_name = spec.get("encoding")
    if enc_name not in _ENCODING_PARAMS:
        raise _bad(f"encoding {enc_name!r} is not one of {list(_ENCODING_PARAMS)}", source)
    loss_name = spec.get("loss")
    if loss_name not in REGRESSION_LOSSES:
        raise _bad(f"loss {loss_name!r} is not one of {list(REGRESSION_LOSSES)} for a regression head", source)
    extra = ("c_fraction",) if loss_name == "berhu" else ()
    _take(spec, ("head", "encoding", "loss") + _ENCODING_PARAMS[enc_name] + extra, source)

    factory = encodings.ENCODINGS[enc_name]
    defaults = {k: v.default for k, v in inspect.signature(factory).parameters.items()}
    enc_params = {k: float(spec.get(k, defaults[k])) for k in _ENCODING_PARAMS[enc_name]}
    try:
        encoding = factory(**enc_params)
    except ValueError as exc:
        raise _bad(str(exc), source) from exc
    distance = distance_losses.LOSSES[loss_name]
    if loss_name == "berhu":
        c_fraction = float(spec.get("c_fraction", distance_losses.BERHU_C_FRACTION))
        if not c_fraction > 0:
            raise _bad(f"c_fraction must be > 0, got {c_fraction}", source)
        distance = lambda pred, target: distance_losses.berhu(pred, target, c_fraction)  # noqa: E731
        spec["c_fraction"] = c_fraction
    spec.update(enc_params)

    def loss_fn(raw: Tensor, target_m: Tensor) -> Tensor:
        return distance(raw[:, 0], encoding.encode(target_m))

    def decode_fn(raw: Tensor) -> tuple[Tensor, None]:
        return encoding.decode(raw[:, 0]), None

    bias = float(encoding.encode(torch.tensor(PRIOR_DEPTH_M, dtype=torch.float64)))
    return DepthCodec("regression", f"regression/{enc_name}/{loss_name}", 1, spec, loss_fn, decode_fn, (bias,))


def _classification(spec: dict[str, Any], source: str | None) -> DepthCodec:
    loss_name = spec.get("loss")
    if loss_name not in CLASSIFICATION_LOSSES:
        raise _bad(f"loss {loss_name!r} is not one of {list(CLASSIFICATION_LOSSES)} for a classification head",
                   source)
    soft = loss_name != "ce"
    _take(spec, ("head", "encoding", "loss") + (("beta",) if soft else ()), source)
    if spec.get("encoding", "bins") != "bins":
        raise _bad(f"a classification head uses encoding 'bins', got {spec['encoding']!r}", source)
    spec["encoding"] = "bins"

    if soft:
        beta = float(spec.get("beta", classification.SOFT_ARGMAX_BETA))
        if not beta > 0:
            raise _bad(f"Soft-Argmax beta must be > 0, got {beta}", source)
        spec["beta"] = beta
        distance = distance_losses.LOSSES[loss_name.removeprefix("sa_")]

        def loss_fn(raw: Tensor, target_m: Tensor) -> Tensor:
            return classification.soft_argmax_loss(raw, classification.bin_targets(target_m), distance, beta)
    else:
        beta = 1.0

        def loss_fn(raw: Tensor, target_m: Tensor) -> Tensor:
            return classification.cross_entropy(raw, classification.bin_targets(target_m))

    def decode_fn(raw: Tensor) -> tuple[Tensor, Tensor]:
        return classification.decode(raw, beta)

    n = classification.NUM_CLASSES
    return DepthCodec("classification", f"classification/{loss_name}", n, spec, loss_fn, decode_fn, (0.0,) * n,
                      weight_gain=0.0)


def _ordinal(spec: dict[str, Any], source: str | None) -> DepthCodec:
    _take(spec, ("head", "encoding", "loss"), source)
    if spec.get("encoding", "bins") != "bins":
        raise _bad(f"an ordinal head uses encoding 'bins', got {spec['encoding']!r}", source)
    if spec.get("loss", "ordinal") != "ordinal":
        raise _bad(f"an ordinal head uses loss 'ordinal', got {spec['loss']!r}", source)
    spec.update(encoding="bins", loss="ordinal")

    def loss_fn(raw: Tensor, target_m: Tensor) -> Tensor:
        return ordinal.ordinal_loss(raw, classification.bin_targets(target_m))

    n = ordinal.NUM_OUTPUTS
    return DepthCodec("ordinal", "ordinal", n, spec, loss_fn, ordinal.decode, (0.0,) * n)


_BUILDERS = {"regression": _regression, "classification": _classification, "ordinal": _ordinal}


def build_codec(spec: Mapping[str, Any] | None, *, source: str | None = None) -> DepthCodec | None:
    """The codec of a variant's `depth` block; None (no block) is the 2D-only detector.

    Bad specs raise AOTFormatError naming `source` (e.g. "params.yaml: variants.cls_ce") and the problem.
    """
    if spec is None:
        return None
    if not isinstance(spec, Mapping):
        raise _bad(f"must be a mapping with a 'head' key, got {type(spec).__name__}", source)
    head = spec.get("head")
    if head not in _BUILDERS:
        raise _bad(f"head {head!r} is not one of {list(KINDS)}", source)
    return _BUILDERS[head](dict(spec), source)
