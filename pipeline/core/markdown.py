"""Markdown tables, written one way everywhere (REPORT.md, RUNTIME.md, the datasheet, the dataset card, the
suspects page): ``| a | b |``, an alignment rule ``| :--- | :---: | ---: |``, one line per row."""

from __future__ import annotations

from collections.abc import Iterable, Sequence

RULES = {"l": ":---", "c": ":---:", "r": "---:"}


def table(header: Sequence[object], rows: Iterable[Sequence[object]], align: str = "l") -> list[str]:
    """The table's lines. ``align``: one letter per column (l left, c centre, r right, space-separated or not), or
    one letter for every column. Cells are written with ``str``; a cell must not hold a ``|``."""
    letters = align.replace(" ", "")
    letters = letters * len(header) if len(letters) == 1 else letters
    if len(letters) != len(header) or set(letters) - set(RULES):
        raise ValueError(f"align {align!r}: one of l, c, r per column of {list(header)}")
    lines = [_line(header), _line(RULES[a] for a in letters)]
    for row in rows:
        row = list(row)
        if len(row) != len(header):
            raise ValueError(f"row {row!r} has {len(row)} cells, the header {len(header)}")
        lines.append(_line(row))
    return lines


def _line(cells: Iterable[object]) -> str:
    return "| " + " | ".join(str(c) for c in cells) + " |"
