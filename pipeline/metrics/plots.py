"""Per-variant plots for ``dvc plots show`` (CSV) and for people (PNG): the F1_comb heat map over (t_c, t_IoU)
(with centre matching over t_c alone, its axis labelled by the radius), depth error against true range, and the
depth-bin confusion (CSV for DVC's confusion template).

PNGs are drawn with matplotlib's Agg backend at a fixed size and without the Software tag, so the same inputs
give the same bytes.
"""

from __future__ import annotations

import csv
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from pipeline.core.atomic import atomic_path, open_atomic
from pipeline.depthbins import BIN_WIDTH_M, LABELS, NUM_CLASSES, bin_index  # noqa: E402
from pipeline.metrics.evaluate import Evaluation  # noqa: E402

F1_CSV, F1_PNG = "f1_comb.csv", "f1_comb.png"
ERROR_CSV, ERROR_PNG = "depth_error.csv", "depth_error.png"
CONFUSION_CSV = "depth_confusion.csv"
PLOT_FILES = (F1_CSV, F1_PNG, ERROR_CSV, ERROR_PNG, CONFUSION_CSV)


def format_number(v: float, nd: int = 6) -> str:
    """A number for a CSV cell: rounded, trailing zeros dropped, empty when not finite."""
    return "" if not np.isfinite(v) else f"{round(float(v), nd):.{nd}f}".rstrip("0").rstrip(".")


def write_csv(path: Path, header: list[str], rows) -> None:
    with open_atomic(path, "w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(header)
        w.writerows(rows)


def save_png(fig, path: Path) -> None:
    """The same figure gives the same bytes: fixed dpi, no Software tag."""
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=100, metadata={"Software": None})
    plt.close(fig)


def _matching_axis(ev: Evaluation) -> tuple[str, str]:
    """(y-axis label, operating-point text) of the matching used: IoU's t_IoU axis, or centre matching's single
    criterion (one row, no threshold)."""
    if ev.centre_radius is None:
        return "IoU threshold t_IoU", ""
    px, factor = ev.centre_radius
    return (f"centre match (radius max({px:g} px, {factor:g} x truth's larger side))", "centre match")


def f1_figure(ev: Evaluation, title: str):
    """The F1_comb heat map over (t_c, t_IoU), or over t_c alone with centre matching."""
    g = ev.grid
    depth = not np.isnan(g.f1_comb).all()
    values, name = (g.f1_comb, "F1_comb") if depth else (g.mf1_od, "mF1_OD (no depth predicted)")
    ylabel, centre_point = _matching_axis(ev)
    fig, ax = plt.subplots(figsize=(8, 3.6))
    im = ax.imshow(values.T, origin="lower", aspect="auto", vmin=0, vmax=1, cmap="viridis",
                   extent=(g.t_c[0] - 0.005, g.t_c[-1] + 0.005, g.t_iou[0] - 0.025, g.t_iou[-1] + 0.025))
    best = g.best
    if best is not None:
        where = centre_point or f"t_IoU {g.t_iou[best[1]]:.2f}"
        ax.plot(g.t_c[best[0]], g.t_iou[best[1]], "r+", ms=12, mew=2,
                label=f"Fitness {100 * g.fitness:.1f} % at t_c {g.t_c[best[0]]:.2f}, {where}")
        ax.legend(loc="upper right", fontsize=8)
    ax.set_xlabel("confidence threshold t_c")
    ax.set_ylabel(ylabel)
    if centre_point:
        ax.set_yticks([])          # one criterion, no threshold to read off
    ax.set_title(f"{title}: {name}")
    fig.colorbar(im, ax=ax)
    fig.tight_layout()
    return fig


def write_f1_grid(ev: Evaluation, out: Path, title: str) -> None:
    g = ev.grid
    rows = [[format_number(tc, 2), format_number(ti, 2), format_number(g.f1_comb[k, t]), format_number(g.mf1_od[k, t]), format_number(g.mf1_de[k, t])]
            for t, ti in enumerate(g.t_iou) for k, tc in enumerate(g.t_c)]
    write_csv(out / F1_CSV, ["t_c", "t_iou", "f1_comb", "mf1_od", "mf1_de"], rows)
    save_png(f1_figure(ev, title), out / F1_PNG)


def write_depth_error(ev: Evaluation, out: Path, title: str) -> None:
    order = np.lexsort((ev.pred_m, ev.true_m))
    true, pred = ev.true_m[order], ev.pred_m[order]
    write_csv(out / ERROR_CSV, ["range_m", "depth_m", "error_m"],
               [[format_number(t, 3), format_number(p, 3), format_number(p - t, 3)] for t, p in zip(true, pred)])
    fig, ax = plt.subplots(figsize=(7, 4))
    if len(true):
        ax.scatter(true, pred - true, s=6, alpha=0.4, label="matched detections")
        b = bin_index(true)
        centres = [(i + 0.5) * BIN_WIDTH_M for i in range(NUM_CLASSES) if (b == i).any()]
        mean_abs = [np.abs(pred - true)[b == i].mean() for i in range(NUM_CLASSES) if (b == i).any()]
        ax.plot(centres, mean_abs, "o-", color="C3", label="MALE per 100 m bin")
        ax.legend(fontsize=8)
    else:
        ax.text(0.5, 0.5, "no matched detection with a range and a depth", ha="center", transform=ax.transAxes)
    ax.axhline(0, color="k", lw=0.5)
    ax.set_xlabel("true range [m]")
    ax.set_ylabel("predicted - true depth [m]")
    ax.set_title(f"{title}: depth error at the Fitness operating point")
    fig.tight_layout()
    save_png(fig, out / ERROR_PNG)


def write_confusion(ev: Evaluation, out: Path) -> None:
    """One row per matched pair, as DVC's confusion template wants; sorted for stable bytes."""
    pairs = sorted(zip(bin_index(ev.true_m).tolist(), bin_index(ev.pred_m).tolist()))
    write_csv(out / CONFUSION_CSV, ["actual", "predicted"], [[LABELS[a], LABELS[p]] for a, p in pairs])


def write_plots(ev: Evaluation, out_dir: str | Path, title: str) -> list[Path]:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    write_f1_grid(ev, out, title)
    write_depth_error(ev, out, title)
    write_confusion(ev, out)
    return [out / name for name in PLOT_FILES]
