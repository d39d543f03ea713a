"""SimOTA on hand-made cases: candidates from the centre/box prior, dynamic k, conflict resolution."""

from __future__ import annotations

import torch

from models.assign.simota import box_iou_cxcywh, candidate_masks, dynamic_k_matching, simota_assign
from models.decode import make_anchors

from tests.model_fixtures import one_torch_thread  # noqa: F401 (autouse fixture)

STRIDES = (8, 16, 32)


def test_a_box_gets_candidates_from_box_and_centre_priors():
    anchors = make_anchors((64, 64), STRIDES)   # 64 + 16 + 4 anchors
    gt = torch.tensor([[32.0, 32.0, 16.0, 16.0]])
    candidates, both = candidate_masks(gt, anchors.centres, anchors.strides)
    s8, s16, s32 = candidates[:64], candidates[64:80], candidates[80:]
    # stride 8 centres 4, 12, ...: inside the box (24, 40): 28 and 36; within 2.5 strides (12, 52): 20..44
    assert s8.sum() == 16 and s16.sum() == 16 and s32.sum() == 4
    centres = anchors.centres[candidates]
    in_both = centres[both[0]]
    assert sorted(map(tuple, in_both.tolist())) == [(28.0, 28.0), (28.0, 36.0), (36.0, 28.0), (36.0, 36.0)]


def test_dynamic_k_is_the_truncated_sum_of_the_top_ious():
    ious = torch.tensor([
        [0.9, 0.9, 0.8, 0.1, 0.0, 0.0],   # sum 2.7 -> k = 2
        [0.0, 0.0, 0.0, 0.1, 0.2, 0.3],   # sum 0.6 -> k = 1 (at least one)
    ])
    cost = torch.tensor([
        [3.0, 1.0, 2.0, 9.0, 9.0, 9.0],
        [9.0, 9.0, 9.0, 5.0, 4.0, 6.0],
    ])
    m = dynamic_k_matching(cost, ious)
    assert m[0].nonzero().flatten().tolist() == [1, 2]   # the 2 cheapest
    assert m[1].nonzero().flatten().tolist() == [4]


def test_dynamic_k_uses_at_most_ten_ious():
    ious = torch.full((1, 30), 0.5)           # top-10 sum = 5 (all 30 would give 15)
    cost = torch.arange(30.0)[None]
    assert dynamic_k_matching(cost, ious)[0].nonzero().flatten().tolist() == [0, 1, 2, 3, 4]


def test_an_anchor_claimed_twice_goes_to_the_cheaper_gt():
    ious = torch.tensor([[0.9, 0.9, 0.0], [0.0, 0.9, 0.9]])   # k = 1 each
    cost = torch.tensor([[5.0, 1.0, 9.0], [9.0, 0.5, 2.0]])    # both want anchor 1; gt 1 is cheaper
    m = dynamic_k_matching(cost, ious)
    assert m[:, 1].tolist() == [False, True]
    assert m.sum() == 1   # gt 0 loses its only anchor (YOLOX does not re-assign)


def _perfect_predictions(anchors, gt_boxes):
    """Predictions at every anchor equal to the nearest gt box, confident in the gt's class."""
    pred = torch.zeros(len(anchors.strides), 4)
    pred[:, :2] = anchors.centres
    pred[:, 2:] = 4.0
    cls = torch.full((len(pred), 6), -6.0)
    obj = torch.full((len(pred),), -6.0)
    return pred, cls, obj


def test_two_separate_objects_get_their_own_anchors():
    anchors = make_anchors((64, 64), STRIDES)
    gt = torch.tensor([[12.0, 12.0, 8.0, 8.0], [52.0, 52.0, 8.0, 8.0]])
    classes = torch.tensor([1, 3])
    pred, cls, obj = _perfect_predictions(anchors, gt)
    # the two stride-8 anchors at the box centres predict the boxes exactly, with the right class
    for box, c in zip(gt, classes):
        i = int(((anchors.centres - box[:2]).abs().sum(1) + (anchors.strides != 8) * 1e3).argmin())
        pred[i] = box
        cls[i, c] = 6.0
        obj[i] = 6.0
    a = simota_assign(pred, cls, obj, gt, classes, anchors.centres, anchors.strides)
    assert a.num_fg >= 2
    fg_centres = anchors.centres[a.fg_mask]
    for g in range(2):
        near = (fg_centres[a.matched_gt == g] - gt[g, :2]).abs().max()
        assert near <= 2.5 * 32   # every anchor of a gt lies in its centre region
    # the exact predictions are matched with IoU 1 to their own gt
    assert torch.isclose(a.matched_iou.max(), torch.tensor(1.0))
    assert set(a.matched_gt.tolist()) == {0, 1}


def test_no_ground_truth_means_no_foreground():
    anchors = make_anchors((64, 64), STRIDES)
    pred, cls, obj = _perfect_predictions(anchors, None)
    a = simota_assign(pred, cls, obj, torch.zeros(0, 4), torch.zeros(0, dtype=torch.long), anchors.centres,
                      anchors.strides)
    assert a.num_fg == 0 and a.matched_gt.numel() == 0


def test_box_iou():
    a = torch.tensor([[5.0, 5.0, 10.0, 10.0]])
    b = torch.tensor([[5.0, 5.0, 10.0, 10.0], [10.0, 5.0, 10.0, 10.0], [50.0, 50.0, 2.0, 2.0]])
    assert torch.allclose(box_iou_cxcywh(a, b), torch.tensor([[1.0, 50 / 150, 0.0]]))
