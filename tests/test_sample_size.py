"""The seeds and flights a claim would need (pipeline.reporting.sample_size), checked by simulation with a known
truth: runs drawn from the seeds x flights model at the predicted size decide (the real interval,
pipeline.metrics.hierarchical.combine, excludes 0) in about 80 % of cases, one size smaller in fewer."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.metrics.hierarchical import combine
from pipeline.reporting.sample_size import (POWER, Components, components, flights_needed, power, seeds_needed)


def _run(rng, delta: float, c: Components, seeds: int, flights: int, resamples: int = 200):
    """One run: per seed a point (the mean over flights) and its flight-bootstrap draws, resamples shared."""
    a = rng.normal(0, np.sqrt(c.seed), (seeds, 1))
    b = rng.normal(0, np.sqrt(c.flight), (1, flights))
    d = delta + a + b + rng.normal(0, np.sqrt(c.interaction), (seeds, flights))
    idx = rng.integers(0, flights, (resamples, flights))
    return d.mean(axis=1), d[:, idx].mean(axis=2)


def _decided(rng, delta, c, seeds, flights, n=300) -> float:
    hits = 0
    for _ in range(n):
        points, draws = _run(rng, delta, c, seeds, flights)
        r = combine(points, draws, flights=flights)
        hits += r["low"] > 0 or r["high"] < 0
    return hits / n


def test_components_recover_the_truth_of_a_large_run():
    truth = Components(seed=4.0, flight=9.0, interaction=16.0, seeds=40, flights=80)
    rng = np.random.default_rng(0)
    est = [components(*_run(rng, 1.0, truth, 40, 80, resamples=400), flights=80) for _ in range(8)]
    for name in ("seed", "flight", "interaction"):
        mean = np.mean([getattr(e, name) for e in est])
        assert mean == pytest.approx(getattr(truth, name), rel=0.25), name


@pytest.mark.parametrize("truth,delta", [
    (Components(seed=1.0, flight=1.0, interaction=2.0, seeds=3, flights=13), 1.5),   # seeds and flights both matter
    (Components(seed=3.0, flight=0.5, interaction=1.0, seeds=3, flights=13), 1.2),   # the seeds dominate
])
def test_the_predicted_seeds_decide_about_80_percent_of_simulated_runs(truth, delta):
    k = seeds_needed(delta, truth)
    assert k is not None and k > 3
    rng = np.random.default_rng(1)
    at_k = _decided(rng, delta, truth, k, truth.flights)
    below = _decided(rng, delta, truth, max(2, k - max(1, k // 3)), truth.flights)
    assert abs(at_k - POWER) < 0.08, (k, at_k)
    assert below < at_k - 0.05, (k, below, at_k)
    assert power(delta, truth, k, truth.flights) >= POWER > power(delta, truth, k - 1, truth.flights)


def test_the_predicted_flights_decide_about_80_percent_of_simulated_runs():
    truth = Components(seed=0.3, flight=6.0, interaction=3.0, seeds=5, flights=13)
    delta = 1.2
    f = flights_needed(delta, truth)
    assert f is not None and f > 13
    rng = np.random.default_rng(2)
    assert abs(_decided(rng, delta, truth, truth.seeds, f) - POWER) < 0.08


def test_a_count_that_no_number_of_seeds_reaches_is_none():
    # the flights' part alone keeps the interval wider than the effect: more seeds do not decide it
    truth = Components(seed=0.01, flight=50.0, interaction=0.1, seeds=3, flights=13)
    assert seeds_needed(0.5, truth) is None
    assert flights_needed(0.5, truth) is not None
    assert seeds_needed(0.0, truth) is None   # no effect: never decided at 80 %


def test_components_refuse_what_they_cannot_estimate():
    with pytest.raises(ValueError, match="2 seeds"):
        components([1.0], np.zeros((1, 10)), flights=13)
