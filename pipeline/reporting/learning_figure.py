"""The learning curves of every training seed, for REPORT.md's acceptance section: the 2D detector's validation
mAP after each epoch and each depth variant's validation MALE, one line per seed (``learning_curves.png``), and
the same numbers as a long CSV (``learning_curves.csv``: variant, seed, epoch, metric, value).

Whether the seeds' detectors learn alike (lines that run together) is what says a seed's ranking can be trusted.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402

from pipeline.metrics.plots import format_number, save_png, write_csv  # noqa: E402
from pipeline.reporting.training_curves import Curve  # noqa: E402

CURVES_CSV, CURVES_PNG = "learning_curves.csv", "learning_curves.png"
DETECTOR_METRIC, DEPTH_METRIC = "val/map", "val/male"   # dvclive names (models/engine/dvclive_log.py)


def panels(curves: dict[str, dict[int, dict[str, Curve]]], detectors: list[str],
           depth_variants: list[str]) -> list[tuple[str, str, dict[int, Curve]]]:
    """(variant, metric, {seed: curve}) of each panel: the detectors' val mAP, then each depth variant's val
    MALE; a variant without curves still gets its (empty) panel, so a missing training is visible."""
    out = []
    for variant, metric in [(v, DETECTOR_METRIC) for v in detectors] + [(v, DEPTH_METRIC) for v in depth_variants]:
        per_seed = curves.get(variant) or {}
        out.append((variant, metric, {s: c[metric] for s, c in sorted(per_seed.items()) if c.get(metric)}))
    return out


def write_learning_curves(curves: dict[str, dict[int, dict[str, Curve]]], detectors: list[str],
                          depth_variants: list[str], seeds: list[int], out_dir: str | Path) -> list[Path]:
    """The CSV and the PNG (one panel per variant, one line per seed; colours by seed, the same in every panel)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    shown = panels(curves, detectors, depth_variants)
    rows = [[v, s, e, metric, format_number(y, 6)] for v, metric, per_seed in shown
            for s, curve in per_seed.items() for e, y in curve]
    write_csv(out / CURVES_CSV, ["variant", "seed", "epoch", "metric", "value"], rows)
    cols = 4
    n_rows = max(1, math.ceil(len(shown) / cols))
    fig, axes = plt.subplots(n_rows, cols, figsize=(4 * cols, 2.8 * n_rows), squeeze=False)
    colour = {s: f"C{i % 10}" for i, s in enumerate(seeds)}
    for ax, (variant, metric, per_seed) in zip(axes.ravel(), shown):
        scale, unit = (100.0, "val mAP [%]") if metric == DETECTOR_METRIC else (1.0, "val MALE [m]")
        for s, curve in per_seed.items():
            ax.plot([e for e, _ in curve], [scale * y for _, y in curve], "o-", ms=3, lw=1,
                    color=colour.get(s, "k"), label=f"seed {s}")
        ax.set_title(variant, fontsize=9)
        ax.set_xlabel("epoch", fontsize=8)
        ax.set_ylabel(unit, fontsize=8)
        ax.tick_params(labelsize=7)
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        if per_seed:
            ax.legend(fontsize=6)
        else:
            ax.text(0.5, 0.5, "no curves", ha="center", va="center", transform=ax.transAxes)
    for ax in axes.ravel()[len(shown):]:
        ax.axis("off")
    fig.suptitle("Learning curves per training seed (the EMA weights on the validation split after each epoch)")
    fig.tight_layout()
    save_png(fig, out / CURVES_PNG)
    return [out / CURVES_CSV, out / CURVES_PNG]
