"""Mean entropy of the bin probabilities: the formula, which detections it is computed on, the metrics JSON key,
and the table beside table 01 (Markdown + CSV, no LaTeX)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.depthbins import NUM_CLASSES
from pipeline.metrics.entropy import mean_entropy, row_entropy
from pipeline.metrics.evaluate import evaluate
from pipeline.reporting.paper_tables import TableInputs, build_tables
from pipeline.reporting.render import to_csv, to_markdown, write_table
from pipeline.reporting.report import ReportInputs, render_report
from tests.metrics_helpers import make_gt, make_predictions

LN_K = math.log(NUM_CLASSES)


def test_row_entropy_uniform_one_hot_and_two_bins():
    p = np.array([np.full(8, 1 / 8), np.eye(8)[3], [0, 0.5, 0.5, 0, 0, 0, 0, 0]])
    assert row_entropy(p) == pytest.approx([LN_K, 0.0, math.log(2)])
    m = mean_entropy(p)
    assert m["nats"] == pytest.approx((LN_K + math.log(2)) / 3)
    assert m["fraction"] == pytest.approx(m["nats"] / LN_K) and m["n"] == 3


def test_mean_entropy_without_rows_is_none():
    assert mean_entropy(np.zeros((0, 8))) == {"nats": None, "fraction": None, "n": 0}


def test_evaluate_takes_the_entropy_on_males_detections():
    # truth 0 has a range and is found (uniform probs); truth 1 has no range (one-hot, left out); a false
    # positive (two-bin probs) is left out too: only the uniform row counts.
    gt = make_gt([(0, "Airplane", 10, 10, 20, 20, 150.0), (1, "Bird", 100, 100, 10, 10, None)], 2)
    uniform, one_hot, two = [1 / 8] * 8, list(np.eye(8)[2]), [0.5, 0.5] + [0.0] * 6
    table = make_predictions(gt, [(0, "Airplane", 10, 10, 20, 20, 0.9, 150.0, uniform),
                                  (1, "Bird", 100, 100, 10, 10, 0.8, 250.0, one_hot),
                                  (1, "Drone", 300, 300, 10, 10, 0.7, 50.0, two)])
    s = evaluate(table, gt, has_depth=True)
    assert s["male_pairs"] == 1
    assert s["bin_entropy"] == pytest.approx(LN_K, abs=1e-6)
    assert s["bin_entropy_fraction"] == pytest.approx(1.0, abs=1e-6)


def test_regression_predictions_have_no_entropy():
    gt = make_gt([(0, "Airplane", 10, 10, 20, 20, 150.0)], 1)
    s = evaluate(make_predictions(gt, [(0, "Airplane", 10, 10, 20, 20, 0.9, 140.0)]), gt, has_depth=True)
    assert s["bin_entropy"] is None and s["bin_entropy_fraction"] is None


def _inputs(metrics):
    return TableInputs(metrics=metrics)


def test_entropy_table_beside_table_01(tmp_path):
    metrics = {"cls_sa_sl1": {"male": 120.0, "bin_entropy": 0.0123, "bin_entropy_fraction": 0.0059},
               "cls_ce": {"male": 50.0, "bin_entropy": 1.5, "bin_entropy_fraction": 1.5 / LN_K}}
    tables = build_tables(_inputs(metrics))
    interp = tables[1]
    assert interp.name == "01_results_interpolation" and interp.companion.name == "01_bin_entropy"
    md = to_markdown(interp.companion)
    assert "| SA/SL1 | 0.012 | 0.6 % |" in md and "| CE | 1.500 | 72.1 % |" in md and "| Ordinal | -- | -- |" in md
    assert to_csv(interp.companion).splitlines()[:3] == [
        "model,variant,entropy_nats,entropy_share_of_ln_k_percent", "CE,cls_ce,1.500,72.1", "SA/SL1,cls_sa_sl1,0.012,0.6"]
    written = sorted(p.name for p in write_table(interp, tmp_path))
    assert written == ["01_bin_entropy.csv", "01_bin_entropy.md", "01_results_interpolation.csv",
                       "01_results_interpolation.md", "01_results_interpolation.tex"]   # no LaTeX of it
    assert "entropy" not in (tmp_path / "01_results_interpolation.tex").read_text()
    report = render_report(ReportInputs(tables=tables, metrics=metrics, params={}))
    assert md in report and report.index("Table 2: bin interpolation") < report.index("Mean entropy of the bin")


def test_the_report_names_no_latex_file_for_the_entropy_table():
    from pipeline.reporting.result_blocks import sources_line
    from pipeline.reporting.paper_tables import bin_entropy_table

    table = bin_entropy_table({"cls_ce": {"bin_entropy": 1.0, "bin_entropy_fraction": 0.48}})
    assert ".tex" not in sources_line(table, latex=False) and "01_bin_entropy.tex" in sources_line(table)
