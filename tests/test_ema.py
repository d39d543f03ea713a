"""models.engine.ema: YOLOX's ramped decay, with the ramp a parameter (train.ema_ramp)."""

from __future__ import annotations

import math

import pytest
import torch
from torch import nn

from models.engine.train_config import TrainConfig
from models.engine.ema import ModelEMA
from pipeline.core.params import ParamsError


def _walk(decay: float, ramp: float, values: list[float]) -> float:
    """The EMA of one weight set to each of ``values`` in turn, by the formula."""
    ema = 0.0
    for n, v in enumerate(values, start=1):
        d = decay * (1 - math.exp(-n / ramp))
        ema = d * ema + (1 - d) * v
    return ema


@pytest.mark.parametrize("ramp", [2000.0, 100.0, 10.0])
def test_the_decay_follows_the_ramp(ramp: float) -> None:
    values = [float(i % 7) for i in range(1, 301)]
    assert _ema_of_ramp(ramp, values) == pytest.approx(_walk(0.99, ramp, values), rel=1e-5)


def _ema_of_ramp(ramp: float, values: list[float]) -> float:
    """ModelEMA's weight after a one-weight model took each of ``values`` in turn."""
    model = nn.Linear(1, 1, bias=False)
    with torch.no_grad():
        model.weight.zero_()
    ema = ModelEMA(model, decay=0.99, ramp=ramp)
    for v in values:
        with torch.no_grad():
            model.weight.fill_(v)
        ema.update(model)
    return ema.ema.weight.item()


def test_a_short_ramp_averages_more_of_a_short_run() -> None:
    """At YOLOX's ramp a 300-step run's EMA is almost the last weights; at a ramp of 30 it averages many steps."""
    values = [float(i) for i in range(300)]
    long_ramp, short_ramp = _ema_of_ramp(2000.0, values), _ema_of_ramp(30.0, values)
    assert values[-1] - long_ramp < 2.0 < values[-1] - short_ramp


def test_only_prefixes_keep_the_rest_bit_for_bit() -> None:
    model = nn.Sequential(nn.Linear(2, 2), nn.Linear(2, 2))
    ema = ModelEMA(model, decay=0.9, ramp=1.0, only=("1.",))
    frozen = ema.ema[0].weight.clone()
    with torch.no_grad():
        for p in model.parameters():
            p.add_(1.0)
    ema.update(model)
    assert torch.equal(ema.ema[0].weight, frozen)
    assert not torch.equal(ema.ema[1].weight, model[1].weight)


@pytest.mark.parametrize("key, value", [("ema_ramp", 0), ("ema_ramp", -5.0), ("ema_decay", 1.0)])
def test_bad_ema_params_are_refused(key: str, value: float) -> None:
    with pytest.raises(ParamsError, match=key):
        TrainConfig.from_params({key: value}, file="p.yaml")
