"""Regression losses against hand-computed values; berHu's pseudo-constant and its zero guard."""

import pytest
import torch
import torch.nn.functional as F

from models.depth import distance_losses


def t(*values):
    return torch.tensor(values, dtype=torch.float64, requires_grad=True)


def test_smooth_l1_hand_values():
    # |r| = 0, 0.5, 3  ->  0, 0.5 * 0.25, 3 - 0.5
    pred = t(0.0, 0.5, -3.0)
    loss = distance_losses.smooth_l1(pred, torch.zeros(3, dtype=torch.float64))
    assert loss.item() == pytest.approx((0.0 + 0.125 + 2.5) / 3)
    loss.backward()
    assert pred.grad.tolist() == pytest.approx([0.0, 0.5 / 3, -1.0 / 3])


def test_smooth_l1_matches_torch():
    g = torch.Generator().manual_seed(0)
    a, b = torch.randn(50, generator=g) * 3, torch.randn(50, generator=g)
    torch.testing.assert_close(distance_losses.smooth_l1(a, b), F.smooth_l1_loss(a, b, beta=1.0))


def test_mse_hand_values():
    pred = t(1.0, -2.0)
    loss = distance_losses.mse(pred, torch.tensor([0.0, 1.0], dtype=torch.float64))
    assert loss.item() == pytest.approx((1.0 + 9.0) / 2)
    loss.backward()
    assert pred.grad.tolist() == pytest.approx([1.0, -3.0])


def test_berhu_hand_values_and_detached_c():
    # max|r| = 10 -> c = 2; |r| = 1, 2 take the L1 branch (2 <= c), 10 the quadratic one: (100 + 4) / 4 = 26.
    pred = t(1.0, -2.0, 10.0)
    loss = distance_losses.berhu(pred, torch.zeros(3, dtype=torch.float64))
    assert loss.item() == pytest.approx((1.0 + 2.0 + 26.0) / 3)
    loss.backward()
    # c is a constant: d/dr (r^2 + c^2) / 2c = r / c = 5. A c that carried gradient would change the last entry.
    assert pred.grad.tolist() == pytest.approx([1 / 3, -1 / 3, 5 / 3])


def test_berhu_is_continuous_at_c():
    # r = c on both sides: |r| = c and (c^2 + c^2) / 2c = c.
    below = distance_losses.berhu(torch.tensor([2.0, 10.0]), torch.zeros(2))
    above = distance_losses.berhu(torch.tensor([2.0 + 1e-6, 10.0]), torch.zeros(2))
    assert above.item() == pytest.approx(below.item(), abs=1e-5)


def test_berhu_all_zero_residuals():
    pred = t(3.0, 3.0, 3.0)
    loss = distance_losses.berhu(pred, torch.full((3,), 3.0, dtype=torch.float64))
    assert torch.isfinite(loss) and loss.item() == 0.0
    loss.backward()
    assert torch.isfinite(pred.grad).all() and pred.grad.abs().max().item() == 0.0


def test_berhu_c_fraction():
    # c_fraction 0.5: max|r| = 4 -> c = 2; r = 4 -> (16 + 4) / 4 = 5
    loss = distance_losses.berhu(torch.tensor([4.0]), torch.zeros(1), c_fraction=0.5)
    assert loss.item() == pytest.approx(5.0)


@pytest.mark.parametrize("name", sorted(distance_losses.LOSSES))
def test_empty_batch_is_zero_and_keeps_grad(name):
    pred = torch.zeros(0, requires_grad=True)
    loss = distance_losses.LOSSES[name](pred, torch.zeros(0))
    assert loss.item() == 0.0 and loss.requires_grad
    loss.backward()
    assert pred.grad is not None and pred.grad.shape == (0,)
