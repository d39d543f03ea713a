"""Tiny in-memory samples and a local regression depth codec for the model tests (no shards, no models.depth)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pytest
import torch
import torch.nn.functional as F


@pytest.fixture(autouse=True)
def one_torch_thread():
    """Tiny tensors: one thread is faster, and OpenMP threads spin badly when other jobs share the cores."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@dataclass
class FakeSample:
    key: str
    image: np.ndarray
    meta: dict[str, Any] = field(default_factory=dict)


def blob_samples(n: int, *, h: int = 48, w: int = 64, seed: int = 0, objects: int = 2,
                 ranges: tuple = (300.0, None)) -> list[FakeSample]:
    """Noisy grey frames with bright square 'aircraft' (8-14 px) labelled as Airplane/Drone."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        img = rng.normal(90, 8, (h, w)).clip(0, 255).astype(np.uint8)
        objs = []
        for j in range(objects):
            s = int(rng.integers(8, 15))
            x, y = int(rng.integers(1, w - s - 1)), int(rng.integers(1, h - s - 1))
            img[y:y + s, x:x + s] = 230 if j % 2 == 0 else 20
            objs.append({"object_id": f"Airplane{j + 1}", "class": "Airplane" if j % 2 == 0 else "Drone",
                         "x": float(x), "y": float(y), "w": float(s), "h": float(s),
                         "range_m": ranges[j % len(ranges)]})
        out.append(FakeSample(f"part1_{'f' * 32}_{i:06d}", img, {"width": w, "height": h, "objects": objs}))
    return out


class RegressionCodec:
    """Direct regression in units of 100 m with Smooth L1: enough to exercise the depth plumbing."""

    num_outputs = 1

    def loss(self, raw: torch.Tensor, target_m: torch.Tensor) -> torch.Tensor:
        if raw.shape[0] == 0:
            return raw.sum() * 0.0
        return F.smooth_l1_loss(raw[:, 0], target_m / 100.0)

    def decode(self, raw: torch.Tensor):
        return raw[:, 0] * 100.0, None
