"""Class-aware NMS against a brute-force reference written from the definition."""

from __future__ import annotations

import numpy as np
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from models.nms import batched_nms, box_iou_xyxy, nms

from tests.model_fixtures import one_torch_thread  # noqa: F401 (autouse fixture)


def _iou(a, b) -> float:
    iw = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    ih = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = iw * ih
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union if union > 0 else 0.0


def reference_nms(boxes, scores, classes, thr) -> list[int]:
    """Repeat: take the best remaining box, drop every remaining box of its class with IoU > thr."""
    remaining = sorted(range(len(boxes)), key=lambda i: -scores[i])
    keep = []
    while remaining:
        best = remaining.pop(0)
        keep.append(best)
        remaining = [i for i in remaining
                     if classes[i] != classes[best] or _iou(boxes[i], boxes[best]) <= thr]
    return keep


def _random_case(seed: int, n: int, n_classes: int):
    rng = np.random.default_rng(seed)
    xy = rng.uniform(0, 50, (n, 2))
    wh = rng.uniform(1, 30, (n, 2))
    boxes = np.concatenate([xy, xy + wh], 1).astype(np.float32)
    scores = rng.permutation(n).astype(np.float32) / n + 0.01   # distinct: the order is unambiguous
    classes = rng.integers(0, n_classes, n)
    return boxes, scores, classes


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 10**6), n=st.integers(0, 40), n_classes=st.integers(1, 4),
       thr=st.sampled_from([0.3, 0.5, 0.65, 0.9]))
def test_batched_nms_equals_brute_force(seed, n, n_classes, thr):
    boxes, scores, classes = _random_case(seed, n, n_classes)
    got = batched_nms(torch.from_numpy(boxes), torch.from_numpy(scores), torch.from_numpy(classes), thr)
    assert got.tolist() == reference_nms(boxes.tolist(), scores.tolist(), classes.tolist(), thr)


def test_single_class_nms_hand_case():
    boxes = torch.tensor([[0, 0, 10, 10], [1, 1, 11, 11], [20, 20, 30, 30], [0, 0, 10, 9.0]])
    scores = torch.tensor([0.9, 0.8, 0.7, 0.95])
    assert nms(boxes, scores, 0.5).tolist() == [3, 2]


def test_different_classes_do_not_suppress_each_other():
    boxes = torch.tensor([[0, 0, 10, 10], [0, 0, 10, 10.0]])
    keep = batched_nms(boxes, torch.tensor([0.9, 0.8]), torch.tensor([0, 1]), 0.5)
    assert keep.tolist() == [0, 1]


def test_iou_matrix():
    a = torch.tensor([[0, 0, 10, 10.0]])
    b = torch.tensor([[5, 0, 15, 10.0], [0, 0, 10, 10.0], [0, 0, 0, 0.0]])
    assert torch.allclose(box_iou_xyxy(a, b), torch.tensor([[1 / 3, 1.0, 0.0]]))
