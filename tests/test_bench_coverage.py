"""The coverage simulation's generator and counting (bench/bench_coverage.py); the measurement itself: slow."""

from __future__ import annotations

import json

import numpy as np
import pytest

from bench.bench_coverage import (METRICS, covers, detect, draw_split, main, one_dataset, one_seed_dataset,
                                  population_truth, rate, summarise)
from pipeline.metrics.bootstrap import frame_flights


def test_seeded_generator_gives_identical_splits_and_figures():
    a = draw_split(5, np.random.default_rng(3))
    b = draw_split(5, np.random.default_rng(3))
    assert a.keys == b.keys and np.array_equal(a.gt_range, b.gt_range, equal_nan=True)
    da, db = detect(a, np.random.default_rng(4)), detect(b, np.random.default_rng(4))
    assert all(np.array_equal(getattr(da, f), getattr(db, f)) for f in ("labels", "scores", "depth", "match"))
    assert one_dataset(4, 0, 40, 0) == one_dataset(4, 0, 40, 0)
    assert one_dataset(4, 0, 40, 0) != one_dataset(4, 1, 40, 0)


def test_split_is_by_flight_and_matches_are_consistent():
    split = draw_split(6, np.random.default_rng(0))
    flights, _ = frame_flights(split.keys)
    assert len(flights) == 6
    # one planned (ranged, Helicopter or Airplane) object per flight, ranges within 50-1000 m
    ranged = np.isfinite(split.gt_range)
    assert set(np.unique(split.gt_flight[ranged])) == set(range(6))
    assert split.gt_range[ranged].min() >= 50 and split.gt_range[ranged].max() <= 1000
    det = detect(split, np.random.default_rng(1))
    m = det.match
    # matched at a stricter t_IoU implies matched at every looser one, to the same object of the same class
    assert ((m[:, 1:] >= 0) <= (m[:, :-1] >= 0)).all()
    hit = m[:, 0] >= 0
    assert ((m[hit] == m[hit, :1]) | (m[hit] == -1)).all()
    assert np.array_equal(split.gt_labels[m[hit, 0]], det.labels[hit])
    assert np.array_equal(split.gt_frame[m[hit, 0]], det.frame[hit])
    assert len(np.unique(m[hit, 0])) == hit.sum()      # an object is matched at most once


def test_population_truth_is_stable_across_seeds():
    a, b = population_truth(2000, 0), population_truth(2000, 1)
    assert a["fitness"] == pytest.approx(b["fitness"], abs=0.015)
    assert a["male"] == pytest.approx(b["male"], abs=4.0)
    assert a["map"] == pytest.approx(b["map"], abs=0.015)


def test_coverage_count_on_a_hand_made_case():
    truth = {"fitness": 0.5, "male": 50.0, "map": 0.2}

    def row(lo, hi, point, distinguishable=False):
        return {"point": point, "lo": lo, "hi": hi, "resample_mean": point + 0.01, "distinguishable": distinguishable}

    records = [{m: row(lo, hi, p, d) for m in METRICS} for lo, hi, p, d in (
        (0.4, 0.6, 0.5, False),     # covers fitness's 0.5; male's 50 above it, map's 0.2 below
        (0.1, 0.3, 0.2, True),      # covers map's 0.2; fitness's and male's truth above it
        (0.5, 0.7, 0.6, False),     # covers fitness at its edge
        (None, None, 0.6, False),   # no interval: counts as not covering
    )]
    out = summarise(records, truth)
    assert out["fitness"]["coverage"]["hits"] == 2 and out["fitness"]["coverage"]["n"] == 4
    assert out["fitness"]["miss_low"]["hits"] == 1 and out["fitness"]["miss_high"]["hits"] == 0
    assert out["map"]["coverage"]["hits"] == 1 and out["map"]["miss_high"]["hits"] == 2
    assert out["male"]["coverage"]["hits"] == 0 and out["male"]["miss_low"]["hits"] == 3
    assert out["fitness"]["paired_false_positive"]["hits"] == 1
    assert out["fitness"]["bias"] == pytest.approx(np.mean([0.0, -0.3, 0.1, 0.1]))
    assert out["fitness"]["resample_minus_point"] == pytest.approx(0.01)
    assert covers(0.5, 0.7, 0.5) and not covers(None, None, 0.5)
    r = rate(19, 20)
    assert r["rate"] == 0.95 and r["se"] == pytest.approx(np.sqrt(0.95 * 0.05 / 20))


def test_cli_writes_the_table_as_json(tmp_path, capsys):
    out = tmp_path / "cov.json"
    main(["--flights", "3", "--datasets", "2", "--samples", "20", "--population", "40", "--json", str(out)])
    figures = json.loads(out.read_text())
    assert set(figures["results"]) == {"3"} and set(figures["results"]["3"]) == set(METRICS)
    assert figures["results"]["3"]["map"]["coverage"]["n"] == 2
    assert set(figures["results"]["3"]["fitness"]["coverage_by_method"]) == {"t", "basic", "bc", "percentile"}
    assert figures["seed_level"]["results"]["male"]["coverage"]["n"] == 2
    out = capsys.readouterr().out
    assert "paired FP" in out and "seed level" in out


def test_seed_level_dataset_is_seeded_and_complete():
    kw = dict(seeds=2, sd=0.3, better_noise=0.11)
    a = one_seed_dataset(4, 0, 30, 0, **kw)
    assert a == one_seed_dataset(4, 0, 30, 0, **kw) and a != one_seed_dataset(4, 1, 30, 0, **kw)
    for m in METRICS:
        assert a[m]["lo"] <= a[m]["point"] + 0.5 * (a[m]["hi"] - a[m]["lo"]) + 1e-9 or a[m]["lo"] is None
        assert isinstance(a[m]["equal_distinguishable"], bool)


@pytest.mark.slow
def test_flight_and_seed_level_coverage():
    """The measurement itself, small: 12 flights, 60 splits (Fitness and MALE about 95 %; mAP is not: see
    docs/BENCHMARKS.md)."""
    truth = population_truth(2000, 0)
    recs = [one_dataset(12, i, 200, 0) for i in range(60)]
    res = summarise(recs, truth)
    assert res["fitness"]["coverage"]["rate"] >= 0.85 and res["male"]["coverage"]["rate"] >= 0.85
