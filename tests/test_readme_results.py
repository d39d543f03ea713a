"""README's results are the committed run's: every table row of its "Results of the default run" section is a line
of the committed ``results/REPORT.md``, and that file is the one ``dvc.lock`` records for the ``tables`` stage (so
the README, the report and the lock can never drift apart)."""

from __future__ import annotations

import hashlib
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
SECTION = "## Results of the default run"


def _section(text: str, heading: str) -> str:
    start = text.index(heading)
    end = text.find("\n## ", start + len(heading))
    return text[start:] if end < 0 else text[start:end]


def _table_rows(markdown: str) -> list[str]:
    return [line for line in markdown.splitlines() if line.startswith("|")]


def test_the_committed_report_is_the_one_dvc_lock_records():
    lock = yaml.safe_load((ROOT / "dvc.lock").read_text())
    outs = {o["path"]: o for o in lock["stages"]["tables"]["outs"]}
    digest = hashlib.md5((ROOT / "results/REPORT.md").read_bytes()).hexdigest()
    assert digest == outs["results/REPORT.md"]["md5"], "results/REPORT.md is not the tables stage's output in dvc.lock"


def test_every_results_row_of_the_readme_is_a_line_of_the_report():
    rows = _table_rows(_section((ROOT / "README.md").read_text(encoding="utf-8"), SECTION))
    assert len(rows) >= 6, "README's results section quotes no table"
    report = set((ROOT / "results/REPORT.md").read_text(encoding="utf-8").splitlines())
    missing = [row for row in rows if row not in report]
    assert not missing, "README rows not in results/REPORT.md (regenerate README from the report):\n" + "\n".join(missing)


def test_the_checker_sees_a_drifted_row():
    readme = f"intro\n{SECTION}\n\n| a | b |\n|---|---|\n| x | 1.0 % |\n\n## Next\n| not | this |\n"
    rows = _table_rows(_section(readme, SECTION))
    assert rows == ["| a | b |", "|---|---|", "| x | 1.0 % |"]
    assert [r for r in rows if r not in {"| a | b |", "|---|---|", "| x | 1.1 % |"}] == ["| x | 1.0 % |"]
