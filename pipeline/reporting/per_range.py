"""The per-range figure of the tables stage: MALE and detection recall per 100 m bin of the true range, every
variant side by side, from the ``per_bin`` entries of each variant's metrics folded over its training seeds
(``pipeline.reporting.over_seeds.aggregate``; CSV for DVC, PNG for people)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from pipeline.depthbins import BIN_WIDTH_M, LABELS, NUM_CLASSES  # noqa: E402
from pipeline.metrics.plots import format_number, save_png, write_csv  # noqa: E402

PER_RANGE_CSV, PER_RANGE_PNG = "per_range.csv", "per_range.png"


def write_per_range(metrics: dict[str, dict], variants: list[str], out_dir: str | Path) -> list[Path]:
    """MALE and detection recall per 100 m bin of the true range for every variant (``per_bin``: means over seeds),
    with the 95 % intervals over seeds x flights: one CSV (DVC plot), one PNG."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for v in variants:
        for b, label in enumerate(LABELS):
            r = ((metrics.get(v) or {}).get("per_bin") or {}).get(label)
            if r is None:
                continue
            rows.append([v, label, int(b * BIN_WIDTH_M)] + [
                "" if r.get(k) is None else format_number(r[k], 4)
                for k in ("male", "male_lo", "male_hi", "recall", "recall_lo", "recall_hi")]
                + [r["pairs"], r["truths"]])
    write_csv(out / PER_RANGE_CSV, ["variant", "bin", "bin_m", "male_m", "male_lo_m", "male_hi_m", "recall",
                                     "recall_lo", "recall_hi", "pairs", "truths"], rows)
    fig, (ax_male, ax_rec) = plt.subplots(1, 2, figsize=(12, 4.5))
    drawn = [v for v in variants if (metrics.get(v) or {}).get("per_bin")]
    for i, v in enumerate(drawn):
        per = metrics[v]["per_bin"]
        x = np.arange(NUM_CLASSES) * BIN_WIDTH_M + BIN_WIDTH_M / 2 + (i - len(drawn) / 2) * 3.0   # side by side
        for ax, key in ((ax_male, "male"), (ax_rec, "recall")):
            def col(name: str) -> np.ndarray:
                return np.array([np.nan if (per.get(lab) or {}).get(name) is None else per[lab][name]
                                 for lab in LABELS], np.float64)

            y, lo, hi = col(key), col(f"{key}_lo"), col(f"{key}_hi")
            err = np.vstack([np.nan_to_num(y - lo), np.nan_to_num(hi - y)])
            ax.errorbar(x, y, yerr=err, fmt="o-", ms=3, lw=1, capsize=2, color=f"C{i % 10}", label=v)
    ax_male.set_ylabel("MALE [m]")
    ax_rec.set_ylabel("detection recall")
    ax_rec.set_ylim(0, 1.05)
    for ax, title in ((ax_male, "MALE per 100 m bin"), (ax_rec, "recall per 100 m bin")):
        ax.set_xlabel("true range [m] (last bin: >= 700 m)")
        ax.set_xticks(np.arange(NUM_CLASSES + 1) * BIN_WIDTH_M)
        ax.set_title(f"{title} (95 % intervals, seeds x flights)")
    if drawn:
        ax_rec.legend(fontsize=6, ncol=2, loc="lower left")
    else:
        ax_male.text(0.5, 0.5, "no variant evaluated", ha="center", transform=ax_male.transAxes)
    fig.tight_layout()
    save_png(fig, out / PER_RANGE_PNG)
    return [out / PER_RANGE_CSV, out / PER_RANGE_PNG]
