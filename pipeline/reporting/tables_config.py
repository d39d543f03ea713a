"""The ``tables`` params section: which variant table 01 reads, which runtime row is SinFit's, and whether to write
the LaTeX with intervals. (Seed variance is the run's own now: params ``seeds``, not a committed record.)"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from pipeline.core.params import config_from_section


@dataclass(frozen=True)
class TablesConfig:
    """The ``tables`` params section (read strictly by ``tables_config``; defaults equal params.yaml's)."""

    interpolation_variant: str = "cls_sa_sl1"
    sinfit_runtime: str = "cls_sa_sl1_sinfit"
    latex_intervals: bool = False


def tables_config(section: Any, file: str = "params.yaml") -> TablesConfig:
    return config_from_section(TablesConfig, section, "tables", file=file)
