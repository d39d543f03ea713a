"""Training curves in DVC's own logger (dvclive): per epoch, each loss term, the learning rate and the val metrics.

``write_curves`` rebuilds the whole dvclive folder from the run's ``history`` (kept in the checkpoint): the curves
are a function of the history alone, so a resumed run writes the same bytes as an uninterrupted one, and no
timestamp enters them. Written: ``<dir>/metrics.json`` (the last epoch's values: ``dvc metrics show`` and
``dvc exp show`` list it) and ``<dir>/plots/metrics/{train,val}/...tsv`` (``dvc plots show``; dvc.yaml declares
them). No dvclive dvc.yaml, no experiment saved, no report: dvc.yaml owns the stage's outputs.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

CURVE_LOSSES = ("total", "iou", "obj", "cls", "l1", "de")


def curve_values(entry: Mapping[str, Any]) -> dict[str, float]:
    """The metrics of one history entry, by dvclive name (``train/loss/<term>``, ``train/lr``, ``val/<metric>``);
    undefined values (None: a 2D-only model's Fitness) are left out."""
    out = {f"train/loss/{k}": entry[k] for k in CURVE_LOSSES if entry.get(k) is not None}
    if entry.get("lr") is not None:
        out["train/lr"] = entry["lr"]
    for k, v in (entry.get("val") or {}).items():
        if v is not None:
            out[f"val/{k}"] = v
    return {k: float(v) for k, v in out.items()}


def _file_logger(out_dir: str | Path):
    """dvclive's ``Live`` without its git/DVC integration. dvc.yaml declares these files as the stage's outputs, so
    no experiment is saved and no dvc.yaml written, and no repository needs opening; dvclive 3.49 opening one fails
    on a git repository without commits (and costs a second per epoch)."""
    from dvclive import Live

    class FileLive(Live):
        def _init_dvc(self) -> None:
            self._dvc_file = "dvc.yaml"   # what Live sets with dvcyaml=None; never written

    return FileLive(dir=str(out_dir), resume=False, report=None, save_dvc_exp=False, dvcyaml=None)


def write_curves(out_dir: str | Path, history: Iterable[Mapping[str, Any]]) -> None:
    """Rewrite ``out_dir`` from ``history`` (entries with ``epoch``; dvclive's step is the epoch number)."""
    logging.getLogger("dvclive").setLevel(logging.WARNING)
    with _file_logger(out_dir) as live:
        for entry in history:
            live.step = int(entry["epoch"])
            for name, value in curve_values(entry).items():
                live.log_metric(name, value)
