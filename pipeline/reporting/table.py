"""The table model every report table is built on: a ``Cell`` (one value, its unit, its 95 % interval), a ``Row``
(labels, cells and the file the numbers came from) and a ``Table`` (sections of groups of rows), plus the bold rule.

Bold (``bold_best``): the best printed (rounded) value of a column. Where the resamples of the rows are known
(``results/bootstrap``), the best is bold only when it is distinguishable from the runner-up: the paired
difference's 95 % interval excludes 0 (a tie is never distinguishable). Without them (the runtime table, or tables
fed the paper's numbers) the paper's rule: ties are all bold (SinFit and MaxFit in the paper).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

# name -> (LaTeX, Markdown suffix): how a value of each kind is printed.
UNITS = {"percent": (r"\percent", " %"), "meter": (r"\meter", " m"), "ms": (r"\milli\second", " ms")}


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
    subject: str = ""              # whose resamples (pipeline.reporting.claims): the variant, or
                                   # <variant>@<interpolation>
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
    markdown_header: tuple[str, ...] | None = None    # Markdown's column names where they say more than LaTeX's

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


def bold_best(table: Table, column: int, mode: str, eligible=lambda row: True, distinct=None) -> Table:
    """The ``column``'s best value (``mode`` max or min) among the ``eligible`` rows in bold.

    ``distinct(best_row, runner_up_row)``: True/False when the paired resamples decide, None when unknown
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
