"""Ordinal regression (DORN): targets without the off-by-one, the loss, decoding by counting, per-bin probabilities."""

import math

import pytest
import torch

from models.depth import classification, ordinal


def pairs_with(p_yes):
    """Raw [N, 14] whose pair k gives P_k = p_yes[k]: logits (0, logit P_k) on channels (2k, 2k+1)."""
    p = torch.as_tensor(p_yes, dtype=torch.float64)
    raw = torch.zeros(p.shape[0], 14, dtype=torch.float64)
    raw[:, 1::2] = torch.logit(p)
    return raw


def test_targets_are_label_greater_than_k():
    got = ordinal.ordinal_targets(torch.tensor([0, 3, 7])).int().tolist()
    assert got == [[0] * 7, [1, 1, 1, 0, 0, 0, 0], [1] * 7]


def test_targets_at_the_bin_boundaries():
    label = classification.bin_targets(torch.tensor([99.9, 100.0, 699.9, 700.0]))
    assert label.tolist() == [0, 1, 6, 7]
    got = ordinal.ordinal_targets(label).int().tolist()
    assert got == [[0] * 7, [1] + [0] * 6, [1] * 6 + [0], [1] * 7]


def test_loss_hand_value():
    # P_k = 0.75 everywhere, label 2: -(2 log 0.75 + 5 log 0.25)
    raw = pairs_with([[0.75] * 7])
    loss = ordinal.ordinal_loss(raw, torch.tensor([2]))
    assert loss.item() == pytest.approx(-(2 * math.log(0.75) + 5 * math.log(0.25)))
    # uniform start: 7 log 2 whatever the label
    assert ordinal.ordinal_loss(torch.zeros(3, 14), torch.tensor([0, 4, 7])).item() == pytest.approx(7 * math.log(2))


def test_loss_uses_the_interleaved_pairs():
    # channel 2k+1 is "yes": making the odd channels large is right for label 7 and wrong for label 0
    raw = torch.zeros(1, 14)
    raw[0, 1::2] = 5.0
    assert ordinal.ordinal_loss(raw, torch.tensor([7])).item() < 0.1
    assert ordinal.ordinal_loss(raw, torch.tensor([0])).item() > 30.0


def test_confident_mistakes_keep_their_gradient():
    # no logit clamping: a classifier that is wrong by 80 logits still gets a full-size gradient
    raw = torch.zeros(1, 14, requires_grad=True)
    with torch.no_grad():
        raw[0, 1::2] = -80.0
    loss = ordinal.ordinal_loss(raw, torch.tensor([7]))
    assert torch.isfinite(loss) and loss.item() == pytest.approx(7 * 80.0, rel=1e-4)
    loss.backward()
    assert raw.grad[0, 1::2].tolist() == pytest.approx([-1.0] * 7, abs=1e-6)


def test_decode_counts_p_at_least_one_half():
    p = [
        [0.1] * 7,                                   # l = 0 -> 50 m
        [0.9, 0.9, 0.9, 0.1, 0.1, 0.1, 0.1],         # l = 3 -> 350 m
        [0.9] * 6 + [0.4],                           # l = 6 -> 650 m
        [0.9] * 7,                                   # l = 7 -> overflow, 750 m
        [0.9, 0.2, 0.8, 0.1, 0.1, 0.1, 0.1],         # not monotone: counting gives 2 -> 250 m
    ]
    depth, probs = ordinal.decode(pairs_with(p))
    assert depth.tolist() == [50.0, 350.0, 650.0, 750.0, 250.0]
    assert probs.shape == (5, 8)
    # a tie P_k = 0.5 counts as "yes" (all-zero outputs decode to the overflow bin)
    assert ordinal.decode(torch.zeros(1, 14))[0].item() == 750.0


def test_bin_probs_monotone_and_clipped():
    p = torch.tensor([[0.9, 0.6, 0.3, 0.1, 0.0, 0.0, 0.0]], dtype=torch.float64)
    torch.testing.assert_close(ordinal.bin_probs(p), torch.tensor([[0.1, 0.3, 0.3, 0.2, 0.1, 0, 0, 0]],
                                                                    dtype=torch.float64))
    # P = [0.5, 0.8, 0, ...]: differences [0.5, -0.3, 0.8, 0, ...] -> clip -> renormalise by 1.3
    p = torch.tensor([[0.5, 0.8, 0.0, 0.0, 0.0, 0.0, 0.0]], dtype=torch.float64)
    want = torch.tensor([[0.5, 0.0, 0.8, 0, 0, 0, 0, 0]], dtype=torch.float64) / 1.3
    torch.testing.assert_close(ordinal.bin_probs(p), want)
    # the overflow bin gets P_6 and bin 0 gets 1 - P_0
    q = ordinal.bin_probs(torch.tensor([[0.2] * 7]))
    assert q[0, 0].item() == pytest.approx(0.8) and q[0, 7].item() == pytest.approx(0.2)


def test_loss_empty_batch():
    raw = torch.zeros(0, 14, requires_grad=True)
    loss = ordinal.ordinal_loss(raw, torch.zeros(0, dtype=torch.int64))
    assert loss.item() == 0.0
    loss.backward()
