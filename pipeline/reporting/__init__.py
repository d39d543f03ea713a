"""Reporting: the paper's tables, REPORT.md, RUNTIME.md, the datasheet and its figures, claims and comparisons
(stages ``histograms``, ``tables`` and ``runtime``); it reads what the metrics, curation and training stages
wrote, and nothing below imports it.

- Tables: ``table`` (the Cell/Row/Table model and the bold rule), ``render`` (LaTeX, Markdown, CSV),
  ``paper_tables`` (tables 00 and 01, ``build_tables``), ``runtime_table`` (table 02 and RUNTIME.md: its rows, its
  runtime JSONs, the runtime claims; measured, so apart from REPORT.md), ``tables_config`` (the ``tables`` params).
- REPORT.md: ``report`` (one function per section), ``result_blocks`` (the results sections' Markdown blocks),
  ``acceptance`` (the acceptance section), ``inputs`` (what the ``tables`` stage reads), ``over_seeds`` (every
  variant x seed's metrics, their means, intervals and paired differences), ``seed_variance``, ``agreement``,
  ``claims`` and ``claims.yaml``, ``comparisons``, ``training_curves`` (the dvclive curves read back),
  ``learning_figure``, ``per_range``.
- The ``histograms`` stage: ``figures`` (the paper's figures 1 and 2) and ``datasheet``.
"""
