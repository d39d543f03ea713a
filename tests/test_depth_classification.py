"""Bin classification: targets from pipeline.depthbins, CE, Soft-Argmax value and gradient, decoding."""

import math

import pytest
import torch

from models.depth import classification, distance_losses
from pipeline import depthbins


def test_bin_targets_follow_depthbins():
    d = torch.tensor([0.0, 99.9, 100.0, 650.0, 699.9, 700.0, 1500.0])
    assert classification.bin_targets(d).tolist() == [0, 0, 1, 6, 6, 7, 7]
    assert classification.bin_targets(d).tolist() == depthbins.bin_index(d.numpy()).tolist()
    assert classification.bin_targets(d).dtype == torch.int64


def test_bin_targets_refuse_unknown_ranges():
    with pytest.raises(ValueError):
        classification.bin_targets(torch.tensor([100.0, float("nan")]))


def test_cross_entropy_of_a_uniform_start_is_log_k():
    raw = torch.zeros(5, classification.NUM_CLASSES)
    assert classification.cross_entropy(raw, torch.arange(5)).item() == pytest.approx(math.log(8))


def test_soft_argmax_hand_value():
    # softmax(3 * [0, ln2 / 3]) = [1/3, 2/3]  ->  0 * 1/3 + 1 * 2/3
    raw = torch.tensor([[0.0, math.log(2.0) / 3.0]], dtype=torch.float64)
    assert classification.soft_argmax(raw, beta=3.0).item() == pytest.approx(2 / 3)
    # uniform -> the mean index; a clear winner -> its index
    assert classification.soft_argmax(torch.zeros(1, 8)).item() == pytest.approx(3.5)
    assert classification.soft_argmax(torch.tensor([[0.0, 0, 0, 0, 0, 20.0, 0, 0]])).item() == pytest.approx(5.0, abs=1e-6)


def test_soft_argmax_hand_gradient():
    # d SA / d y_j = beta * p_j * (j - SA): p = [1/3, 2/3], SA = 2/3  ->  3 * [1/3 * -2/3, 2/3 * 1/3]
    raw = torch.tensor([[0.0, math.log(2.0) / 3.0]], dtype=torch.float64, requires_grad=True)
    classification.soft_argmax(raw, beta=3.0).sum().backward()
    assert raw.grad[0].tolist() == pytest.approx([-2 / 3, 2 / 3])


def test_soft_argmax_gradcheck():
    raw = torch.randn(4, 8, dtype=torch.float64, generator=torch.Generator().manual_seed(1), requires_grad=True)
    assert torch.autograd.gradcheck(lambda y: classification.soft_argmax(y, beta=3.0), (raw,))


def test_soft_argmax_loss_hand_values():
    raw = torch.zeros(2, 8)                      # SA = 3.5 for both rows
    target = torch.tensor([0, 7])                # residuals 3.5 and 3.5
    assert classification.soft_argmax_loss(raw, target, distance_losses.smooth_l1).item() == pytest.approx(3.0)
    assert classification.soft_argmax_loss(raw, target, distance_losses.mse).item() == pytest.approx(12.25)


def test_decode_argmax_to_centres_and_overflow():
    raw = torch.full((3, 8), -1.0)
    raw[0, 0] = raw[1, 3] = raw[2, 7] = 2.0
    depth, probs = classification.decode(raw)
    assert depth.tolist() == [50.0, 350.0, 750.0]
    torch.testing.assert_close(probs.sum(dim=1), torch.ones(3))


def test_decode_beta_sharpens_probabilities_not_the_bin():
    raw = torch.tensor([[0.0, 1.0, 0.5, 0, 0, 0, 0, 0]])
    d1, p1 = classification.decode(raw, beta=1.0)
    d3, p3 = classification.decode(raw, beta=3.0)
    assert d1.item() == d3.item() == 150.0
    assert p3[0, 1] > p1[0, 1]
