"""The paper's three tables (results, interpolation, runtime) from the metrics and runtime JSONs, each as LaTeX in
the paper's layout (booktabs, siunitx, the same rows, \\multirow groups and [4px] gaps, best values in bold),
Markdown and CSV. A row whose variant has no metrics prints "--" (an empty cell in the CSV).

Rows come from the variant registry (params.yaml ``variants``): a layout naming a variant the registry lacks is an
error, and a registered variant the paper's layout does not place gets a row of its own in a last section.
The runtime table's rows are params.yaml ``runtime.models`` (``runtime_rows``), in their order, labelled as the
paper does where it has the (variant, interpolation); a runtime JSON missing for a row, or one no row declares, is
an error naming the file.

Intervals: Markdown and CSV carry each value's 95 % flight-bootstrap interval (``results/metrics/*.json``
``<metric>_lo``/``_hi``); the LaTeX keeps the paper's exact layout, and ``to_latex(table, pm=True)`` writes the
``\\pm`` half-width (half the interval's width) inside each ``\\SI``.

Bold: the best Fitness, mAP and MALE over all rows (interpolation table: best MALE); runtime table: best inference
and post-processing among the depth models (the paper does not bold the 2D-only reference). Best is decided on
the printed (rounded) value. Where the resamples of the rows are known (``results/bootstrap``), the best is bold
only when it is distinguishable from the runner-up: the paired difference's 95 % interval excludes 0 (a tie is
never distinguishable). Without them (the runtime table, or tables fed the paper's numbers) the paper's rule:
ties are all bold (SinFit and MaxFit in the paper).
"""

from __future__ import annotations

import csv
import io
import json
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from pipeline.errors import AOTFormatError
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
    lo: float | None = None   # the 95 % interval, in the value's units (fractions for percent)
    hi: float | None = None

    @property
    def shown(self) -> float | None:
        if self.value is None:
            return None
        v = self.value * 100.0 if self.kind == "percent" else float(self.value)
        return round(v) if self.kind == "int" else round(v, self.decimals)

    def _scaled(self, v: float | None) -> float | None:
        return None if v is None else (v * 100.0 if self.kind == "percent" else float(v))

    def text(self) -> str:
        v = self.shown
        return "" if v is None else (str(int(v)) if self.kind == "int" else f"{v:.{self.decimals}f}")

    def bound(self, which: str) -> str:
        """The interval's low or high end as printed (empty without one)."""
        v = self._scaled(self.lo if which == "lo" else self.hi)
        return "" if v is None or self.value is None else f"{v:.{self.decimals}f}"

    def latex(self, pm: bool = False) -> str:
        if self.value is None:
            return "--"
        number = self.text()
        if pm and self.lo is not None and self.hi is not None:
            number += rf" \pm {(self._scaled(self.hi) - self._scaled(self.lo)) / 2:.{self.decimals}f}"
        if self.kind in UNITS:
            s = rf"\SI{{{number}}}{{{UNITS[self.kind][0]}}}"
        else:
            s = rf"\num{{{number}}}"
        return rf"\textbf{{{s}}}" if self.bold else s

    def markdown(self) -> str:
        if self.value is None:
            return "--"
        s = f"{int(self.shown):,}" if self.kind == "int" else self.text() + UNITS.get(self.kind, ("", ""))[1]
        s = f"**{s}**" if self.bold else s
        return s + (f" [{self.bound('lo')}, {self.bound('hi')}]" if self.bound("lo") else "")


@dataclass(frozen=True)
class Row:
    labels: tuple[str, ...]        # LaTeX text of the label columns (first = group label)
    plain: tuple[str, ...]         # the same for Markdown / CSV
    cells: tuple[Cell, ...]
    source: str                    # where the numbers come from, e.g. results/metrics/sigmoid_sl1.json
    variant: str = ""
    subject: str = ""              # whose resamples (pipeline.claims): the variant, or <variant>@<interpolation>
    two_d: bool = False            # table 02: the row's trained variant is 2D-only (the registry's rule)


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
    intervals: bool = False                           # CSV: a _lo and _hi column after each value column
    companion: Table | None = None                    # written beside it as <companion.name>.md/.csv, no LaTeX

    @property
    def csv_columns(self) -> list[str]:
        """``csv_header``, with ``<column>_lo``, ``<column>_hi`` after each value column when ``intervals``."""
        head = list(self.csv_header)
        n_values = len(self.header) - len(self.rows[0].labels) if self.rows else 0
        if not self.intervals or not n_values:
            return head
        return head[:-n_values] + [f"{v}{end}" for v in head[-n_values:] for end in ("", "_lo", "_hi")]

    @property
    def rows(self) -> list[Row]:
        return [r for s in self.sections for g in s for r in g]


def _bold_best(table: Table, column: int, mode: str, eligible=lambda row: True, distinct=None) -> Table:
    """``distinct(best_row, runner_up_row)``: True/False when the paired resamples decide, None when unknown
    (then the paper's rule: every row with the best printed value)."""
    rows = [r for r in table.rows if eligible(r) and r.cells[column].shown is not None]
    if not rows:
        return table
    ranked = sorted(rows, key=lambda r: r.cells[column].shown, reverse=mode == "max")
    best = ranked[0].cells[column].shown
    if distinct is not None and len(ranked) > 1:
        decided = distinct(ranked[0], ranked[1])
        if decided is not None and (not decided or ranked[1].cells[column].shown == best):
            return table          # not distinguishable from the runner-up: nothing bold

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


def check_layout(layout_variants: list[str], variants: dict[str, Any] | None, what: str) -> None:
    """A layout may only name registered variants (a renamed variant must fail, not print --)."""
    if variants is None:
        return
    unknown = [v for v in layout_variants if v not in variants]
    if unknown:
        raise AOTFormatError(f"{what} names variant(s) {unknown} that params.yaml 'variants' does not register "
                             f"(registered: {', '.join(variants)})", file="params.yaml")


def _ci_cell(m: dict, key: str, kind: str) -> Cell:
    return Cell(m.get(key), kind, lo=m.get(f"{key}_lo"), hi=m.get(f"{key}_hi"))


def results_table(metrics: dict[str, dict], metrics_dir: str = "results/metrics",
                  variants: dict[str, Any] | None = None, distinct=None) -> Table:
    """``variants``: the registry (rows for registered variants outside the paper's layout; layout checked);
    ``distinct(metric, a, b)``: whether variant a's and b's values differ distinguishably (None: unknown)."""
    layout_variants = [v for s in RESULTS_LAYOUT for _, rows in s for *_, v in rows]
    check_layout(layout_variants, variants, "the results table's layout (pipeline/tables.py)")
    extra = [v for v in (variants or {}) if v not in layout_variants]
    layout = RESULTS_LAYOUT + ((("Other", tuple((v, v, v) for v in extra)),),) if extra else RESULTS_LAYOUT
    sections = []
    for section in layout:
        groups = []
        for method, rows in section:
            out = []
            for i, (loss_tex, loss, variant) in enumerate(rows):
                m = metrics.get(variant, {})
                cells = (_ci_cell(m, "fitness", "percent"), _ci_cell(m, "map", "percent"),
                         _ci_cell(m, "male", "meter"))
                out.append(Row((method if i == 0 else "", latex_escape(loss_tex) if method == "Other" else loss_tex),
                               (method, loss), cells, f"{metrics_dir}/{variant}.json", variant, variant))
            groups.append(tuple(out))
        sections.append(tuple(groups))
    split = _split_of({v: metrics[v] for v in layout_variants + extra if v in metrics})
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
        keys="fitness, map, male (and their _lo, _hi)",
        intervals=True,
    )
    for column, (metric, mode) in enumerate((("fitness", "max"), ("map", "max"), ("male", "min"))):
        decide = None if distinct is None else (lambda a, b, metric=metric: distinct(metric, a.subject, b.subject))
        table = _bold_best(table, column, mode, distinct=decide)
    return table


# ---------------------------------------------------------------- table 01: interpolation

def interpolation_table(metrics: dict[str, dict], variant: str = "cls_sa_sl1",
                        metrics_dir: str = "results/metrics", distinct=None) -> Table:
    m = metrics.get(variant, {})
    source = f"{metrics_dir}/{variant}.json"
    rows = [Row(("None (baseline)",), ("None (baseline)",), (_ci_cell(m, "male", "meter"),), source, variant,
                variant)]
    for name in INTERPOLATION_ROWS:
        label = DISPLAY_NAMES[name]
        r = (m.get("interpolation") or {}).get(name, {})
        rows.append(Row((label,), (label,), (_ci_cell(r, "male", "meter"),), source, f"{variant}+{name}",
                        f"{variant}@{name}"))
    table = Table(
        name="01_results_interpolation",
        caption=("Results of the different bin interpolation functions evaluated on mean absolute localization "
                 "error (MALE)."),
        label="tab:interpolation",
        header=("Function", "MALE"),
        csv_header=("function", "variant", "male_m"),
        align="l c",
        sections=((tuple(rows),),),
        keys="male (baseline), interpolation.<function>.male (and their _lo, _hi)",
        intervals=True,
    )
    decide = None if distinct is None else (lambda a, b: distinct("male", a.subject, b.subject))
    return replace(_bold_best(table, 0, "min", distinct=decide), companion=bin_entropy_table(metrics, metrics_dir))


# The bin models whose probabilities the entropy table reads: the classification rows of table 00, and ordinal.
BIN_MODEL_ROWS = (("CE", "cls_ce"), ("SA/SL1", "cls_sa_sl1"), ("SA/MSE", "cls_sa_mse"), ("Ordinal", "ordinal"))


def bin_entropy_table(metrics: dict[str, dict], metrics_dir: str = "results/metrics") -> Table:
    """Mean entropy of each bin model's depth_probs (metrics ``bin_entropy``, ``bin_entropy_fraction``: on the
    detections MALE is computed on, at the Fitness operating point). Not one of the paper's tables: Markdown and
    CSV only, beside table 01, since a peaked distribution is what leaves interpolation nothing to move."""
    rows = []
    for label, variant in BIN_MODEL_ROWS:
        m = metrics.get(variant, {})
        cells = (Cell(m.get("bin_entropy"), "num", decimals=3), Cell(m.get("bin_entropy_fraction"), "percent"))
        rows.append(Row((label,), (label,), cells, f"{metrics_dir}/{variant}.json", variant, variant))
    return Table(
        name="01_bin_entropy",
        caption="Mean entropy of the bin probabilities (nats; and as a share of ln K, K = 8: 100 % is uniform).",
        label="tab:bin_entropy",
        header=("Model", "Mean entropy [nats]", "Share of ln K"),
        csv_header=("model", "variant", "entropy_nats", "entropy_share_of_ln_k_percent"),
        align="l c c",
        sections=((tuple(rows),),),
        keys="bin_entropy, bin_entropy_fraction",
    )


# ---------------------------------------------------------------- table 02: runtime

# The paper's labels of table 02's rows by (trained variant, bin interpolation); a row params.yaml
# ``runtime.models`` declares outside these is labelled by ``runtime_label``'s fallback.
RUNTIME_LABELS = {
    ("2d_only", "none"): "2D Only",
    ("sigmoid_sl1", "none"): r"Sigmoid \& Smooth L1",
    ("cls_sa_sl1", "none"): "SA/SL1",
    ("cls_sa_sl1", "sinfit"): r"SA/SL1 \& SinFit",
    ("ordinal", "none"): "Ordinal Regression",
}
RUNTIME_ROW_KEYS = ("variant", "interpolation")
# Where table 02's rows live in params.yaml (dotted: a bare module-like name string would read as an import of
# the models package to tests/test_layering.py).
RUNTIME_ROWS_PARAM = "runtime.models"


@dataclass(frozen=True)
class RuntimeRow:
    """One row of table 02: params.yaml ``runtime.models`` ``name: {variant, interpolation}``."""

    name: str               # results/runtime/<name>.json
    variant: str            # the trained variant timed
    interpolation: str      # pipeline.interpolation name ("none": the bin centre)
    two_d: bool             # the registry's 2D-only rule (pipeline.metrics.registry.is_2d_only)


def runtime_label(variant: str, interpolation: str) -> str:
    """The row's LaTeX label: the paper's where it has the (variant, interpolation), else the variant's name and
    the interpolation's display name (e.g. ``direct\\_sl1 \\& SinFit``)."""
    from pipeline.interpolation import DISPLAY_NAMES

    known = RUNTIME_LABELS.get((variant, interpolation))
    if known is not None:
        return known
    text = latex_escape(variant)
    return text if interpolation == "none" else rf"{text} \& {DISPLAY_NAMES[interpolation]}"


def runtime_rows(section: Any, variants: dict[str, Any], file: str = "params.yaml") -> tuple[RuntimeRow, ...]:
    """Table 02's rows from the params ``runtime`` section (only its ``models`` is read here; the other keys belong
    to the runtime stage), in their order, each checked: a mapping with exactly ``variant`` (registered) and
    ``interpolation`` (a pipeline.interpolation name)."""
    from pipeline.interpolation import INTERPOLATIONS
    from pipeline.metrics.registry import is_2d_only
    from pipeline.params import ParamsError

    if section is not None and not isinstance(section, dict):
        raise ParamsError(f"{file}: runtime: expected a mapping, got {section!r}")
    models = (section or {}).get(RUNTIME_ROWS_PARAM.split(".")[1])
    if not isinstance(models, dict) or not models:
        raise ParamsError(f"{file}: runtime.models: expected a mapping of table 02's rows "
                          f"(name: {{variant, interpolation}}), got {models!r}")
    rows = []
    for name, spec in models.items():
        where = f"runtime.models.{name}"
        if not isinstance(spec, dict):
            raise ParamsError(f"{file}: {where}: expected {{variant, interpolation}}, got {spec!r}")
        unknown = sorted(set(spec) - set(RUNTIME_ROW_KEYS))
        missing = [k for k in RUNTIME_ROW_KEYS if k not in spec]
        if unknown or missing:
            raise ParamsError(f"{file}: {where}: unknown key(s) {unknown}, missing key(s) {missing} "
                              f"(known: {list(RUNTIME_ROW_KEYS)})")
        variant, interpolation = spec["variant"], spec["interpolation"]
        if not isinstance(variant, str) or variant not in (variants or {}):
            raise ParamsError(f"{file}: {where}.variant: {variant!r} is not a variant of params 'variants' "
                              f"(registered: {', '.join(variants or {})})")
        if interpolation not in INTERPOLATIONS:
            raise ParamsError(f"{file}: {where}.interpolation: expected one of {list(INTERPOLATIONS)}, "
                              f"got {interpolation!r}")
        rows.append(RuntimeRow(str(name), variant, interpolation, is_2d_only(variants, variant, file=file)))
    return tuple(rows)


def check_runtime_files(rows: tuple[RuntimeRow, ...], runtime: dict[str, dict],
                        runtime_dir: str = "results/runtime") -> None:
    """Every declared row has its JSON and every JSON is a declared row (a renamed row must fail, not print --
    or vanish); a JSON's own ``name``/``variant`` must be its row's."""
    declared = {r.name: r for r in rows}
    for name in declared:
        if name not in runtime:
            raise AOTFormatError(f"no runtime measurement for table 02's row {name!r} (params.yaml runtime.models; "
                                 f"run runtime@{name})", file=f"{runtime_dir}/{name}.json")
    for name, r in runtime.items():
        if name not in declared:
            raise AOTFormatError(f"not a row of table 02: params.yaml runtime.models declares "
                                 f"{', '.join(declared)} (a renamed or removed row? delete the file)",
                                 file=f"{runtime_dir}/{name}.json")
        for key, want in (("name", name), ("variant", declared[name].variant)):
            if r.get(key) is not None and r[key] != want:
                raise AOTFormatError(f"{key} {r[key]!r}, but params.yaml runtime.models.{name} says {want!r} "
                                     f"(stale measurement: rerun runtime@{name})", file=f"{runtime_dir}/{name}.json")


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


def runtime_table(runtime: dict[str, dict], rows: tuple[RuntimeRow, ...],
                  runtime_dir: str = "results/runtime") -> Table:
    """``rows``: params.yaml ``runtime.models`` (``runtime_rows``), in their order; consecutive 2D-only rows and
    consecutive depth rows form the sections (the paper: 2D Only, then the depth models)."""
    if not rows:
        raise AOTFormatError("table 02 has no rows: params.yaml runtime.models declares none", file="params.yaml")
    dec = _gflops_decimals(runtime)
    sections: list[tuple[tuple[Row, ...], ...]] = []
    current: list[Row] = []
    for i, spec in enumerate(rows):
        if current and spec.two_d != rows[i - 1].two_d:
            sections.append((tuple(current),))
            current = []
        r = runtime.get(spec.name, {})
        label = runtime_label(spec.variant, spec.interpolation)
        cells = (Cell(r.get("parameters"), "int"), Cell(r.get("gflops"), "num", dec),
                 Cell(r.get("inference_ms"), "ms"), Cell(r.get("postprocess_ms"), "ms"))
        current.append(Row((label,), (_plain(label),), cells, f"{runtime_dir}/{spec.name}.json", spec.name,
                           two_d=spec.two_d))
    sections.append((tuple(current),))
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
    depth_model = lambda row: not row.two_d  # noqa: E731  (the registry's rule, through the row's variant)
    table = _bold_best(table, 2, "min", depth_model)
    return _bold_best(table, 3, "min", depth_model)


def _plain(latex: str) -> str:
    """A label built by ``latex_escape`` (or the paper's, which escape only ``&``) as Markdown/CSV text."""
    for ch, escaped in sorted(_LATEX_SPECIALS.items(), key=lambda kv: -len(kv[1])):
        latex = latex.replace(escaped, ch)
    return latex


# ---------------------------------------------------------------- rendering

def _latex_label(text: str, span: int, n_labels: int) -> str:
    """The group label: a \\multirow over the group when there is a second label column to group."""
    return rf"\multirow{{{span}}}{{*}}{{{text}}}" if n_labels > 1 and span > 1 and text else text


_LATEX_SPECIALS = {"&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#", "_": r"\_", "{": r"\{", "}": r"\}",
                   "~": r"\textasciitilde{}", "^": r"\textasciicircum{}", "\\": r"\textbackslash{}"}


def latex_escape(text: str) -> str:
    return "".join(_LATEX_SPECIALS.get(ch, ch) for ch in text)


def to_latex(table: Table, pm: bool = False) -> str:
    n_labels = len(table.rows[0].labels)
    lines: list[list[str]] = [[rf"\textbf{{{h}}}" for h in table.header]]
    ends = [r" \\ \midrule"]
    for si, section in enumerate(table.sections):
        for gi, group in enumerate(section):
            for ri, row in enumerate(group):
                labels = list(row.labels)
                if ri == 0:
                    labels[0] = _latex_label(labels[0], len(group), n_labels)
                lines.append(labels + [c.latex(pm) for c in row.cells])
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
    writer.writerow(table.csv_columns)
    for row in table.rows:
        labels = list(row.plain)
        cells = [x for c in row.cells for x in ((c.text(), c.bound("lo"), c.bound("hi")) if table.intervals
                                                else (c.text(),))]
        writer.writerow(labels + [row.variant] + cells)
    return buf.getvalue()


def write_table(table: Table, out_dir: str | Path, latex_intervals: bool = False) -> list[Path]:
    """``<name>.tex`` (the paper's layout), ``.md``, ``.csv``; with ``latex_intervals`` also ``<name>_pm.tex``;
    a companion table as ``<companion>.md`` and ``.csv``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = [(f"{table.name}.tex", to_latex(table)), (f"{table.name}.md", to_markdown(table)),
             (f"{table.name}.csv", to_csv(table))]
    if latex_intervals and table.intervals:
        files.append((f"{table.name}_pm.tex", to_latex(table, pm=True)))
    if table.companion is not None:       # not a paper table: no LaTeX
        c = table.companion
        files += [(f"{c.name}.md", to_markdown(c)), (f"{c.name}.csv", to_csv(c))]
    paths = []
    for name, text in files:
        p = out / name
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
    variants: dict[str, Any] | None = None        # the params.yaml registry (None: the layout is not checked)
    bootstrap: dict[str, dict] = field(default_factory=dict)   # results/bootstrap/<variant>.json
    runtime_rows: tuple[RuntimeRow, ...] = ()     # table 02's rows: params.yaml runtime.models (runtime_rows)


def distinguishable(bootstrap: dict[str, dict], metrics: dict[str, dict]):
    """``distinct(metric, a, b)`` for the bold rule: None when either has no resamples."""
    from pipeline.claims import RunResults, difference, resamples

    run = RunResults(metrics=metrics, bootstrap=bootstrap)

    def distinct(metric: str, a: str, b: str) -> bool | None:
        if resamples(run, a, metric) is None or resamples(run, b, metric) is None:
            return None
        return difference(run, a, b, metric).distinguishable

    return distinct


def build_tables(inputs: TableInputs) -> list[Table]:
    """Table 02's rows are ``inputs.runtime_rows``: a runtime JSON missing for one of them, or one that none of
    them declares, is an error naming the file."""
    if inputs.variants is not None:
        check_layout([inputs.interpolation_variant], inputs.variants, "tables.interpolation_variant")
    sinfit = [r.name for r in inputs.runtime_rows if r.interpolation == "sinfit"]
    if inputs.sinfit_runtime not in sinfit:   # the rows come from runtime.models; this name must agree with them
        raise AOTFormatError(f"tables.sinfit_runtime {inputs.sinfit_runtime!r} is not a row of runtime.models with "
                             f"interpolation sinfit ({', '.join(sinfit) or 'none'})", file="params.yaml")
    check_runtime_files(inputs.runtime_rows, inputs.runtime, inputs.runtime_dir)
    distinct = distinguishable(inputs.bootstrap, inputs.metrics) if inputs.bootstrap else None
    return [
        results_table(inputs.metrics, inputs.metrics_dir, inputs.variants, distinct),
        interpolation_table(inputs.metrics, inputs.interpolation_variant, inputs.metrics_dir, distinct),
        runtime_table(inputs.runtime, inputs.runtime_rows, inputs.runtime_dir),
    ]


@dataclass(frozen=True)
class TablesConfig:
    """The ``tables`` params section (read strictly by ``tables_config``; defaults equal params.yaml's)."""

    interpolation_variant: str = "cls_sa_sl1"
    sinfit_runtime: str = "cls_sa_sl1_sinfit"
    latex_intervals: bool = False
    seeds_record: str | None = "bench/records/seeds.json"


def tables_config(section: Any, file: str = "params.yaml") -> TablesConfig:
    from pipeline.params import config_from_section

    return config_from_section(TablesConfig, section, "tables", file=file)
