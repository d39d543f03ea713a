"""Reporting: the paper's tables, REPORT.md, RUNTIME.md, the datasheet and its figures, claims and comparisons
(stages ``histograms``, ``tables`` and ``runtime_table``); it reads what the metrics, curation and training stages
wrote, and nothing below imports it.

- Tables: ``table`` (the Cell/Row/Table model and the bold rule), ``render`` (LaTeX, Markdown, CSV),
  ``paper_tables`` (tables 00 and 01, ``build_tables``), ``runtime_table`` (table 02 and RUNTIME.md: its rows, its
  runtime JSONs, the runtime claims; measured, so apart from REPORT.md), ``config`` (the ``tables`` params section).
- REPORT.md: ``report`` (one function per section), ``report_blocks`` (their Markdown blocks), ``inputs`` (what the
  ``tables`` stage reads), ``claims`` and ``claims.yaml``, ``comparisons``, ``seeds``, ``curves``, ``per_range``.
- The ``histograms`` stage: ``figures`` (the paper's figures 1 and 2) and ``datasheet``.
"""
