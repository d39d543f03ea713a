"""The ``evaluate`` params section, read strictly (``pipeline.core.params``): unknown keys refused, numbers checked,
the metric grids validated. The defaults equal params.yaml's (a test compares them)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pipeline.metrics.evaluate import MATCHINGS
from pipeline.metrics.fitness import tc_grid
from pipeline.core.params import ParamsError, config_from_section


@dataclass(frozen=True)
class IouGrid:
    start: float = 0.5
    stop: float = 0.95
    num: int = 10


@dataclass(frozen=True)
class CentreRadius:
    radius_px: float = 8.0       # a 6 x 6 or 16 x 16 placeholder box: within 8 px of its centre
    radius_factor: float = 0.5   # or within half the truth's larger side, whichever is larger


@dataclass(frozen=True)
class BootstrapConfig:
    samples: int = 1000
    seed: int = 0


@dataclass(frozen=True)
class EvaluateConfig:
    split: str = "test"
    t_c_step: float = 0.01
    iou_thresholds: IouGrid = field(default_factory=IouGrid)
    interpolations: tuple[str, ...] = ("equiangular", "parabola", "sinfit", "maxfit", "sinatanfit")
    interpolate_variants: tuple[str, ...] = ("cls_ce", "cls_sa_sl1", "cls_sa_mse")
    matching: str = "iou"
    centre: CentreRadius = field(default_factory=CentreRadius)
    bootstrap: BootstrapConfig = field(default_factory=BootstrapConfig)

    def t_c(self) -> np.ndarray:
        return tc_grid(self.t_c_step)

    def t_iou(self) -> np.ndarray:
        g = self.iou_thresholds
        return np.linspace(g.start, g.stop, g.num)


def _names(value: Any, where: str, file: str, known: set[str] | None = None,
           default: tuple[str, ...] = ()) -> tuple[str, ...]:
    """A list of names (absent: ``default``; null: none)."""
    if value is _ABSENT:
        return default
    if value is None:
        return ()
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise ParamsError(f"{file}: {where}: expected a list of names, got {value!r}")
    if known is not None:
        unknown = [v for v in value if v not in known]
        if unknown:
            raise ParamsError(f"{file}: {where}: unknown name(s) {unknown} (known: {sorted(known)})")
    return tuple(value)


_ABSENT = object()


def evaluate_config(section: Any, *, variants: set[str] | None = None, file: str = "params.yaml") -> EvaluateConfig:
    """``variants``: the registry's names, which ``interpolate_variants`` must come from (None: not checked)."""
    from pipeline.interpolation import INTERPOLATIONS

    where = "evaluate"
    section = dict(section or {})
    for key in ("interpolations", "interpolate_variants"):   # config_from_section builds absent fields from None
        section.setdefault(key, _ABSENT)
    cfg = config_from_section(EvaluateConfig, section, where, file=file, nested={
        "iou_thresholds": lambda v: config_from_section(IouGrid, v, f"{where}.iou_thresholds", file=file),
        "centre": lambda v: config_from_section(CentreRadius, v, f"{where}.centre", file=file),
        "bootstrap": lambda v: config_from_section(BootstrapConfig, v, f"{where}.bootstrap", file=file),
        "interpolations": lambda v: _names(v, f"{where}.interpolations", file, set(INTERPOLATIONS) - {"none"},
                                           EvaluateConfig.interpolations),
        "interpolate_variants": lambda v: _names(v, f"{where}.interpolate_variants", file, variants,
                                                 EvaluateConfig.interpolate_variants),
    })
    g = cfg.iou_thresholds
    if not (0 < g.start <= g.stop <= 1 and g.num >= 1 and (g.num > 1 or g.start == g.stop)):
        raise ParamsError(f"{file}: {where}.iou_thresholds: need 0 < start <= stop <= 1 and num >= 1 "
                          f"(num 1 only with start == stop), got {g}")
    if not 0 < cfg.t_c_step <= 1:
        raise ParamsError(f"{file}: {where}.t_c_step: must be in (0, 1], got {cfg.t_c_step}")
    try:
        cfg.t_c()
    except ValueError as exc:
        raise ParamsError(f"{file}: {where}.t_c_step: {exc}") from None
    if cfg.matching not in MATCHINGS:
        raise ParamsError(f"{file}: {where}.matching: expected one of {list(MATCHINGS)}, got {cfg.matching!r}")
    c = cfg.centre
    if c.radius_px < 0 or c.radius_factor < 0 or c.radius_px + c.radius_factor <= 0:
        raise ParamsError(f"{file}: {where}.centre: radius_px and radius_factor must be >= 0, one > 0, got {c}")
    if cfg.bootstrap.samples < 1:
        raise ParamsError(f"{file}: {where}.bootstrap.samples: must be >= 1, got {cfg.bootstrap.samples}")
    if cfg.bootstrap.seed < 0:
        raise ParamsError(f"{file}: {where}.bootstrap.seed: must be >= 0, got {cfg.bootstrap.seed}")
    return cfg
