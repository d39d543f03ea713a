"""Reporting: the paper's tables, REPORT.md, the datasheet and its figures, claims and comparisons (stages
``histograms`` and ``tables``); it reads what the metrics, curation and training stages wrote, and nothing below
imports it.

- Tables: ``table`` (the Cell/Row/Table model and the bold rule), ``render`` (LaTeX, Markdown, CSV),
  ``paper_tables`` (tables 00 and 01, ``build_tables``), ``runtime_table`` (table 02: its rows, its runtime JSONs),
  ``config`` (the ``tables`` params section).
- REPORT.md: ``report`` (one function per section), ``report_blocks`` (their Markdown blocks), ``inputs`` (what the
  ``tables`` stage reads), ``claims`` and ``claims.yaml``, ``comparisons``, ``seeds``, ``curves``, ``per_range``.
- The ``histograms`` stage: ``figures`` (the paper's figures 1 and 2) and ``datasheet``.
"""
