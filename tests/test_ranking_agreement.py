"""pipeline/reporting/agreement.py: the variance components of a variants x seeds matrix and the Kendall's tau they
allow, checked by simulation with a known truth, and the seed noise a target needs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.metrics.hierarchical import kendall_tau
from pipeline.reporting.agreement import ranking_agreement


def test_ranking_agreement_recovers_a_known_truth_and_greiners_tau():
    """Simulation with a known truth: 15 variants whose log MALE effects have sd 0.10, seed noise sd 0.20, 3 seeds.
    The seed variance is recovered without bias, the variants' nearly so (clipped at 0), and the formula's tau,
    (2/pi) asin(rho), is the mean sample tau of two seeds."""
    rng = np.random.default_rng(0)
    sb, sw, n_var, n_seeds = 0.10, 0.20, 15, 3
    between, within, taus = [], [], []
    for _ in range(3000):
        x = np.exp(4.0 + rng.normal(0, sb, n_var)[:, None] + rng.normal(0, sw, (n_var, n_seeds)))
        a = ranking_agreement(x, 0.6)
        between.append(a["between_sd"] ** 2)
        within.append(a["within_sd"] ** 2)
        taus.append(kendall_tau(x[:, 0], x[:, 1]))
    rho = sb ** 2 / (sb ** 2 + sw ** 2)
    assert np.mean(within) == pytest.approx(sw ** 2, rel=0.02)
    assert np.mean(between) == pytest.approx(sb ** 2, rel=0.15)
    assert np.mean(taus) == pytest.approx(2 / math.pi * math.asin(rho), abs=0.012)   # 0.128


def test_ranking_agreement_says_how_much_less_seed_noise_a_target_needs():
    x = np.exp(np.array([[0.0, 0.2, -0.2], [1.0, 1.2, 0.8], [2.0, 2.2, 1.8], [0.5, 0.1, 0.3]]))
    a = ranking_agreement(x, 0.6)
    assert a["rho_needed"] == pytest.approx(math.sin(0.3 * math.pi))
    shrunk = a["between_sd"] ** 2 / (a["between_sd"] ** 2 + (a["sd_factor"] * a["within_sd"]) ** 2)
    assert shrunk == pytest.approx(a["rho_needed"])            # that seed sd gives exactly the needed rho
    assert a["sd_factor"] > 1 and a["trainings"] == 1          # this spread already allows it
    noisy = ranking_agreement(np.exp(np.array([[0.0, 1.0], [0.6, -0.2], [1.0, 1.6], [1.4, 0.6]])), 0.6)
    assert noisy["sd_factor"] < 1 and noisy["trainings"] == math.ceil(1 / noisy["sd_factor"] ** 2)
    same = ranking_agreement([[2.0, 2.0], [3.0, 3.0]], 0.6)     # no seed noise at all
    assert same["rho"] == 1 and same["expected_tau"] == pytest.approx(1) and same["trainings"] == 1
    flat = ranking_agreement([[1.0, 2.0], [2.0, 1.0]], 0.6)      # variants that do not differ
    assert flat["between_sd"] == 0 and flat["sd_factor"] == 0 and flat["trainings"] == math.inf
    for bad in ([[1.0, 2.0]], [[1.0], [2.0]], [[1.0, 0.0], [2.0, 3.0]], [[1.0, -1.0], [2.0, 3.0]]):
        with pytest.raises(ValueError, match="positive values"):
            ranking_agreement(bad, 0.6)


def test_averaged_seeds_agree_as_greiners_relation_says_and_the_simulated_range_covers_it():
    """Known truth (sd 0.10 between variants, 0.20 between seeds, 15 variants x 5 seeds): the mean tau of single
    seeds and of two-seed averages match (2/pi) asin(rho) at rho = b / (b + w / group), averaging raises it, and
    the simulated 95 % range holds the measured mean tau of about 95 % of independent runs."""
    from pipeline.reporting.agreement import expected_tau, group_pairs, mean_tau, simulated_tau

    assert len(group_pairs(5, 1)) == 10 and len(group_pairs(5, 2)) == 15 and group_pairs(3, 2) == []
    sb, sw = 0.10, 0.20
    assert expected_tau(sb, sw, 2) > expected_tau(sb, sw, 1) == pytest.approx(2 / math.pi * math.asin(0.2))
    rng = np.random.default_rng(3)
    runs = [np.exp(rng.normal(0, sb, (15, 1)) + rng.normal(0, sw, (15, 5))) for _ in range(400)]
    one, two = [mean_tau(x, 1) for x in runs], [mean_tau(x, 2) for x in runs]
    assert np.mean(one) == pytest.approx(expected_tau(sb, sw, 1), abs=0.02)
    assert np.mean(two) == pytest.approx(expected_tau(sb, sw, 2), abs=0.03)
    mean, lo, hi = simulated_tau(sb, sw, 15, 5, 1, draws=1000)
    assert lo < mean < hi and mean == pytest.approx(expected_tau(sb, sw, 1), abs=0.02)
    inside = np.mean([lo <= t <= hi for t in one])
    assert 0.9 <= inside <= 0.99
    assert simulated_tau(sb, sw, 15, 5, 1, draws=200) == simulated_tau(sb, sw, 15, 5, 1, draws=200)   # seeded


def test_a_seed_better_or_worse_for_every_variant_alike_moves_no_ranking_and_no_component():
    rng = np.random.default_rng(5)
    x = np.exp(rng.normal(0, 0.1, (15, 1)) + rng.normal(0, 0.2, (15, 4)))
    shifted = x * np.array([1.0, 2.5, 0.6, 1.3])        # each seed's detector better or worse for all heads
    a, b = ranking_agreement(x, 0.6), ranking_agreement(shifted, 0.6)
    assert b["within_sd"] == pytest.approx(a["within_sd"]) and b["between_sd"] == pytest.approx(a["between_sd"])
