"""The paper's three tables (results, interpolation, runtime) from the metrics and runtime JSONs, each as LaTeX in
the paper's layout (booktabs, siunitx, the same rows, \\multirow groups and [4px] gaps, best values in bold),
Markdown and CSV. A row whose variant has no metrics prints "--" (an empty cell in the CSV).

Bold follows the paper: best Fitness, best mAP and best MALE over all rows (interpolation table: best MALE);
runtime table: best inference and post-processing among the depth models (the paper does not bold the 2D-only
reference). Best is decided on the printed (rounded) value, so ties are all bold (SinFit and MaxFit in the paper).
"""

from __future__ import annotations

import csv
import io
import json
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from pipeline.interpolation import DISPLAY_NAMES

# name -> (LaTeX, Markdown suffix): how a value of each kind is printed.
UNITS = {"percent": (r"\percent", " %"), "meter": (r"\meter", " m"), "ms": (r"\milli\second", " ms")}
# The paper's rows of the interpolation table after "None (baseline)", in its order (pipeline.interpolation names).
INTERPOLATION_ROWS = ("equiangular", "parabola", "sinfit", "maxfit", "sinatanfit")


@dataclass(frozen=True)
class Cell:
    value: float | None
    kind: str                 # percent (value is a fraction) | meter | ms | int | num
    decimals: int = 1
    bold: bool = False

    @property
    def shown(self) -> float | None:
        if self.value is None:
            return None
        v = self.value * 100.0 if self.kind == "percent" else float(self.value)
        return round(v) if self.kind == "int" else round(v, self.decimals)

    def text(self) -> str:
        v = self.shown
        return "" if v is None else (str(int(v)) if self.kind == "int" else f"{v:.{self.decimals}f}")

    def latex(self) -> str:
        if self.value is None:
            return "--"
        if self.kind in UNITS:
            s = rf"\SI{{{self.text()}}}{{{UNITS[self.kind][0]}}}"
        else:
            s = rf"\num{{{self.text()}}}"
        return rf"\textbf{{{s}}}" if self.bold else s

    def markdown(self) -> str:
        if self.value is None:
            return "--"
        s = f"{int(self.shown):,}" if self.kind == "int" else self.text() + UNITS.get(self.kind, ("", ""))[1]
        return f"**{s}**" if self.bold else s


@dataclass(frozen=True)
class Row:
    labels: tuple[str, ...]        # LaTeX text of the label columns (first = group label)
    plain: tuple[str, ...]         # the same for Markdown / CSV
    cells: tuple[Cell, ...]
    source: str                    # where the numbers come from, e.g. results/metrics/sigmoid_sl1.json
    variant: str = ""


@dataclass(frozen=True)
class Table:
    name: str
    caption: str
    label: str
    header: tuple[str, ...]
    csv_header: tuple[str, ...]
    align: str
    sections: tuple[tuple[tuple[Row, ...], ...], ...]   # sections (\midrule) of groups ([4px]) of rows
    keys: str = ""                                    # which JSON keys the cells read (for REPORT.md)

    @property
    def rows(self) -> list[Row]:
        return [r for s in self.sections for g in s for r in g]


def _bold_best(table: Table, column: int, mode: str, eligible=lambda row: True) -> Table:
    shown = [r.cells[column].shown for r in table.rows if eligible(r) and r.cells[column].shown is not None]
    if not shown:
        return table
    best = max(shown) if mode == "max" else min(shown)

    def mark(row: Row) -> Row:
        c = row.cells[column]
        if eligible(row) and c.shown == best:
            cells = row.cells[:column] + (replace(c, bold=True),) + row.cells[column + 1:]
            return replace(row, cells=cells)
        return row

    sections = tuple(tuple(tuple(mark(r) for r in g) for g in s) for s in table.sections)
    return replace(table, sections=sections)


# ---------------------------------------------------------------- table 00: results

RESULTS_LAYOUT = (
    (("2D Only", (("", "", "2d_only"),)),),
    (("Direct", (("SL1", "SL1", "direct_sl1"), ("MSE", "MSE", "direct_mse"),
                 (r"berHu \cite{laina2016deeper}", "berHu", "direct_berhu"))),
     ("Inverse", (("SL1", "SL1", "inverse_sl1"), ("MSE", "MSE", "inverse_mse"))),
     ("Log", (("SL1", "SL1", "log_sl1"), ("MSE", "MSE", "log_mse"))),
     ("Sigmoid", (("SL1 (Ours)", "SL1 (Ours)", "sigmoid_sl1"), ("MSE (Ours)", "MSE (Ours)", "sigmoid_mse"))),
     ("ReLU-like", (("SL1 (Ours)", "SL1 (Ours)", "relu_sl1"), ("MSE (Ours)", "MSE (Ours)", "relu_mse")))),
    (("Classification", (("CE", "CE", "cls_ce"), ("SA/SL1 (Ours)", "SA/SL1 (Ours)", "cls_sa_sl1"),
                         ("SA/MSE (Ours)", "SA/MSE (Ours)", "cls_sa_mse"))),),
    (("Ordinal Regression", (("", "", "ordinal"),)),),
)


def _split_of(metrics: dict[str, dict]) -> str:
    splits = sorted({m.get("split") for m in metrics.values() if m.get("split")})
    return ", ".join(splits) or "test"


def results_table(metrics: dict[str, dict], metrics_dir: str = "results/metrics") -> Table:
    sections = []
    for section in RESULTS_LAYOUT:
        groups = []
        for method, rows in section:
            out = []
            for i, (loss_tex, loss, variant) in enumerate(rows):
                m = metrics.get(variant, {})
                cells = (Cell(m.get("fitness"), "percent"), Cell(m.get("map"), "percent"), Cell(m.get("male"), "meter"))
                out.append(Row((method if i == 0 else "", loss_tex), (method, loss), cells,
                               f"{metrics_dir}/{variant}.json", variant))
            groups.append(tuple(out))
        sections.append(tuple(groups))
    split = _split_of({v: metrics[v] for s in RESULTS_LAYOUT for _, rows in s for *_, v in rows if v in metrics})
    table = Table(
        name="00_results",
        caption=(rf"Experiment results obtained on the \emph{{{split}}} set. Object detection and depth estimation "
                 r"are jointly evaluated on the proposed Fitness score. 2D mAP and mean absolute localization error "
                 r"(MALE) individually evaluate object detection and depth estimation, respectively."),
        label="tab:results",
        header=("Method", "Loss function", "Fitness", "2D mAP", "MALE"),
        csv_header=("method", "loss_function", "variant", "fitness_percent", "map_percent", "male_m"),
        align="l l c c c",
        sections=tuple(sections),
        keys="fitness, map, male",
    )
    table = _bold_best(table, 0, "max")
    table = _bold_best(table, 1, "max")
    return _bold_best(table, 2, "min")


# ---------------------------------------------------------------- table 01: interpolation

def interpolation_table(metrics: dict[str, dict], variant: str = "cls_sa_sl1",
                        metrics_dir: str = "results/metrics") -> Table:
    m = metrics.get(variant, {})
    source = f"{metrics_dir}/{variant}.json"
    rows = [Row(("None (baseline)",), ("None (baseline)",), (Cell(m.get("male"), "meter"),), source, variant)]
    for name in INTERPOLATION_ROWS:
        label = DISPLAY_NAMES[name]
        value = (m.get("interpolation") or {}).get(name, {}).get("male")
        rows.append(Row((label,), (label,), (Cell(value, "meter"),), source, f"{variant}+{name}"))
    table = Table(
        name="01_results_interpolation",
        caption=("Results of the different bin interpolation functions evaluated on mean absolute localization "
                 "error (MALE)."),
        label="tab:interpolation",
        header=("Function", "MALE"),
        csv_header=("function", "variant", "male_m"),
        align="l c",
        sections=((tuple(rows),),),
        keys="male (baseline), interpolation.<function>.male",
    )
    return _bold_best(table, 0, "min")


# ---------------------------------------------------------------- table 02: runtime

RUNTIME_LAYOUT = (
    (("2D Only", "2d_only"),),
    (("Sigmoid \\& Smooth L1", "sigmoid_sl1"), ("SA/SL1", "cls_sa_sl1"), ("SA/SL1 \\& SinFit", "cls_sa_sl1_sinfit"),
     ("Ordinal Regression", "ordinal")),
)


def _describe_runtime(runtime: dict[str, dict]) -> str:
    """Input size, precision, device and GFLOPs convention as recorded by the benchmark (all runs agree or are
    listed)."""
    def values(key: str, fmt=str) -> str:
        found = sorted({fmt(r[key]) for r in runtime.values() if r.get(key) is not None})
        return "; ".join(found) or "unknown"

    def size(v) -> str:
        h, w = (v, v) if isinstance(v, (int, float)) else (list(v) * 2)[:2]
        return rf"${int(h)} \times {int(w)}$ px"

    esc = lambda key: latex_escape(values(key))  # noqa: E731
    return (rf"Results measured with {values('input_size', size)} image resolution, batch size 1 and "
            rf"{esc('precision')} using PyTorch on {esc('device')}. GFLOPs: {esc('gflops_convention')}.")


def _gflops_decimals(runtime: dict[str, dict]) -> int:
    vals = [r["gflops"] for r in runtime.values() if r.get("gflops") is not None]
    return 1 if vals and min(vals) >= 10 else 2


def runtime_table(runtime: dict[str, dict], runtime_dir: str = "results/runtime",
                  layout=RUNTIME_LAYOUT) -> Table:
    dec = _gflops_decimals(runtime)
    sections = []
    for section in layout:
        rows = []
        for label, stem in section:
            r = runtime.get(stem, {})
            cells = (Cell(r.get("parameters"), "int"), Cell(r.get("gflops"), "num", dec),
                     Cell(r.get("inference_ms"), "ms"), Cell(r.get("postprocess_ms"), "ms"))
            rows.append(Row((label,), (label.replace("\\&", "&"),), cells, f"{runtime_dir}/{stem}.json", stem))
        sections.append((tuple(rows),))
    table = Table(
        name="02_performance",
        caption=("Inference benchmark results on representative models for regression, classification, "
                 "classification with bin interpolation, and ordinal regression. " + _describe_runtime(runtime)),
        label="tab:performance",
        header=("Method", "Parameters", "GFLOPs", "Inference", "Postprocessing"),
        csv_header=("method", "variant", "parameters", "gflops", "inference_ms", "postprocess_ms"),
        align="l c c c c",
        sections=tuple(sections),
        keys="parameters, gflops, inference_ms, postprocess_ms",
    )
    depth_model = lambda row: row.variant != "2d_only"  # noqa: E731
    table = _bold_best(table, 2, "min", depth_model)
    return _bold_best(table, 3, "min", depth_model)


# ---------------------------------------------------------------- rendering

def _latex_label(text: str, span: int, n_labels: int) -> str:
    """The group label: a \\multirow over the group when there is a second label column to group."""
    return rf"\multirow{{{span}}}{{*}}{{{text}}}" if n_labels > 1 and span > 1 and text else text


_LATEX_SPECIALS = {"&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#", "_": r"\_", "{": r"\{", "}": r"\}",
                   "~": r"\textasciitilde{}", "^": r"\textasciicircum{}", "\\": r"\textbackslash{}"}


def latex_escape(text: str) -> str:
    return "".join(_LATEX_SPECIALS.get(ch, ch) for ch in text)


def to_latex(table: Table) -> str:
    n_labels = len(table.rows[0].labels)
    lines: list[list[str]] = [[rf"\textbf{{{h}}}" for h in table.header]]
    ends = [r" \\ \midrule"]
    for si, section in enumerate(table.sections):
        for gi, group in enumerate(section):
            for ri, row in enumerate(group):
                labels = list(row.labels)
                if ri == 0:
                    labels[0] = _latex_label(labels[0], len(group), n_labels)
                lines.append(labels + [c.latex() for c in row.cells])
                last_row = ri == len(group) - 1
                if not last_row:
                    ends.append(r" \\")
                elif gi < len(section) - 1:
                    ends.append(r" \\ [4px]")
                elif si < len(table.sections) - 1:
                    ends.append(r" \\ \midrule")
                else:
                    ends.append(r" \\ \bottomrule")
    assert all(len(cells) == len(table.header) for cells in lines) and n_labels >= 1
    widths = [max(len(cells[i]) for cells in lines) for i in range(len(table.header))]
    body = [" " * 8 + " & ".join(c.ljust(w) for c, w in zip(cells, widths)).rstrip() + end
            for cells, end in zip(lines, ends)]
    return "\n".join([
        r"\begin{table}[t]",
        r"    \centering",
        rf"    \caption{{{table.caption} \label{{{table.label}}}}}",
        rf"    \begin{{tabular}}{{{table.align}}}",
        r"        \toprule",
        *body,
        r"    \end{tabular}",
        r"\end{table}",
        "",
    ])


def to_markdown(table: Table) -> str:
    n_labels = len(table.rows[0].labels)
    aligns = [":---" if a == "l" else ":---:" for a in table.align.split()]
    lines = ["| " + " | ".join(table.header) + " |", "| " + " | ".join(aligns) + " |"]
    for section in table.sections:
        for group in section:
            for ri, row in enumerate(group):
                labels = list(row.plain)
                if n_labels > 1 and ri > 0:
                    labels[0] = ""          # the Markdown stand-in for \multirow
                lines.append("| " + " | ".join(labels + [c.markdown() for c in row.cells]) + " |")
    return "\n".join(lines) + "\n"


def to_csv(table: Table) -> str:
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(table.csv_header)
    for row in table.rows:
        labels = list(row.plain)
        writer.writerow(labels + [row.variant] + [c.text() for c in row.cells])
    return buf.getvalue()


def write_table(table: Table, out_dir: str | Path) -> list[Path]:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for ext, text in (("tex", to_latex(table)), ("md", to_markdown(table)), ("csv", to_csv(table))):
        p = out / f"{table.name}.{ext}"
        p.write_text(text, encoding="utf-8")
        paths.append(p)
    return paths


# ---------------------------------------------------------------- inputs

def load_json_dir(path: str | Path) -> dict[str, dict[str, Any]]:
    """Every ``<name>.json`` of a folder by name (sorted); a missing folder is empty (rows print "--")."""
    folder = Path(path)
    if not folder.is_dir():
        return {}
    return {p.stem: json.loads(p.read_text(encoding="utf-8")) for p in sorted(folder.glob("*.json"))}


@dataclass(frozen=True)
class TableInputs:
    metrics: dict[str, dict] = field(default_factory=dict)
    runtime: dict[str, dict] = field(default_factory=dict)
    metrics_dir: str = "results/metrics"
    runtime_dir: str = "results/runtime"
    interpolation_variant: str = "cls_sa_sl1"
    sinfit_runtime: str = "cls_sa_sl1_sinfit"


def build_tables(inputs: TableInputs) -> list[Table]:
    layout = (RUNTIME_LAYOUT[0], tuple((label, inputs.sinfit_runtime if stem == "cls_sa_sl1_sinfit" else stem)
                                       for label, stem in RUNTIME_LAYOUT[1]))
    return [
        results_table(inputs.metrics, inputs.metrics_dir),
        interpolation_table(inputs.metrics, inputs.interpolation_variant, inputs.metrics_dir),
        runtime_table(inputs.runtime, inputs.runtime_dir, layout),
    ]
