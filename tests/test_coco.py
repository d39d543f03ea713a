"""COCO mAP: our in-memory conversion equals pycocotools' own loadRes path, and hand-computed AP."""

from __future__ import annotations

import contextlib
import io

import numpy as np
import pytest
from pycocotools.cocoeval import COCOeval

from pipeline.metrics.coco import coco_map, gt_coco, summarize
from pipeline.metrics.detections import detections_from_table
from tests.metrics_helpers import make_gt, make_predictions, random_case


def loadres_map(gt, det):
    """The reference: pycocotools' loadRes from a list of result dicts, then COCOeval.summarize's stats."""
    cocogt = gt_coco(gt)
    results = [{"image_id": int(f) + 1, "category_id": int(c) + 1, "bbox": [float(v) for v in b], "score": float(s)}
               for f, c, b, s in zip(det.frame, det.labels, det.boxes, det.scores)]
    with contextlib.redirect_stdout(io.StringIO()):
        cocodt = cocogt.loadRes(results)
        ev = COCOeval(cocogt, cocodt, iouType="bbox")
        ev.evaluate()
        ev.accumulate()
        ev.summarize()
    return ev.stats[0], ev.stats[1], summarize(ev)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_random_detections_equal_pycocotools_loadres(seed):
    gt, dets = random_case(np.random.default_rng(seed))
    det = detections_from_table(make_predictions(gt, dets), gt)
    ours = coco_map(gt, det)
    stat0, stat1, _ = loadres_map(gt, det)
    assert ours["map"] == pytest.approx(stat0, abs=1e-6)
    assert ours["map50"] == pytest.approx(stat1, abs=1e-6)
    assert 0.0 < ours["map"] < 1.0


def test_perfect_detector_scores_one_and_empty_frames_count():
    objects = [(0, "Airplane", 10, 10, 20, 20, 100.0), (1, "Bird", 50, 60, 8, 8, None)]
    gt = make_gt(objects, n_frames=3)   # frame 2 is empty
    perfect = [(f, c, x, y, w, h, 0.9, None) for f, c, x, y, w, h, _ in objects]
    res = coco_map(gt, detections_from_table(make_predictions(gt, perfect), gt))
    # pycocotools divides by (tp + fp + eps), so "1" is 1 - 2e-16.
    assert res["map"] == pytest.approx(1.0, abs=1e-12) and res["map50"] == pytest.approx(1.0, abs=1e-12)
    # A higher-scored false positive on the empty frame halves the Bird precision at recall 1.
    with_fp = perfect + [(2, "Bird", 5, 5, 8, 8, 0.95, None)]
    res = coco_map(gt, detections_from_table(make_predictions(gt, with_fp), gt))
    # Bird: precision envelope 0.5 at every recall point; Airplane: 1 -> mean 0.75.
    assert res["map"] == pytest.approx(0.75, abs=1e-12)


def test_hand_computed_ap_with_iou_threshold_dependence():
    # One Airplane, one detection with IoU 0.64 (box shifted): TP at t in {.50 .. .60}, FP above -> 3/10.
    gt = make_gt([(0, "Airplane", 0, 0, 100, 100, None)], n_frames=1)
    # Shift by 100 * (1 - x): IoU = x / (2 - x) with x = overlap fraction; x = 0.78 -> 0.6393
    det = detections_from_table(make_predictions(gt, [(0, "Airplane", 22, 0, 100, 100, 0.5, None)]), gt)
    res = coco_map(gt, det)
    assert res["map50"] == pytest.approx(1.0, abs=1e-12)
    assert res["map"] == pytest.approx(0.3, abs=1e-12)
    _, _, ref = loadres_map(gt, det)
    assert res == ref


def test_no_detections_and_no_ground_truth():
    gt = make_gt([(0, "Drone", 0, 0, 10, 10, None)], n_frames=2)
    assert coco_map(gt, detections_from_table(make_predictions(gt, []), gt)) == {"map": 0.0, "map50": 0.0}
    empty = make_gt([], n_frames=2)
    assert coco_map(empty, detections_from_table(make_predictions(empty, [(0, "Drone", 0, 0, 9, 9, .5, None)]),
                                                 empty)) == {"map": None, "map50": None}
