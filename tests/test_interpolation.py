"""Bin interpolation: the five functions, the refinement rule, its shift direction and its edge cases."""

import math
import subprocess
import sys

import numpy as np
import pytest

from pipeline import interpolation as interp

FUNCTIONS = [name for name in interp.INTERPOLATIONS if name != "none"]


def probs(*values):
    p = np.zeros(8)
    p[: len(values)] = values
    return p[None, :]


@pytest.mark.parametrize(
    "name, at_half",
    [
        ("equiangular", 0.5),
        ("parabola", 2 * 0.5 / 1.5),
        ("sinfit", math.sin(math.pi / 2 * (0.5 - 1)) + 1),                       # = 1 - cos(pi/4)
        ("maxfit", max((0.5**4 + 0.5) / 2, 1 - math.cos(math.pi * 0.5 / 2))),  # the cosine branch wins here
        ("sinatanfit", math.sin(math.pi / 2 * math.atan(math.pi * 0.5 / 2))),
    ],
)
def test_values_at_zero_half_and_one(name, at_half):
    f = interp.INTERPOLATIONS[name]
    assert f(np.array(0.0)) == pytest.approx(0.0, abs=1e-15)
    assert f(np.array(0.5)) == pytest.approx(at_half, rel=1e-12)
    one = math.sin(math.pi / 2 * math.atan(math.pi / 2)) if name == "sinatanfit" else 1.0
    assert f(np.array(1.0)) == pytest.approx(one, rel=1e-12)


def test_literal_values():
    assert interp.sin_fit(np.array(0.5)) == pytest.approx(0.2928932188)
    assert interp.sin_atan_fit(np.array(0.5)) == pytest.approx(0.86532, abs=1e-5)
    assert interp.sin_atan_fit(np.array(1.0)) == pytest.approx(0.99998, abs=1e-5)   # not exactly 1
    assert interp.max_fit(np.array(0.2)) == pytest.approx((0.2**4 + 0.2) / 2)       # the polynomial branch wins
    assert interp.sin_fit(np.array(0.3)) == pytest.approx(1 - math.cos(math.pi * 0.3 / 2))


@pytest.mark.parametrize("name", FUNCTIONS)
def test_functions_increase_on_the_unit_interval(name):
    x = np.linspace(0.0, 0.99, 200)       # SinAtanFit peaks just below 1 (at 2/pi tan 1 = 0.991)
    assert np.all(np.diff(interp.INTERPOLATIONS[name](x)) > 0)


def test_refine_hand_values():
    down = probs(0.0, 0.2, 0.5, 0.1)      # bin 2, x = (0.5 - 0.2) / (0.5 - 0.1) = 0.75, towards bin 1
    up = probs(0.0, 0.1, 0.5, 0.2)        # bin 2, 1/x = 0.75, towards bin 3
    assert interp.refine(down, "equiangular")[0] == pytest.approx(250 - 50 * 0.25)
    assert interp.refine(up, "equiangular")[0] == pytest.approx(250 + 50 * 0.25)
    assert interp.refine(down, "parabola")[0] == pytest.approx(250 - 50 * (1 - 1.5 / 1.75))


@pytest.mark.parametrize("name", FUNCTIONS)
def test_shift_direction(name):
    assert interp.refine(probs(0.0, 0.3, 0.6, 0.1), name)[0] < 250.0
    assert interp.refine(probs(0.0, 0.1, 0.6, 0.3), name)[0] > 250.0
    assert interp.refine(probs(0.0, 0.2, 0.6, 0.2), name)[0] == 250.0      # equal neighbours: no shift


@pytest.mark.parametrize("name", FUNCTIONS)
def test_tie_with_the_next_bin_moves_to_the_shared_edge(name):
    # p_i = p_{i+1}: the paper's x divides by zero; the limit 1/x = 0 puts the depth on the edge between them
    assert interp.refine(probs(0.0, 0.1, 0.45, 0.45), name)[0] == pytest.approx(300.0)


def test_first_bin_has_a_zero_probability_neighbour_below():
    assert interp.refine(probs(0.7, 0.3), "equiangular")[0] == pytest.approx(50 + 50 * (1 - 0.4 / 0.7))
    assert interp.refine(probs(1.0), "sinfit")[0] == 50.0      # both neighbours 0: equal, no shift
    # uniform probabilities: argmax is bin 0, tied with bin 1 -> their shared edge
    assert interp.refine(np.full((1, 8), 1 / 8), "maxfit")[0] == pytest.approx(100.0)


def test_last_in_range_bin_and_the_overflow_bin():
    p = np.zeros((3, 8))
    p[0, 6], p[0, 7] = 0.6, 0.4              # bin 6 leans on the overflow bin: up towards 700 m
    p[1, 6], p[1, 7] = 0.3, 0.7              # overflow bin, a 100 m bin [700, 800): only ever down
    p[2, 7] = 1.0                            # overflow alone: its centre
    d = interp.refine(p, "equiangular")
    assert d[0] == pytest.approx(650 + 50 * (1 - 0.2 / 0.6))
    assert d[1] == pytest.approx(750 - 50 * (1 - 0.4 / 0.7))
    assert d[2] == 750.0


def test_none_keeps_bin_centres_and_names_are_checked():
    p = probs(0.0, 0.2, 0.5, 0.1)
    assert interp.refine(p, "none")[0] == 250.0
    assert interp.refine(p, None)[0] == 250.0
    assert interp.refine(p, lambda x: x)[0] == interp.refine(p, "equiangular")[0]
    with pytest.raises(ValueError):
        interp.refine(p, "cubic")
    with pytest.raises(ValueError):
        interp.refine(np.ones((2, 7)), "sinfit")
    with pytest.raises(ValueError):
        interp.refine(np.full((1, 8), np.nan), "sinfit")
    assert interp.refine(np.zeros((0, 8)), "sinfit").shape == (0,)
    assert set(interp.DISPLAY_NAMES) == set(interp.INTERPOLATIONS)


@pytest.mark.parametrize("name", FUNCTIONS)
def test_vectorised_rows_agree_and_stay_in_their_bin(name):
    p = np.random.default_rng(0).dirichlet(np.full(8, 0.5), size=500)
    d = interp.refine(p, name)
    one_by_one = np.array([interp.refine(row[None, :], name)[0] for row in p[:50]])
    np.testing.assert_array_equal(d[:50], one_by_one)
    i = p.argmax(axis=1)
    assert np.all((d >= i * 100.0) & (d <= (i + 1) * 100.0))


def test_importable_without_torch():
    code = "import sys, pipeline.interpolation; sys.exit('torch' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0
