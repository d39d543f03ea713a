"""A ``Table`` written out: LaTeX in the paper's layout (booktabs, siunitx, \\multirow groups and [4px] gaps),
Markdown and CSV. A cell without a value prints "--" (an empty cell in the CSV).

Intervals: Markdown and CSV carry each value's 95 % flight-bootstrap interval; the LaTeX keeps the paper's exact
layout, and ``to_latex(table, pm=True)`` writes the ``\\pm`` half-width (half the interval's width) inside each
``\\SI``.
"""

from __future__ import annotations

import csv
import io
from pathlib import Path

from pipeline.core.atomic import write_text_atomic
from pipeline.core import markdown
from pipeline.reporting.table import Table

_LATEX_SPECIALS = {"&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#", "_": r"\_", "{": r"\{", "}": r"\}",
                   "~": r"\textasciitilde{}", "^": r"\textasciicircum{}", "\\": r"\textbackslash{}"}


def latex_escape(text: str) -> str:
    return "".join(_LATEX_SPECIALS.get(ch, ch) for ch in text)


def plain_text(latex: str) -> str:
    """A label built by ``latex_escape`` (or the paper's, which escape only ``&``) as Markdown/CSV text."""
    for ch, escaped in sorted(_LATEX_SPECIALS.items(), key=lambda kv: -len(kv[1])):
        latex = latex.replace(escaped, ch)
    return latex


def _latex_label(text: str, span: int, n_labels: int) -> str:
    """The group label: a \\multirow over the group when there is a second label column to group."""
    return rf"\multirow{{{span}}}{{*}}{{{text}}}" if n_labels > 1 and span > 1 and text else text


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
    rows = []
    for section in table.sections:
        for group in section:
            for ri, row in enumerate(group):
                labels = list(row.plain)
                if n_labels > 1 and ri > 0:
                    labels[0] = ""          # the Markdown stand-in for \multirow
                rows.append(labels + [c.markdown() for c in row.cells])
    return "\n".join(markdown.table(table.markdown_header or table.header, rows, table.align)) + "\n"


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
        write_text_atomic(p, text)
        paths.append(p)
    return paths
