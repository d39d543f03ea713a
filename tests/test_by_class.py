"""What the class mean hides: AP per class (pycocotools' per-category AP), the class-agnostic mAP and the class
each truth was detected as."""

from __future__ import annotations

import contextlib
import io

import numpy as np
import pytest
from pycocotools.cocoeval import COCOeval

from pipeline.aot.classes import CLASSES
from pipeline.metrics.by_class import ap_by_class, class_agnostic_map, class_breakdown, class_confusion
from pipeline.metrics.coco import coco_map, detections_coco, gt_coco
from pipeline.metrics.detections import detections_from_table
from tests.metrics_helpers import make_gt, make_predictions, random_case

# An airplane found in place but named Helicopter, a helicopter found right, a bird missed, a second airplane found
# right but with a low score.
OBJECTS = [(0, "Airplane", 10, 10, 20, 20, 500.0), (0, "Helicopter", 60, 60, 30, 20, 200.0),
           (1, "Bird", 5, 5, 4, 3, None), (1, "Airplane", 40, 40, 20, 20, 600.0)]
DETS = [(0, "Helicopter", 10, 10, 20, 20, 0.8, None), (0, "Helicopter", 60, 60, 30, 20, 0.9, None),
        (1, "Airplane", 40, 40, 20, 20, 0.05, None), (1, "Bird", 30, 30, 4, 3, 0.9, None)]


def _case():
    gt = make_gt(OBJECTS, n_frames=2)
    return gt, detections_from_table(make_predictions(gt, DETS), gt)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_ap_by_class_is_pycocotools_per_category_ap_and_averages_to_map(seed):
    gt, dets = random_case(np.random.default_rng(seed))
    det = detections_from_table(make_predictions(gt, dets), gt)
    by = ap_by_class(gt, det)
    ev = COCOeval(gt_coco(gt), detections_coco(gt_coco(gt).dataset, det), iouType="bbox")
    with contextlib.redirect_stdout(io.StringIO()):
        ev.evaluate()
        ev.accumulate()
    precision = ev.eval["precision"][:, :, :, 0, -1]
    for name, c in by.items():
        p = precision[:, :, CLASSES.index(name)]
        assert c["ap"] == pytest.approx(p[p > -1].mean(), abs=1e-12)
        assert c["ap50"] == pytest.approx(p[0][p[0] > -1].mean(), abs=1e-12)
        assert c["truths"] == int((gt.labels == CLASSES.index(name)).sum()) > 0
    assert set(by) == {CLASSES[k] for k in np.unique(gt.labels)}
    assert np.mean([c["ap"] for c in by.values()]) == pytest.approx(coco_map(gt, det)["map"], abs=1e-12)


def test_a_box_of_the_wrong_class_scores_only_class_agnostically():
    gt, det = _case()
    by = ap_by_class(gt, det)
    assert list(by) == ["Airplane", "Bird", "Helicopter"]                  # classes with a truth, CLASSES order
    assert by["Bird"] == {"ap": 0.0, "ap50": 0.0, "truths": 1, "detections": 1}
    assert by["Airplane"]["ap50"] == pytest.approx(0.5, abs=0.01)          # one of its two found as Airplane
    assert by["Helicopter"]["ap50"] == pytest.approx(1.0, abs=1e-12)       # its own box first, then a false positive
    agnostic = class_agnostic_map(gt, det)
    assert agnostic["map50"] > coco_map(gt, det)["map50"]
    # one class: three of the four truths found at the top of the ranking (the bird box is a false positive)
    assert agnostic["map50"] == pytest.approx(coco_map(
        make_gt([(f, "Airplane", *rest) for f, _, *rest in OBJECTS], n_frames=2),
        detections_from_table(make_predictions(gt, [(f, "Airplane", *rest) for f, _, *rest in DETS]), gt))["map50"])


def test_class_confusion_shows_the_class_each_truth_was_detected_as():
    gt, det = _case()
    c = class_confusion(gt, det, t_c=0.1)
    assert c["t_c"] == 0.1 and c["iou"] == 0.5
    rows = c["by_true_class"]
    assert list(rows) == ["Airplane", "Bird", "Helicopter"]
    assert rows["Airplane"] == {**dict.fromkeys([*CLASSES, "missed"], 0), "Helicopter": 1, "missed": 1}
    assert rows["Helicopter"]["Helicopter"] == 1 and rows["Bird"]["missed"] == 1
    assert sum(sum(r.values()) for r in rows.values()) == len(OBJECTS)   # every truth exactly once
    assert class_confusion(gt, det)["by_true_class"]["Airplane"]["Airplane"] == 1   # t_c 0: every detection


def test_breakdown_of_an_empty_split_and_of_no_detections():
    empty = make_gt([], n_frames=2)
    out = class_breakdown(empty, detections_from_table(make_predictions(empty, []), empty))
    assert out == {"map_class_agnostic": None, "map50_class_agnostic": None, "map_by_class": {},
                   "class_confusion": {"t_c": 0.0, "iou": 0.5, "by_true_class": {}}}
    gt = make_gt(OBJECTS, n_frames=2)
    out = class_breakdown(gt, detections_from_table(make_predictions(gt, []), gt))
    assert out["map_class_agnostic"] == 0.0 and all(c["ap"] == 0.0 for c in out["map_by_class"].values())
    assert all(r["missed"] == sum(r.values()) for r in out["class_confusion"]["by_true_class"].values())


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_one_evaluation_gives_each_class_the_ap_of_an_evaluation_of_that_class_alone_bit_for_bit(seed):
    from dataclasses import replace

    gt, dets = random_case(np.random.default_rng(seed))
    det = detections_from_table(make_predictions(gt, dets), gt)
    by = ap_by_class(gt, det)
    for name, c in by.items():
        k = CLASSES.index(name)
        g, d = gt.labels == k, det.labels == k
        alone = coco_map(replace(gt, obj_frame=gt.obj_frame[g], boxes=gt.boxes[g], labels=gt.labels[g],
                                 range_m=gt.range_m[g]),
                         replace(det, frame=det.frame[d], boxes=det.boxes[d], scores=det.scores[d],
                                 labels=det.labels[d], depth_m=det.depth_m[d],
                                 depth_probs=None if det.depth_probs is None else det.depth_probs[d]))
        assert (c["ap"], c["ap50"]) == (alone["map"], alone["map50"]), name
