"""MALE at the Fitness operating point, per 100 m bin, and the depth-bin confusion, on hand-made cases."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.depthbins import LABELS
from pipeline.metrics.evaluate import evaluate
from pipeline.metrics.male import confusion_matrix, depth_pairs, male, male_per_bin
from tests.metrics_helpers import make_gt, make_predictions


def test_male_at_operating_point_hand_case():
    gt = make_gt([
        (0, "Airplane", 10, 10, 20, 20, 150.0),
        (0, "Bird", 100, 100, 10, 10, None),          # no range: never in MALE
        (1, "Airplane", 50, 50, 30, 30, 450.0),
        (1, "Helicopter", 200, 50, 30, 30, 320.0),    # missed: not in MALE
    ], n_frames=2)
    preds = make_predictions(gt, [
        (0, "Airplane", 10, 10, 20, 20, 0.8, 160.0),
        (0, "Airplane", 300, 300, 20, 20, 0.3, 100.0),   # FP: not in MALE
        (0, "Bird", 100, 100, 10, 10, 0.6, 50.0),
        (1, "Airplane", 50, 50, 30, 30, 0.9, 250.0),
    ])
    res = evaluate(preds, gt, with_map=False)
    assert res["t_c"] == 0.31
    assert res["male"] == pytest.approx((10 + 200) / 2)
    assert res["male_pairs"] == 2
    per_bin = res["male_per_bin"]
    assert per_bin["[100,200)"] == {"male": 10.0, "n": 1}
    assert per_bin["[400,500)"] == {"male": 200.0, "n": 1}
    assert per_bin["[0,100)"] == {"male": None, "n": 0}
    m = np.array(res["confusion"]["matrix"])
    assert m.sum() == 2 and m[1, 1] == 1 and m[4, 2] == 1


def test_depth_pairs_keeps_only_kept_matched_with_range():
    gt_range = np.array([100.0, np.nan, 300.0])
    depth = np.array([110.0, 20.0, 330.0, np.nan])
    scores = np.array([0.9, 0.9, 0.2, 0.9])
    matched = np.array([0, 1, 2, -1])
    true, pred = depth_pairs(gt_range, depth, scores, matched, t_c=0.5)
    assert true.tolist() == [100.0] and pred.tolist() == [110.0]
    assert male(true, pred) == 10.0
    assert male(np.zeros(0), np.zeros(0)) is None


def test_per_bin_and_confusion_include_the_overflow_bin():
    true = np.array([50.0, 60.0, 700.0, 699.0])
    pred = np.array([70.0, 160.0, 650.0, 800.0])
    per_bin = male_per_bin(true, pred)
    assert list(per_bin) == list(LABELS)
    assert per_bin["[0,100)"] == {"male": pytest.approx(60.0), "n": 2}
    assert per_bin[">=700"] == {"male": 50.0, "n": 1}
    cm = confusion_matrix(true, pred)
    assert cm[0, 0] == 1 and cm[0, 1] == 1 and cm[7, 6] == 1 and cm[6, 7] == 1 and cm.sum() == 4
