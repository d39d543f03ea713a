"""Results over training seeds: every variant x seed's metrics and bootstrap JSON read strictly from the evaluate
stage's layout, folded into one mean per variant with the seeds x flights interval of
``pipeline.metrics.hierarchical``, and REPORT.md's acceptance targets, each turning FAIL when one seed breaks it."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pipeline.core.errors import AOTFormatError
from pipeline.core.params import project_section
from pipeline.metrics.hierarchical import combine
from pipeline.reporting.acceptance import constant_block, detector_block, kendall_block
from pipeline.reporting.over_seeds import aggregate, difference, read_seeded, summary
from tests.seeded_run import R, project_run, seeded, write_seeded

SEEDS = (0, 1, 2)
DEPTH = project_section("depth_variants")


def _two_variants(tmp_path, male_b=(40.0, 41.0, 39.0)):
    """2 variants x 3 seeds on disk: a's MALE about 30 m, b's ``male_b``; both with a per-bin MALE and counts."""
    run = seeded({"a": [30.0, 31.0, 29.0], "b": list(male_b)}, "male", spread=0.5, shared=5.0, seeds=SEEDS,
                 extra={v: {"male_pairs": 40, "per_bin": {"[0,100)": {"male": 10.0, "pairs": 4}}} for v in "ab"})
    for v in "ab":
        for s in SEEDS:
            run.bootstrap[v][s]["values"]["male_per_bin"] = {"[0,100)": list(10.0 + np.linspace(-1, 1, R))}
            run.metrics[v][s]["per_bin"]["[0,100)"]["male"] = 10.0 + s
    return write_seeded(tmp_path, run)


def test_every_variant_and_seed_is_read_and_a_missing_or_stale_file_is_named(tmp_path):
    metrics, boot = _two_variants(tmp_path)
    run = read_seeded(metrics, boot, ["a", "b"], SEEDS)
    assert run.seeds == SEEDS and run.variants == ["a", "b"] and run.flights() == 4 and run.samples() == R
    with pytest.raises(AOTFormatError, match=r"metrics/a/seed3.json: no metrics of variant 'a', training seed 3.*"
                                             r"run evaluate@a(?!-)"):
        read_seeded(metrics, boot, ["a", "b"], (0, 3))
    path = boot / "b" / "seed1.json"
    data = json.loads(path.read_text())
    path.write_text(json.dumps({**data, "flights": ["f1", "f2"]}))
    with pytest.raises(AOTFormatError, match=r"a/seed0.json and b/seed1.json were resampled differently"):
        read_seeded(metrics, boot, ["a", "b"], SEEDS)
    path.write_text(json.dumps({**data, "training_seed": 2}))
    with pytest.raises(AOTFormatError, match=r"b/seed1.json: records variant 'b', training seed 2.*stale"):
        read_seeded(metrics, boot, ["a", "b"], SEEDS)
    path.write_text("{")
    with pytest.raises(AOTFormatError, match=r"b/seed1.json: not JSON"):
        read_seeded(metrics, boot, ["a", "b"], SEEDS)


def test_a_variant_is_its_seeds_mean_with_the_seeds_x_flights_interval(tmp_path):
    run = read_seeded(*_two_variants(tmp_path), ["a", "b"], SEEDS)
    m = aggregate(run, "a")
    draws = np.array([run.bootstrap["a"][s]["values"]["male"] for s in SEEDS], np.float64)
    expected = combine([30.0, 31.0, 29.0], draws, flights=4)
    assert m["male"] == pytest.approx(30.0) and m["seeds"] == [0, 1, 2] and "training_seed" not in m
    assert (m["male_lo"], m["male_hi"]) == (pytest.approx(expected["low"], abs=1e-6),
                                            pytest.approx(expected["high"], abs=1e-6))
    assert m["male_lo"] < 30.0 < m["male_hi"] and m["male_pairs"] == 40   # a count every seed agrees on stays an int
    per_bin = m["per_bin"]["[0,100)"]
    assert per_bin["male"] == pytest.approx(11.0) and per_bin["male_lo"] < 11.0 < per_bin["male_hi"]
    assert summary(run, "a", "male")["points"] == [30.0, 31.0, 29.0]
    # a seed without the metric: no mean (not the other seeds' mean passed off as the variant's)
    run.metrics["a"][1]["male"] = None
    assert aggregate(run, "a")["male"] is None and aggregate(run, "a")["male_lo"] is None


def test_the_paired_difference_flips_when_one_seed_disagrees(tmp_path):
    apart = read_seeded(*_two_variants(tmp_path / "x"), ["a", "b"], SEEDS)
    d = difference(apart, "a", "b", "male")
    assert d.distinguishable and d.hi < 0 and d.per_seed == (-10.0, -10.0, -10.0) and (d.seeds, d.flights) == (3, 4)
    torn = read_seeded(*_two_variants(tmp_path / "y", male_b=(40.0, 41.0, 20.0)), ["a", "b"], SEEDS)
    d = difference(torn, "a", "b", "male")
    assert not d.distinguishable and d.per_seed == (-10.0, -10.0, 9.0) and d.lo < 0 < d.hi


def _acceptance_run(changes: dict | None = None):
    """The project's 16 variants x 3 seeds meeting every target, then ``changes``: (variant, seed, key) -> value."""
    run = project_run(list(project_section("variants")), DEPTH, SEEDS)
    for (variant, seed, key), value in (changes or {}).items():
        run.metrics[variant][seed][key] = value
    return run, DEPTH


def test_acceptance_passes_a_run_that_meets_every_target():
    run, depth = _acceptance_run()
    a = "\n".join(constant_block(run, depth))
    assert "| direct_sl1 | 0.20 | 0.20 | 0.20 | 0.20 | yes |" in a
    assert "(ratio < 1): **PASS**" in a and "The best variant's ratio (no target): direct_sl1, mean ratio 0.20" in a
    b = "\n".join(kendall_block(run, depth))
    assert "| 1 vs 2 | 1.00 | 15 of 15 |" in b and "simulated with that spread: **PASS** (measured 1.00" in b
    assert "(log MALE of 15 variants x 3 seeds," in b and "rho = 1.00" in b and "spread already allows it" in b
    c = "\n".join(detector_block(run, "2d_only"))
    assert "| 1 | 30.0 % | 20.0 % | 40.0 % | 0.0 % |" in c and "within its noise" in c and "**PASS** (30.0 %" in c
    assert "<= 2 points: **PASS** (1.0 points)" in c and "Bird in every seed" in c


def test_one_seed_that_misses_a_target_fails_it():
    # seed 2 of ordinal no better than the constant predictor
    run, depth = _acceptance_run({("ordinal", 2, "male"): 100.0})
    a = "\n".join(constant_block(run, depth))
    assert "| ordinal | 0.90 | 0.90 | 1.00 | 0.93 | no |" in a
    assert "(ratio < 1): **FAIL** (not in every seed: ordinal)" in a
    # seed 2 ranks the variants the other way round
    run, depth = _acceptance_run({(v, 2, "male"): 100.0 - 5 * i for i, v in enumerate(DEPTH)})
    b = "\n".join(kendall_block(run, depth))
    assert "| 0 vs 2 | -1.00 | 15 of 15 |" in b and "(measured -0.33;" in b
    assert "need rho >= 0.81: no seed spread would: the variants' own sd is estimated at 0" in b
    # every variant 2.5x worse in one seed (seed 1 or 2, alternately): noise that would take more trainings
    run, depth = _acceptance_run()
    for i, v in enumerate(depth):
        run.metrics[v][1 + i % 2]["male"] *= 2.5
    b = "\n".join(kendall_block(run, depth))
    assert "need rho >= 0.81: about " in b and "trainings averaged per ranked value" in b
    # the detector of seed 2 far from the others: the sd target fails, the Bird is 0 in some seeds only
    run, _ = _acceptance_run({("2d_only", 2, "map_class_agnostic"): 0.40,
                              ("2d_only", 0, "map_by_class"): {"Airplane": {"ap": 0.4}, "Bird": {"ap": 0.1}}})
    c = "\n".join(detector_block(run, "2d_only"))
    assert "**PASS** (33.0 %" in c and "<= 2 points: **FAIL** (6.1 points)" in c
    assert "none in every seed; Bird in some seeds" in c


def test_one_seed_cannot_measure_what_needs_two():
    run = project_run(["2d_only", "direct_sl1", "direct_mse"], ["direct_sl1", "direct_mse"], (0,))
    assert "**not measurable** (one seed: no pair" in "\n".join(kendall_block(run, ["direct_sl1", "direct_mse"]))
    assert "<= 2 points: **not measurable** (--, one seed: no sd)" in "\n".join(detector_block(run, "2d_only"))
