"""bench.bench_inference: every way of running the forward pass computes the plain model's outputs."""

from __future__ import annotations

from bench import bench_inference

from tests.model_fixtures import one_torch_thread  # noqa: F401 (autouse fixture)


def test_every_way_of_the_forward_pass_agrees_with_the_plain_model(capsys):
    result = bench_inference.measure(bench_inference.trained_like(), batch=1, size=64, rounds=1)
    assert list(result) == list(bench_inference.WAYS)
    assert result[bench_inference.WAYS[1]]["max_abs_diff"] == 0.0  # the repeated pools are exact
    for r in result.values():
        assert r["images_per_s"] > 0 and r["max_abs_diff"] < 1e-3
    assert bench_inference.main(["--batch", "1", "--size", "64", "--rounds", "1"]) == 0
    out = capsys.readouterr().out
    assert "what predict@ runs" in out and "only at the kept detections (predict@)" in out


def test_both_ways_of_predicting_give_the_kept_detections_the_same_depth():
    result = bench_inference.measure_predict(bench_inference.trained_like(), batch=2, size=64, rounds=1,
                                             detections=5)
    assert list(result) == list(bench_inference.PREDICT_WAYS)
    for r in result.values():
        assert r["images_per_s"] > 0 and r["kept_per_frame"] == 5 and r["max_abs_diff"] < 1e-5
