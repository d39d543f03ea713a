"""The quoted results are the committed run's: every table row of docs/RESULTS.md and of README's headline table is a line of the committed ``results/REPORT.md``, and that file is the one
``dvc.lock`` records for the ``tables`` stage (so the README, the docs, the report and the lock can never drift
apart)."""

from __future__ import annotations

import hashlib
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
SECTION = "## Results of the default run"   # docs/RESULTS.md's first section (the checker's own tests)
HEADLINE = "## Results"                     # README.md: the paper's first table only


def _section(text: str, heading: str) -> str:
    start = text.index(heading + "\n")       # the exact heading, not one it prefixes
    end = text.find("\n## ", start + len(heading))
    return text[start:] if end < 0 else text[start:end]


def _table_rows(markdown: str) -> list[str]:
    return [line for line in markdown.splitlines() if line.startswith("|")]


def _data_rows(rows: list[str]) -> list[str]:
    """Table rows without the header/separator line (``| :--- | :---: |``)."""
    return [row for row in rows if set(row) - set("|:- ")]


def _not_in_report(rows: list[str]) -> list[str]:
    report = set((ROOT / "results/REPORT.md").read_text(encoding="utf-8").splitlines())
    return [row for row in rows if row not in report]


def test_the_committed_report_is_the_one_dvc_lock_records():
    lock = yaml.safe_load((ROOT / "dvc.lock").read_text())
    outs = {o["path"]: o for o in lock["stages"]["tables"]["outs"]}
    digest = hashlib.md5((ROOT / "results/REPORT.md").read_bytes()).hexdigest()
    assert digest == outs["results/REPORT.md"]["md5"], "results/REPORT.md is not the tables stage's output in dvc.lock"


def test_every_table_row_of_the_results_page_is_a_line_of_the_report():
    rows = _table_rows((ROOT / "docs/RESULTS.md").read_text(encoding="utf-8"))
    assert len(rows) >= 6, "docs/RESULTS.md quotes no table"
    missing = _not_in_report(rows)
    assert not missing, ("docs/RESULTS.md rows not in results/REPORT.md (regenerate them from the report):\n"
                         + "\n".join(missing))


def test_every_row_of_the_readme_headline_table_is_a_line_of_the_report():
    rows = _table_rows(_section((ROOT / "README.md").read_text(encoding="utf-8"), HEADLINE))
    data = _data_rows(rows)
    assert len(data) >= 17, f"README's headline table has {len(data)} rows (header, 2D Only and 15 variants expected)"
    missing = _not_in_report(rows)
    assert not missing, ("README headline rows not in results/REPORT.md (copy them from the report):\n"
                         + "\n".join(missing))


def test_the_checker_sees_a_drifted_row():
    readme = f"intro\n{SECTION}\n\n| a | b |\n|---|---|\n| x | 1.0 % |\n\n## Next\n| not | this |\n"
    rows = _table_rows(_section(readme, SECTION))
    assert rows == ["| a | b |", "|---|---|", "| x | 1.0 % |"]
    assert _data_rows(rows) == ["| a | b |", "| x | 1.0 % |"]
    assert [r for r in rows if r not in {"| a | b |", "|---|---|", "| x | 1.1 % |"}] == ["| x | 1.0 % |"]


def test_the_headline_heading_is_not_taken_for_a_longer_one():
    text = f"{SECTION}\n| wrong |\n\n{HEADLINE}\n| right |\n"
    assert _table_rows(_section(text, HEADLINE)) == ["| right |"]
