"""The flight bootstrap: by flight, seeded, collapsing to the point with one flight; its mAP equals pycocotools';
paired differences; centre-distance matching."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pipeline.aot.classes import CLASSES
from pipeline.reporting.comparisons import paired, values
from pipeline.metrics.ap import ap_inputs, average_precision, mean_ap
from pipeline.metrics.bootstrap import draw, flight_of_key, frame_flights, run_bootstrap
from pipeline.metrics.coco import coco_map
from pipeline.metrics.detections import detections_from_table
from pipeline.metrics.evaluate import run_evaluation
from pipeline.metrics.fitness import TC_GRID
from pipeline.metrics.groundtruth import GroundTruth
from pipeline.metrics.matching import CENTRE_THRESHOLDS, IOU_THRESHOLDS, centre_similarity, match
from tests.metrics_helpers import make_gt, make_predictions, random_case

C = len(CLASSES)


def _with_flights(gt: GroundTruth, flight_of_frame: list[str]) -> GroundTruth:
    keys = tuple(f"part1_{f}_{i:06d}" for i, f in enumerate(flight_of_frame))
    return GroundTruth(gt.split, keys, gt.width, gt.height, gt.obj_frame, gt.boxes, gt.labels, gt.range_m)


def _boot(gt, table, samples=200, seed=0, constant=None):
    det = detections_from_table(table, gt)
    m = match(gt.obj_frame * C + gt.labels, gt.boxes, det.frame * C + det.labels, det.boxes, det.scores)
    ap = ap_inputs(gt.labels, gt.obj_frame, det.labels, det.frame, det.scores, m, C)
    return run_bootstrap(gt_labels=gt.labels, gt_range=gt.range_m, gt_frame=gt.obj_frame, keys=gt.keys,
                         det_labels=det.labels, det_scores=det.scores, det_depth=det.depth_m, det_frame=det.frame,
                         det_match=m, t_c=TC_GRID, num_classes=C, samples=samples, seed=seed, constant_m=constant,
                         ap=ap, ap_thresholds=IOU_THRESHOLDS)


def test_flight_of_key_and_draws():
    assert flight_of_key("part3_abc123_000042") == "abc123"
    # part3 re-records a flight of part1 under the same id: one flight, resampled as one
    flights, index = frame_flights(("part1_abc_000001", "part3_abc_000002", "part1_b_000001"))
    assert flights == ["abc", "b"] and index.tolist() == [0, 0, 1]
    w = draw(4, 50, 0)
    assert w.shape == (50, 4) and (w.sum(axis=1) == 4).all()
    assert np.array_equal(w, draw(4, 50, 0)) and not np.array_equal(w, draw(4, 50, 1))


@pytest.mark.parametrize("seed", [0, 1])
def test_weighted_ap_equals_pycocotools(seed):
    gt, dets = random_case(np.random.default_rng(seed), 40)
    table = make_predictions(gt, dets)
    det = detections_from_table(table, gt)
    m = match(gt.obj_frame * C + gt.labels, gt.boxes, det.frame * C + det.labels, det.boxes, det.scores)
    ap = ap_inputs(gt.labels, gt.obj_frame, det.labels, det.frame, det.scores, m, C)
    ours = mean_ap(average_precision(ap, np.ones(len(gt.keys))), IOU_THRESHOLDS)
    ref = coco_map(gt, det)
    assert ours["map"] == pytest.approx(ref["map"], abs=1e-12) and ours["map50"] == pytest.approx(ref["map50"],
                                                                                                   abs=1e-12)


def test_one_flight_collapses_the_interval_to_the_point():
    gt, dets = random_case(np.random.default_rng(3), 30)
    table = make_predictions(gt, dets)
    point = run_evaluation(table, gt).summary
    iv = _boot(gt, table, samples=30).intervals()
    assert iv["fitness"]["lo"] == iv["fitness"]["hi"] == point["fitness"]
    assert iv["male"]["lo"] == iv["male"]["hi"] == point["male"]
    assert iv["map"]["lo"] == pytest.approx(point["map"], abs=1e-6) == iv["map"]["hi"]


def test_resampling_is_by_flight():
    """Flight a: a perfect detector; flight b: nothing found. Every resample is a mix of whole flights, so the
    resample's Fitness takes few values and reaches both extremes, never a frame-level mixture."""
    objects = [(f, "Airplane", 10.0, 10.0, 20.0, 20.0, 150.0) for f in range(10)]
    dets = [(f, "Airplane", 10.0, 10.0, 20.0, 20.0, 0.9, 150.0) for f in range(5)]
    gt = _with_flights(make_gt(objects, 10), ["a" * 8] * 5 + ["b" * 8] * 5)
    b = _boot(gt, make_predictions(gt, dets), samples=400)
    recall = b.values["recall_per_bin"][:, 1]   # [100, 200)
    assert set(np.round(recall, 6)) == {0.0, 0.5, 1.0}     # both flights twice, one each, or b twice
    assert b.flights == ["a" * 8, "b" * 8]
    from pipeline.metrics.bootstrap import interval

    assert (interval(recall)["lo"], interval(recall)["hi"]) == (0.0, 1.0)     # the resamples' percentiles
    iv = b.intervals()["recall_per_bin"]["[100,200)"]
    assert iv["lo"] < 0.0 and iv["hi"] > 1.0      # 2 flights: t with 1 df says how little they tell


def test_same_seed_same_bytes_and_paired_difference_with_itself_is_zero():
    gt, dets = random_case(np.random.default_rng(5), 30)
    gt = _with_flights(gt, [f"f{i % 4}" for i in range(30)])
    table = make_predictions(gt, dets)
    a = json.dumps(_boot(gt, table, samples=60, seed=7, constant=300.0).to_json())
    assert a == json.dumps(_boot(gt, table, samples=60, seed=7, constant=300.0).to_json())
    assert a != json.dumps(_boot(gt, table, samples=60, seed=8, constant=300.0).to_json())
    boot = json.loads(a)
    for metric in ("fitness", "male", "map"):
        v = values(boot, metric)
        d = paired(v, v, 0.5, 0.5)
        assert (d.value, d.lo, d.hi) == (0.0, 0.0, 0.0) and not d.distinguishable
    assert values(boot, "male_constant") is not None and boot["point"]["fitness_constant"] is not None


def test_centre_radius_boundary_and_placeholder_boxes():
    sim = centre_similarity(8.0, 0.5)
    gt = np.array([[100.0, 100.0, 6.0, 6.0]])               # centre (103, 103), radius max(8, 3) = 8
    at = lambda dx: np.array([[100.0 + dx, 100.0, 6.0, 6.0]])  # noqa: E731
    assert sim(at(8.0), gt)[0] == 0.0 and sim(at(8.0001), gt)[0] < 0 and sim(at(7.9), gt)[0] > 0
    big = np.array([[0.0, 0.0, 100.0, 40.0]])               # radius 0.5 x 100 = 50
    assert sim(np.array([[50.0, 0.0, 100.0, 40.0]]), big)[0] == 0.0
    # a 30 x 30 detection centred on a 6 x 6 placeholder: IoU 0.04 fails, the centre matches
    det = np.array([[88.0, 88.0, 30.0, 30.0]])
    group = np.zeros(1, np.int64)
    assert match(group, gt, group, det, np.array([0.9]))[0].max() == -1
    assert match(group, gt, group, det, np.array([0.9]), CENTRE_THRESHOLDS, similarity=sim)[0, 0] == 0
    # greedy by score: the higher-scored detection takes the truth, the other stays unmatched
    two = np.array([[100.0, 100.0, 6.0, 6.0], [101.0, 100.0, 6.0, 6.0]])
    m = match(group, gt, np.zeros(2, np.int64), two, np.array([0.2, 0.8]), CENTRE_THRESHOLDS, similarity=sim)
    assert m[:, 0].tolist() == [-1, 0]
    with pytest.raises(ValueError, match="radius"):
        centre_similarity(0.0, 0.0)


def test_iou_mode_is_todays_and_centre_mode_is_reported():
    gt, dets = random_case(np.random.default_rng(2), 30)
    table = make_predictions(gt, dets)
    default = run_evaluation(table, gt).summary
    iou = run_evaluation(table, gt, matching="iou").summary
    assert default == iou and iou["matching"] == "iou"
    centre = run_evaluation(table, gt, matching="centre").summary
    assert centre["t_iou"] is None and len(centre["grid"]["t_iou"]) == 1 and centre["ap_centre"] is not None
    assert centre["map"] == iou["map"]     # COCO's mAP stays IoU-based


def test_operating_point_is_fixed_and_the_point_is_the_evaluations():
    """Every resample is scored at the full sample's (t_c, t_IoU); the full-sample values are the centre."""
    from pipeline.metrics.bootstrap import fitness_at, tally

    gt, dets = random_case(np.random.default_rng(5), 40)
    gt = _with_flights(gt, [f"f{i % 6}" for i in range(40)])
    table = make_predictions(gt, dets)
    point = run_evaluation(table, gt).summary
    b = _boot(gt, table, samples=80, seed=1)
    assert b.point["fitness"] == pytest.approx(point["fitness"], abs=1e-6)
    assert b.point["male"] == pytest.approx(point["male"], abs=1e-6)
    assert b.point["map"] == pytest.approx(point["map"], abs=2e-3)   # ap.py vs pycocotools: score ties
    assert b.t_c == pytest.approx(point["t_c"])
    js = b.to_json()
    assert js["interval"] == "t" and js["operating_point"]["k"] == b.operating_point[0]
    # a resample's Fitness is F1_comb at the fixed point, not that resample's own maximum
    det = detections_from_table(table, gt)
    m = match(gt.obj_frame * C + gt.labels, gt.boxes, det.frame * C + det.labels, det.boxes, det.scores)
    flights, ff = frame_flights(gt.keys)
    tl = tally(gt.labels, gt.range_m, ff[gt.obj_frame], det.labels, det.scores, det.depth_m, ff[det.frame], m,
               TC_GRID, C, len(flights))
    assert np.allclose(fitness_at(tl, b.weights, *b.operating_point), b.values["fitness"], equal_nan=True)


def test_interval_methods_on_a_hand_case():
    from pipeline.metrics.bootstrap import interval

    v = np.arange(101, dtype=float) / 100           # quantiles 0.025 and 0.975 of 0..1
    assert interval(v)["lo"] == pytest.approx(0.025) and interval(v)["hi"] == pytest.approx(0.975)
    basic = interval(v, 0.6, "basic")                # reflected around the point: 1.2 - 0.975, 1.2 - 0.025
    assert (basic["lo"], basic["hi"]) == pytest.approx((0.225, 1.175))
    t = interval(v, 0.6, "t", flights=12)            # centre 2 * 0.6 - 0.5, half t_11 sd sqrt(12/11)
    half = 2.2009852 * v.std(ddof=1) * np.sqrt(12 / 11)
    assert (t["lo"], t["hi"]) == pytest.approx((0.7 - half, 0.7 + half), abs=1e-6)
    assert interval(v, 0.6, "t") == basic            # no flight count: the basic interval
    with pytest.raises(ValueError, match="method"):
        interval(v, 0.5, "nope")
