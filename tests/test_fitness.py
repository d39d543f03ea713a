"""Matching against pycocotools' own matches; the Fitness score on hand-made cases computed by hand."""

from __future__ import annotations

import contextlib
import io

import numpy as np
import pytest
from pycocotools.cocoeval import COCOeval

from pipeline.aot.classes import CLASSES
from pipeline.core.errors import AOTFormatError
from pipeline.metrics.coco import detections_coco, gt_coco
from pipeline.metrics.detections import detections_from_table
from pipeline.metrics.evaluate import evaluate
from pipeline.metrics.fitness import TC_GRID, kept_from
from pipeline.metrics.matching import IOU_THRESHOLDS, match, pair_iou
from tests.metrics_helpers import make_gt, make_predictions, random_case

C = len(CLASSES)


def our_matches(gt, det):
    return match(gt.obj_frame * C + gt.labels, gt.boxes, det.frame * C + det.labels, det.boxes, det.scores)


@pytest.mark.parametrize("seed", [0, 5])
def test_matching_equals_pycocotools_dtmatches(seed):
    gt, dets = random_case(np.random.default_rng(seed), n_frames=40)
    det = detections_from_table(make_predictions(gt, dets), gt)
    ours = our_matches(gt, det)
    cocogt = gt_coco(gt)
    ev = COCOeval(cocogt, detections_coco(cocogt.dataset, det), iouType="bbox")
    ev.params.areaRng, ev.params.areaRngLbl = [ev.params.areaRng[0]], ["all"]
    with contextlib.redirect_stdout(io.StringIO()):
        ev.evaluate()
    checked = 0
    for e in ev.evalImgs:
        if e is None:
            continue
        for j, dt_id in enumerate(e["dtIds"]):
            coco_gt_ids = e["dtMatches"][:, j].astype(np.int64)          # annotation ids, 0 = unmatched
            np.testing.assert_array_equal(ours[dt_id - 1] + 1, coco_gt_ids)
            checked += 1
    assert checked == len(det) > 50
    assert (ours[:, 0] >= 0).any() and (ours[:, -1] < 0).any()


def test_matching_is_greedy_by_score_and_prefers_highest_iou():
    gt_boxes = np.array([[0, 0, 10, 10], [2, 0, 10, 10]], np.float64)
    det_boxes = np.array([[1, 0, 10, 10], [0, 0, 10, 10]], np.float64)   # both overlap both ground truths
    m = match(np.zeros(2, np.int64), gt_boxes, np.zeros(2, np.int64), det_boxes, np.array([0.4, 0.9]))
    # The 0.9 detection goes first and takes gt 0 (IoU 1); the 0.4 one gets gt 1 (IoU 9/11 = 0.818).
    assert m[1].tolist() == [0] * 10
    assert m[0].tolist() == [1] * 7 + [-1] * 3
    assert pair_iou(det_boxes[:1], gt_boxes[1:])[0] == pytest.approx(9 / 11)


def test_kept_from_threshold_is_inclusive():
    assert kept_from(np.array([0.0, 0.07, 0.075, 1.0])).tolist() == [1, 8, 8, 101]


def _hand_case():
    gt = make_gt([
        (0, "Airplane", 10, 10, 20, 20, 150.0),
        (0, "Bird", 100, 100, 10, 10, None),
        (1, "Airplane", 50, 50, 30, 30, 450.0),
    ], n_frames=2)
    preds = make_predictions(gt, [
        (0, "Airplane", 10, 10, 20, 20, 0.8, 160.0),     # TP, right bin
        (0, "Airplane", 300, 300, 20, 20, 0.3, 100.0),   # FP
        (0, "Bird", 102, 100, 10, 10, 0.6, 50.0),        # IoU 8/12: TP up to t_IoU 0.65; no range
        (1, "Airplane", 50, 50, 30, 30, 0.9, 250.0),     # TP, bin 2 for a true bin 4
    ])
    return gt, preds


def test_fitness_hand_case():
    gt, preds = _hand_case()
    res = evaluate(preds, gt, with_map=False)
    grid = np.array(res["grid"]["f1_comb"], dtype=float)
    hm = lambda a, b: 2 * a * b / (a + b)  # noqa: E731
    # t_c 0, t_IoU .5: Airplane TP 2 FP 1 -> 4/5, Bird 1 -> 0.9; depth bins 1: F1 1, 2: FP, 4: FN -> 1/3.
    assert grid[0, 0] == pytest.approx(hm(0.9, 1 / 3), abs=1e-6)
    assert res["grid"]["mf1_od"][0][0] == pytest.approx(0.9, abs=1e-6)
    # t_c .31 drops the FP: OD 1, DE 1/3 -> 0.5, the maximum.
    assert grid[31, 0] == pytest.approx(0.5, abs=1e-6)
    # t_IoU .70 loses the Bird: OD 0.5.
    assert grid[31, 4] == pytest.approx(hm(0.5, 1 / 3), abs=1e-6)
    # t_c .81: only the wrong-bin Airplane is left: DE 0.
    assert grid[81, 0] == 0.0 and grid[100, 0] == 0.0
    assert res["fitness"] == pytest.approx(0.5, abs=1e-6)
    assert (res["t_c"], res["t_iou"]) == (0.31, 0.5)   # ties: lowest t_c, then lowest t_IoU
    assert res["mf1_od"] == pytest.approx(1.0) and res["mf1_de"] == pytest.approx(1 / 3, abs=1e-6)


def test_perfect_detector_scores_one():
    objects = [(0, "Airplane", 10, 10, 20, 20, 150.0), (0, "Helicopter", 200, 40, 30, 12, 640.0),
               (1, "Bird", 5, 5, 6, 6, None), (2, "Drone", 60, 60, 6, 6, 50.0)]
    gt = make_gt(objects, n_frames=4)
    preds = make_predictions(gt, [(f, c, x, y, w, h, 0.9, r if r else 300.0) for f, c, x, y, w, h, r in objects])
    res = evaluate(preds, gt, with_map=False)
    assert res["fitness"] == 1.0 and res["mf1_od"] == 1.0 and res["mf1_de"] == 1.0
    assert res["male"] < 50.0


def test_no_detections_score_zero():
    gt = make_gt([(0, "Airplane", 10, 10, 20, 20, 150.0)], n_frames=2)
    res = evaluate(make_predictions(gt, []), gt, with_map=False, has_depth=True)
    assert res["fitness"] == 0.0 and res["male"] is None
    assert evaluate(make_predictions(gt, []), gt, with_map=False, has_depth=False)["fitness"] is None
    # an empty table says nothing about depth: without the registry's word it is refused, never guessed
    with pytest.raises(AOTFormatError, match="no detections"):
        evaluate(make_predictions(gt, []), gt, with_map=False)


def test_every_depth_one_bin_off_gives_zero_depth_f1():
    objects = [(f, "Airplane", 10 + f, 10, 20, 20, 50.0 + 100 * (f % 7)) for f in range(14)]
    gt = make_gt(objects, n_frames=14)
    preds = make_predictions(gt, [(f, c, x, y, w, h, 0.9, r + 100.0) for f, c, x, y, w, h, r in objects])
    res = evaluate(preds, gt, with_map=False)
    assert np.nanmax(np.array(res["grid"]["mf1_de"], dtype=float)) == 0.0
    assert res["fitness"] == 0.0
    assert res["grid"]["mf1_od"][0][0] == 1.0


def test_class_only_in_predictions_counts_until_dropped():
    gt = make_gt([(0, "Airplane", 10, 10, 20, 20, 150.0)], n_frames=1)
    preds = make_predictions(gt, [(0, "Airplane", 10, 10, 20, 20, 0.9, 150.0),
                                  (0, "Drone", 300, 300, 9, 9, 0.2, 150.0)])
    res = evaluate(preds, gt, with_map=False)
    assert res["grid"]["mf1_od"][0][0] == pytest.approx(0.5)    # Drone present (all FP): F1 0
    assert res["fitness"] == 1.0 and res["t_c"] == 0.21


def test_two_d_only_model_has_no_fitness():
    gt = make_gt([(0, "Airplane", 10, 10, 20, 20, 150.0)], n_frames=1)
    res = evaluate(make_predictions(gt, [(0, "Airplane", 10, 10, 20, 20, 0.9, None)]), gt)
    assert res["fitness"] is None and res["male"] is None and res["t_c"] is None
    assert res["map"] == pytest.approx(1.0, abs=1e-12)
    assert res["grid"]["mf1_od"][0][0] == 1.0


def test_grid_shape():
    gt, preds = _hand_case()
    res = evaluate(preds, gt, with_map=False)
    assert res["grid"]["t_c"] == [round(v, 2) for v in TC_GRID] and len(res["grid"]["t_iou"]) == 10
    assert np.array(res["grid"]["f1_comb"]).shape == (101, 10)
    assert res["grid"]["t_iou"] == [round(v, 2) for v in IOU_THRESHOLDS]


def _brute_force_point(gt, det, t_c, t_iou):
    """One operating point the slow way: drop low scores, re-match, count per class and per depth bin."""
    from pipeline.depthbins import NUM_BINS, bin_index

    keep = det.scores >= t_c
    m = match(gt.obj_frame * C + gt.labels, gt.boxes, (det.frame * C + det.labels)[keep], det.boxes[keep],
              det.scores[keep], np.array([t_iou]))[:, 0]
    labels = det.labels[keep]
    f1s = []
    for c in range(C):
        tp = int(((labels == c) & (m >= 0)).sum())
        fp = int(((labels == c) & (m < 0)).sum())
        fn = int((gt.labels == c).sum()) - tp
        if tp + fp + fn:
            f1s.append(2 * tp / (2 * tp + fp + fn))
    od = float(np.mean(f1s)) if f1s else 0.0
    matched = m >= 0
    true = bin_index(gt.range_m[m[matched]])
    pred = bin_index(det.depth_m[keep][matched])
    pred, true = pred[true >= 0], true[true >= 0]
    f1s = []
    for b in range(NUM_BINS):
        tp = int(((true == b) & (pred == b)).sum())
        fp = int(((pred == b) & (true != b)).sum())
        fn = int(((true == b) & (pred != b)).sum())
        if tp + fp + fn:
            f1s.append(2 * tp / (2 * tp + fp + fn))
    de = float(np.mean(f1s)) if f1s else 0.0
    return od, de


@pytest.mark.parametrize("seed", [11, 12])
def test_vectorised_grid_equals_brute_force(seed):
    gt, dets = random_case(np.random.default_rng(seed), n_frames=40)
    preds = make_predictions(gt, dets)
    det = detections_from_table(preds, gt)
    res = evaluate(preds, gt, with_map=False)
    for k in (0, 17, 50, 73, 99):
        for t in (0, 3, 9):
            od, de = _brute_force_point(gt, det, TC_GRID[k], IOU_THRESHOLDS[t])
            assert res["grid"]["mf1_od"][k][t] == pytest.approx(od, abs=1e-6)
            assert res["grid"]["mf1_de"][k][t] == pytest.approx(de, abs=1e-6)
