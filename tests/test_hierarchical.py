"""The seed x flight intervals (pipeline/metrics/hierarchical.py): exact small cases, and a simulation with a
known truth (seed effects, flight effects, their interaction) that checks coverage, false positives and power."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.metrics.bootstrap import draw
from pipeline.metrics.hierarchical import combine, kendall_tau, paired_difference, t_quantile


def test_t_quantile_known_values_and_scipy():
    assert t_quantile(0.975, 1) == pytest.approx(12.7062047, abs=1e-6)
    assert t_quantile(0.975, 2) == pytest.approx(4.3026527, abs=1e-6)
    assert t_quantile(0.975, math.inf) == pytest.approx(1.9599640, abs=1e-6)
    stats = pytest.importorskip("scipy.stats")
    for df in (1.3, 2.7, 11, 60):
        assert t_quantile(0.975, df) == pytest.approx(stats.t.ppf(0.975, df), abs=1e-7)
    with pytest.raises(ValueError, match="df"):
        t_quantile(0.975, 0.5)


def test_kendall_tau_b_with_ties():
    assert kendall_tau([1, 2, 3, 4], [10, 20, 30, 40]) == pytest.approx(1.0)
    assert kendall_tau([1, 2, 3, 4], [4, 3, 2, 1]) == pytest.approx(-1.0)
    # 6 pairs: x ties one, y ties one; concordant 3, discordant 1 -> (3 - 1) / sqrt(5 * 5)
    assert kendall_tau([1, 2, 2, 3], [1, 3, 2, 2]) == pytest.approx(0.4)
    assert math.isnan(kendall_tau([1, 1, 1], [1, 2, 3]))
    stats = pytest.importorskip("scipy.stats")
    rng = np.random.default_rng(0)
    a, b = rng.integers(0, 5, 15), rng.integers(0, 5, 15)
    assert kendall_tau(a, b) == pytest.approx(stats.kendalltau(a, b).statistic, abs=1e-12)


def test_combine_small_cases():
    assert combine([0.5], None)["low"] is None                     # one seed, no draws: nothing to say
    seeds = combine([0.4, 0.5, 0.6], None)                        # seeds only: t with 2 df
    assert seeds["mean"] == pytest.approx(0.5) and seeds["sd_seeds"] == pytest.approx(0.1)
    assert seeds["high"] - 0.5 == pytest.approx(4.3026527 * 0.1 / math.sqrt(3), abs=1e-6)
    assert "seeds only" in seeds["method"]
    one = combine([0.5], np.array([[0.45, 0.5, 0.55, 0.5]]), flights=12)
    assert one["seeds"] == 1 and "flights only" in one["method"] and one["low"] < 0.5 < one["high"]
    assert combine([0.5, None], np.zeros((2, 4)))["low"] is None
    # draws that do not move: the flight part is zero, the interval is the seeds' alone
    flat = combine([0.4, 0.5, 0.6], np.array([[0.4] * 5, [0.5] * 5, [0.6] * 5]), flights=12)
    assert (flat["low"], flat["high"]) == pytest.approx((seeds["low"], seeds["high"]))
    with pytest.raises(ValueError, match="draws"):
        combine([0.4, 0.5], np.zeros((3, 5)))
    with pytest.raises(ValueError, match="same seeds"):
        paired_difference([1, 2], None, [1], None)
    same = paired_difference([0.4, 0.5], np.ones((2, 5)), [0.4, 0.5], np.ones((2, 5)), flights=12)
    assert same["mean"] == 0 and not same["distinguishable"]


def _simulate(rng, k, n_flights, samples, sd_seed, sd_flight, sd_inter, sd_noise, delta=0.0, shared=None):
    """A metric that is the mean over flights of seed + flight + interaction + noise effects (truth 0 + delta);
    its draws are the same flight resamples for every seed. ``shared``: flight effects of the split (the same
    for every variant)."""
    flight = rng.normal(0, sd_flight, n_flights) if shared is None else shared
    per = (delta + rng.normal(0, sd_seed, (k, 1)) + flight[None, :] + rng.normal(0, sd_inter, (k, n_flights))
           + rng.normal(0, sd_noise, (k, n_flights)))
    w = draw(n_flights, samples, 0) / n_flights
    return per.mean(axis=1), per @ w.T, flight


def test_seed_by_flight_simulation_covers_rejects_and_detects():
    rng = np.random.default_rng(1)
    k, n, b, reps = 3, 12, 200, 400
    cover = cover_flights_only = false_pos = power = 0
    for _ in range(reps):
        pts, drs, flight = _simulate(rng, k, n, b, 0.03, 0.05, 0.02, 0.03)
        c = combine(pts, drs, flights=n)
        cover += c["low"] <= 0.0 <= c["high"]
        cover_flights_only += combine(pts[:1], drs[:1], flights=n)["low"] <= 0.0 <= combine(
            pts[:1], drs[:1], flights=n)["high"]
        pb, db, _ = _simulate(rng, k, n, b, 0.03, 0.05, 0.02, 0.03, shared=flight)
        false_pos += paired_difference(pts, drs, pb, db, flights=n)["distinguishable"]
        pc, dc, _ = _simulate(rng, k, n, b, 0.03, 0.05, 0.02, 0.03, delta=0.15, shared=flight)
        power += paired_difference(pc, dc, pts, drs, flights=n)["distinguishable"]
    assert 0.90 <= cover / reps <= 0.99
    assert false_pos / reps <= 0.09      # 5 % nominal; 400 draws: SE ~1.1 pp
    assert power / reps >= 0.8
    # one seed's flight interval ignores the seed variance: it must cover clearly less (the test can fail)
    assert cover_flights_only / reps < cover / reps - 0.05
