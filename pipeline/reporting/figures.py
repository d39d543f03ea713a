"""The paper's figures 1 and 2: class and distance distributions per split, as pgfplots data, .tex and PNG.

Outputs (``results/figures/``), named as in the paper's sources:
- ``01_class_data.dat`` + ``01_class_histograms.tex`` + ``01_class_histograms.png`` (log axis),
- ``02_depth_data.dat`` + ``02_depth_histograms.tex`` + ``02_depth_histograms.png``.
Values are the relative occurrence in percent of a split's objects (class) or of its objects with a known range
in [0, 700 m) (distance; ranges at or beyond 700 m fall outside the paper's axis and are left out -- the
datasheet counts them).

Row count: both pgfplots figures use ``ybar interval``, where N+1 points draw N bars -- each point opens an
interval that the next point closes, and the last point's y is never drawn. So the .dat files hold one row per
bar plus one closing row: 8 rows for the 7 distance bins (``bin`` = left edge 0 ... 600, closing row 700) and 7
rows for the 6 classes (closing row x = 6, matching the paper's ``xtick={0,...,6}``). The closing row repeats the
last bar's values: its y is unused, and a repeated value stays finite on the class figure's log axis, where a 0
would be an unbounded coordinate that pgfplots drops (and with it the last bar). Each column's bar rows -- all
rows but the closing one -- sum to 100.
The class file has a leading numeric ``x`` column (the class's position, 0..5) before ``train,val,test``: the
paper's ``\\addplot table [y=train]`` takes x from the first column when no x is named, so the positions have
to come first; the paper's code reads the file unchanged.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path

import matplotlib
import numpy as np
import polars as pl
from matplotlib.backends.backend_agg import FigureCanvasAgg  # no pyplot: no global state, no backend choice
from matplotlib.figure import Figure

from pipeline.core.atomic import atomic_path, write_text_atomic
from pipeline import depthbins
from pipeline.aot.classes import CLASSES

SPLITS = ("train", "val", "test")
LEGEND = {"train": "Training", "val": "Validation", "test": "Test"}
# The paper's colours (pgfplots color0..2 = matplotlib's tab:blue, tab:orange, tab:green).
COLOURS = {"train": (0.12156862745098, 0.466666666666667, 0.705882352941177),
           "val": (1.0, 0.498039215686275, 0.0549019607843137),
           "test": (0.172549019607843, 0.627450980392157, 0.172549019607843)}
CLASS_DAT, CLASS_TEX, CLASS_PNG = "01_class_data.dat", "01_class_histograms.tex", "01_class_histograms.png"
DEPTH_DAT, DEPTH_TEX, DEPTH_PNG = "02_depth_data.dat", "02_depth_histograms.tex", "02_depth_histograms.png"
DECIMALS = 6
PNG_DPI = 150
# Fixed rendering settings so PNG bytes depend only on the data and the pinned matplotlib.
RC = {"svg.hashsalt": "aotdepth", "font.family": "DejaVu Sans", "font.size": 9.0, "path.simplify": True}


def percent(counts: np.ndarray) -> np.ndarray:
    """Counts -> percent of their total; an empty split gives zeros (nothing to distribute)."""
    counts = np.asarray(counts, dtype=np.float64)
    total = counts.sum()
    return counts * (100.0 / total) if total > 0 else np.zeros_like(counts)


def class_counts(objects: pl.DataFrame) -> np.ndarray:
    """Objects per class in ``CLASSES`` order."""
    found = dict(objects.group_by("class").len().iter_rows()) if objects.height else {}
    return np.array([found.get(c, 0) for c in CLASSES], dtype=np.int64)


def depth_counts(objects: pl.DataFrame) -> np.ndarray:
    """Objects with a known range per 100 m bin over [0, 700) (the overflow bin is not counted)."""
    ranges = objects["range_m"].drop_nulls().to_numpy() if objects.height else np.zeros(0)
    idx = depthbins.bin_index(ranges)
    return np.bincount(idx[(idx >= 0) & (idx < depthbins.NUM_BINS)], minlength=depthbins.NUM_BINS)


def class_distribution(objects_by_split: Mapping[str, pl.DataFrame]) -> dict[str, np.ndarray]:
    return {s: percent(class_counts(objects_by_split[s])) for s in SPLITS}


def depth_distribution(objects_by_split: Mapping[str, pl.DataFrame]) -> dict[str, np.ndarray]:
    return {s: percent(depth_counts(objects_by_split[s])) for s in SPLITS}


def _dat_text(first: str, xs: list[int], dist: Mapping[str, np.ndarray]) -> str:
    """Comma-separated table with one closing row for ``ybar interval`` (see the module docstring)."""
    lines = [",".join([first, *SPLITS])]
    n = len(xs) - 1
    for i, x in enumerate(xs):
        row = min(i, n - 1)  # the closing row repeats the last bar
        lines.append(",".join([str(x), *(f"{dist[s][row]:.{DECIMALS}f}" for s in SPLITS)]))
    return "\n".join(lines) + "\n"


def write_class_dat(path: str | Path, dist: Mapping[str, np.ndarray]) -> None:
    write_text_atomic(path, _dat_text("x", list(range(len(CLASSES) + 1)), dist))


def write_depth_dat(path: str | Path, dist: Mapping[str, np.ndarray]) -> None:
    edges = [int(e) for e in depthbins.EDGES_M]  # 0, 100, ..., 700: 7 bars + closing edge
    write_text_atomic(path, _dat_text("bin", edges, dist))


TEX_HEADER = """\
% Generated by pipeline/reporting/figures.py from {dat}; equivalent to the paper's figure code.
% \\input it from a document that has figures/ beside it and defines \\figheight (siunitx and pgfplots loaded).
"""

DEPTH_TEX_BODY = r"""\begin{figure}[t]
    \centering
    \begin{tikzpicture}

        \definecolor{color0}{rgb}{0.12156862745098,0.466666666666667,0.705882352941177}
        \definecolor{color1}{rgb}{1,0.498039215686275,0.0549019607843137}
        \definecolor{color2}{rgb}{0.172549019607843,0.627450980392157,0.172549019607843}

        \begin{axis}[
            ybar interval,
            height=\figheight,
            tick pos=left,
            width=0.98\textwidth,
            x grid style={white!69.0196078431373!black},
            xlabel={Distance [\si{\meter}]},
            xmin=-30, xmax=730,
            xtick style={color=black},
            y grid style={white!69.0196078431373!black},
            ylabel={Relative Occurrence [\si{\percent}]},
            ytick style={color=black},
            ymin=0,ymax=@YMAX@,
            legend style={fill opacity=0.8, draw opacity=1, text opacity=1, draw=white!80!black, nodes={scale=0.75, transform shape}},
            xticklabels = {${[0,100)}$,${[100,200)}$,${[200,300)}$,${[300,400)}$,${[400,500)}$,${[500,600)}$,${[600,700)}$},
                    xticklabel style={
                            font=\scriptsize,
                        },
                ]
            \addplot table [x=bin, y=train,col sep=comma] {figures/02_depth_data.dat};
            \addplot table [x=bin, y=val,col sep=comma] {figures/02_depth_data.dat};
            \addplot table [x=bin, y=test,col sep=comma] {figures/02_depth_data.dat};
            \legend{Training, Validation, Test}

        \end{axis}

    \end{tikzpicture}
    \caption{Distance distribution for all objects within \emph{train}, \emph{val}, and \emph{test} training set. \label{fig:depthdist}}
\end{figure}
"""

CLASS_TEX_BODY = r"""\begin{figure}[t]
    \centering
    \begin{tikzpicture}

        \definecolor{color0}{rgb}{0.12156862745098,0.466666666666667,0.705882352941177}
        \definecolor{color1}{rgb}{1,0.498039215686275,0.0549019607843137}
        \definecolor{color2}{rgb}{0.172549019607843,0.627450980392157,0.172549019607843}

        \begin{axis}[
                ybar interval,
                ymode=log,log origin=infty,
                height=\figheight,
                legend style={fill opacity=0.8, draw opacity=1, text opacity=1, draw=white!80!black, nodes={scale=0.75, transform shape}},
                tick pos=left,
                width=0.98\textwidth,
                x grid style={white!69.0196078431373!black},
                xmin=-0.2,
                xmax=6.2,
                ymin=0.1,ymax=100,
                xtick style={color=black},
                y grid style={white!69.0196078431373!black},
                ylabel={Relative Occurrence [\si{\percent}]},
                ytick style={color=black},
                xtick = {0,1,2,3,4,5,6},
                xticklabels = {@CLASSES@},
                legend style={at={(0.615,0.8)},anchor=west}
            ]
            \addplot table [y=train,col sep=comma] {figures/01_class_data.dat};
            \addplot table [y=val,col sep=comma] {figures/01_class_data.dat};
            \addplot table [y=test,col sep=comma] {figures/01_class_data.dat};
            \legend{Training, Validation, Test}

        \end{axis}

    \end{tikzpicture}
    \caption{Class distribution for all objects within \emph{train}, \emph{val}, and \emph{test} training set, log-scaled to improve visibility. \label{fig:classdist}}
\end{figure}
"""


def depth_ymax(dist: Mapping[str, np.ndarray]) -> int:
    """The paper's 30 % axis, raised to the next multiple of 10 when a bar would be cut off."""
    top = max((float(np.max(v)) for v in dist.values() if len(v)), default=0.0)
    return max(30, int(math.ceil(top / 10.0)) * 10)


def write_depth_tex(path: str | Path, dist: Mapping[str, np.ndarray]) -> None:
    text = TEX_HEADER.format(dat=DEPTH_DAT) + DEPTH_TEX_BODY.replace("@YMAX@", str(depth_ymax(dist)))
    write_text_atomic(path, text)


def write_class_tex(path: str | Path) -> None:
    text = TEX_HEADER.format(dat=CLASS_DAT) + CLASS_TEX_BODY.replace("@CLASSES@", ",".join(CLASSES))
    write_text_atomic(path, text)


def _grouped_bars(labels: list[str], dist: Mapping[str, np.ndarray], *, log: bool, xlabel: str | None,
                  ymin: float, ymax: float) -> Figure:
    fig = Figure(figsize=(6.4, 2.8))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    width = 0.8 / len(SPLITS)
    x = np.arange(len(labels), dtype=np.float64)
    for i, s in enumerate(SPLITS):
        values = np.asarray(dist[s], dtype=np.float64)
        if log:  # a 0 % bar has no height on a log axis; leave it out instead of drawing at -inf
            values = np.where(values > 0, values, np.nan)
        ax.bar(x + (i - 1) * width, values, width, label=LEGEND[s], color=COLOURS[s])
    if log:
        ax.set_yscale("log")
    ax.set_ylim(ymin, ymax)
    ax.set_xticks(x, labels)
    ax.tick_params(axis="x", labelsize=7)
    if xlabel:
        ax.set_xlabel(xlabel)
    ax.set_ylabel("Relative Occurrence [%]")
    ax.legend(loc="lower center", bbox_to_anchor=(0.5, 1.0), ncols=len(SPLITS), frameon=False)
    fig.tight_layout()
    return fig


def _save_png(fig: Figure, path: str | Path) -> None:
    # No "Software" text chunk: the bytes then depend on the pixels alone.
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=PNG_DPI, metadata={"Software": None})


def plot_class_png(path: str | Path, dist: Mapping[str, np.ndarray]) -> None:
    with matplotlib.rc_context(RC):
        _save_png(_grouped_bars(list(CLASSES), dist, log=True, xlabel=None, ymin=0.1, ymax=100.0), path)


def plot_depth_png(path: str | Path, dist: Mapping[str, np.ndarray]) -> None:
    with matplotlib.rc_context(RC):
        fig = _grouped_bars(list(depthbins.LABELS[: depthbins.NUM_BINS]), dist, log=False, xlabel="Distance [m]",
                            ymin=0.0, ymax=float(depth_ymax(dist)))
        _save_png(fig, path)


def write_figures(out_dir: str | Path, objects_by_split: Mapping[str, pl.DataFrame]) -> list[Path]:
    """All six figure files; returns their paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    classes, depths = class_distribution(objects_by_split), depth_distribution(objects_by_split)
    write_class_dat(out / CLASS_DAT, classes)
    write_class_tex(out / CLASS_TEX)
    plot_class_png(out / CLASS_PNG, classes)
    write_depth_dat(out / DEPTH_DAT, depths)
    write_depth_tex(out / DEPTH_TEX, depths)
    plot_depth_png(out / DEPTH_PNG, depths)
    return [out / n for n in (CLASS_DAT, CLASS_TEX, CLASS_PNG, DEPTH_DAT, DEPTH_TEX, DEPTH_PNG)]
