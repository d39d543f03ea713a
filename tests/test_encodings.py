"""Depth encodings: exact values, encode/decode round trips, clamps at the bounds, guards for d <= 0."""

import math

import pytest
import torch

from models.depth import encodings
from models.depth.encodings import MAX_DECODED_M

D = torch.tensor([10.0, 55.5, 100.0, 349.9, 350.0, 512.25, 699.0], dtype=torch.float64)


@pytest.mark.parametrize("name", sorted(encodings.ENCODINGS))
def test_round_trip(name):
    enc = encodings.ENCODINGS[name]()
    torch.testing.assert_close(enc.decode(enc.encode(D)), D, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize(
    "enc, d, y",
    [
        (encodings.direct(), 350.0, 350.0),
        (encodings.inverse(), 200.0, 0.005),
        (encodings.inverse(scale_m=100.0), 200.0, 0.5),
        (encodings.log(), math.exp(5.0), 5.0),
        (encodings.sigmoid(), 350.0, 0.0),
        (encodings.sigmoid(), 175.0, math.log(0.25 / 0.75)),
        (encodings.relu(), 350.0, 0.0),
        (encodings.relu(), 450.0, 1.0),
        (encodings.relu(), 50.0, -3.0),
    ],
)
def test_encode_values(enc, d, y):
    assert enc.encode(torch.tensor(d, dtype=torch.float64)).item() == pytest.approx(y, abs=1e-12)


def test_sigmoid_decode_adds_d_min():
    # The paper prints "(dmax - dmin) sigmoid(x) - dmin"; only "+ dmin" inverts the encoding when dmin != 0.
    enc = encodings.sigmoid(d_min=100.0, d_max=800.0)
    assert enc.decode(torch.tensor(0.0)).item() == pytest.approx(450.0)
    assert enc.decode(enc.encode(torch.tensor(123.0))).item() == pytest.approx(123.0, rel=1e-5)


def test_sigmoid_clamps_targets_at_and_beyond_the_bounds():
    enc = encodings.sigmoid(eps=1e-3)
    y = enc.encode(torch.tensor([-5.0, 0.0, 700.0, 800.0, 1e6], dtype=torch.float64))
    assert torch.isfinite(y).all()
    top = math.log((1 - 1e-3) / 1e-3)
    torch.testing.assert_close(y, torch.tensor([-top, -top, top, top, top], dtype=torch.float64))
    # decoding stays inside (dmin, dmax) however large the output
    out = enc.decode(torch.tensor([-1e4, 1e4]))
    assert out.tolist() == [0.0, 700.0]


def test_relu_decode_clamps_at_d_min():
    assert encodings.relu().decode(torch.tensor([-10.0, -3.5, 0.0])).tolist() == [0.0, 0.0, 350.0]
    assert encodings.relu(d_min=20.0).decode(torch.tensor([-3.4])).item() == pytest.approx(20.0)


@pytest.mark.parametrize("factory", [encodings.inverse, encodings.log])
def test_inverse_and_log_guard_non_positive_ranges(factory):
    enc = factory(d_floor=1.0)
    y = enc.encode(torch.tensor([-3.0, 0.0, 0.5, 1.0]))
    assert torch.isfinite(y).all()
    assert torch.all(y == y[-1])        # everything below the floor encodes as the floor


def test_inverse_decode_of_non_positive_outputs_is_far_and_finite():
    out = encodings.inverse().decode(torch.tensor([-1.0, 0.0, 1e-9]))
    assert out.tolist() == pytest.approx([MAX_DECODED_M] * 3)


def test_log_decode_is_capped():
    out = encodings.log().decode(torch.tensor([1e3, 100.0]))
    assert torch.isfinite(out).all() and out.max().item() == pytest.approx(MAX_DECODED_M)


def test_direct_decode_keeps_negative_outputs():
    # The paper's point about Direct: nothing stops a negative distance.
    assert encodings.direct().decode(torch.tensor([-5.0])).item() == -5.0


@pytest.mark.parametrize(
    "factory, kwargs",
    [
        (encodings.sigmoid, {"d_min": 700.0, "d_max": 0.0}),
        (encodings.sigmoid, {"eps": 0.0}),
        (encodings.relu, {"a": 0.0}),
        (encodings.inverse, {"d_floor": 0.0}),
        (encodings.inverse, {"scale_m": -1.0}),
        (encodings.log, {"d_floor": -1.0}),
    ],
)
def test_invalid_parameters(factory, kwargs):
    with pytest.raises(ValueError):
        factory(**kwargs)
