"""pipeline/core/markdown.py: the one Markdown table writer."""

import pytest

from pipeline.core import markdown


def test_a_table_has_its_header_rule_and_rows_aligned_per_column():
    assert markdown.table(["a", "b", "c"], [[1, "x", 2.5], ["--", "y", 0]], "lcr") == [
        "| a | b | c |", "| :--- | :---: | ---: |", "| 1 | x | 2.5 |", "| -- | y | 0 |"]
    assert markdown.table(["a", "b"], [], "l c") == ["| a | b |", "| :--- | :--- |"][:1] + ["| :--- | :---: |"]
    assert markdown.table(["a", "b"], [["1", "2"]])[1] == "| :--- | :--- |"       # one letter for every column


def test_a_row_or_an_alignment_that_does_not_fit_the_header_is_refused():
    with pytest.raises(ValueError, match="2 cells, the header 3"):
        markdown.table(["a", "b", "c"], [[1, 2]])
    with pytest.raises(ValueError, match="one of l, c, r per column"):
        markdown.table(["a", "b"], [], "lx")
    with pytest.raises(ValueError, match="one of l, c, r per column"):
        markdown.table(["a", "b"], [], "lcr")
