"""The training curves that ``train@<variant>`` logs with dvclive (models/engine/dvclive_log.py), read back for the report.

Layout (dvclive's): ``<run>/plots/metrics/<name>.tsv``, a header ``step<TAB><leaf>`` and one row per epoch, where
``<name>`` is e.g. ``train/loss/total``, ``train/lr`` or ``val/map``; a run of the pipeline is
``results/curves/<variant>/seed<S>`` (``read_seed_curves``), of a bare training ``<curves>/<variant>``.
"""

from __future__ import annotations

import csv
from pathlib import Path

from pipeline.core.errors import AOTFormatError

Curve = list[tuple[int, float]]


def read_curve(path: Path) -> Curve:
    """(epoch, value) rows of one dvclive TSV."""
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh, delimiter="\t"))
    if not rows or len(rows[0]) != 2 or rows[0][0] != "step":
        raise AOTFormatError("not a dvclive metric history (header 'step<TAB>name' expected)", file=str(path))
    try:
        return [(int(step), float(value)) for step, value in rows[1:]]
    except ValueError as exc:
        raise AOTFormatError(f"bad row: {exc}", file=str(path)) from None


def _read_run(run_dir: Path) -> dict[str, Curve] | None:
    root = run_dir / "plots" / "metrics"
    if not root.is_dir():
        return None
    return {p.relative_to(root).with_suffix("").as_posix(): read_curve(p) for p in sorted(root.rglob("*.tsv"))}


def read_curves(curves_dir: str | Path, variants: list[str]) -> dict[str, dict[str, Curve]]:
    """{variant: {metric name: curve}} for the variants that have curves (sorted names: stable output)."""
    out = {}
    for variant in variants:
        run = _read_run(Path(curves_dir) / variant)
        if run is not None:
            out[variant] = run
    return out


def read_seed_curves(curves_dir: str | Path, variants: list[str],
                     seeds: list[int]) -> dict[str, dict[int, dict[str, Curve]]]:
    """{variant: {seed: {metric name: curve}}} of ``<curves_dir>/<variant>/seed<S>`` for the runs that have
    curves (a run not trained yet is left out: the report says so)."""
    out: dict[str, dict[int, dict[str, Curve]]] = {}
    for variant in variants:
        for seed in seeds:
            run = _read_run(Path(curves_dir) / variant / f"seed{seed}")
            if run is not None:
                out.setdefault(variant, {})[seed] = run
    return out
