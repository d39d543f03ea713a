"""What a training carries from epoch to epoch (``TrainState``) and its checkpoint: the resume step (an unfinished
checkpoint of the same identity, models.engine.identity) and the save step (``last.pt`` after every epoch; its
keys: docs/CONTRACTS.md)."""

from __future__ import annotations

import random
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import torch
from torch import nn

from models.checkpoint import CHECKPOINT_NAME, load_checkpoint, save_checkpoint
from models.device import Precision, to_device
from models.engine.train_config import TrainConfig
from models.engine.distributed import World, same_on_all_ranks
from models.engine.ema import ModelEMA, unwrap
from models.engine.identity import differences
from models.engine.schedule import DEPTH_HEAD_PREFIXES, freeze_for, param_groups
from pipeline.core.atomic import remove_temporaries


@dataclass
class TrainState:
    model: nn.Module                  # on the training device, never DDP-wrapped (the loop wraps it)
    optimizer: torch.optim.Optimizer
    ema: ModelEMA
    precision: Precision
    identity: dict[str, Any]          # saved as the checkpoint's ``fingerprint``
    init_report: Mapping[str, Any] | None = None  # what the initial weights loaded (models.train.initialise)
    epoch: int = 0                    # epochs done
    history: list[dict[str, Any]] = field(default_factory=list)


def new_state(model: nn.Module, cfg: TrainConfig, device: torch.device, precision: Precision,
              identity: dict[str, Any], init_report: Mapping[str, Any] | None) -> TrainState:
    """Epoch 0: the model moved to the device and frozen as ``cfg.trainable`` says, SGD (nesterov), its EMA."""
    model = to_device(model, device, cfg.channels_last)
    freeze_for(model, cfg.trainable)
    # foreach: one multi-tensor kernel per update instead of a loop over ~300 tensors (the same arithmetic, bit for
    # bit: tests/test_train.py; on a 2-core CPU the single-tensor loop was a large share of a 160 px step)
    optimizer = torch.optim.SGD(param_groups(model, cfg.weight_decay), lr=0.0, momentum=cfg.momentum,
                                nesterov=True, foreach=True)
    only = DEPTH_HEAD_PREFIXES if cfg.trainable == "depth_head" else None
    ema = ModelEMA(model, cfg.ema_decay, only=only, ramp=cfg.ema_ramp)
    return TrainState(model, optimizer, ema, precision, identity, init_report)


def resume(state: TrainState, ckpt_path: Path, cfg: TrainConfig, world: World) -> None:
    """Load an unfinished checkpoint of the same identity into ``state``; a finished or different one is left to
    be replaced (DVC only re-runs a stage when its inputs changed). What a killed save left is removed first."""
    if world.is_main:
        remove_temporaries(ckpt_path.parent)
    if not ckpt_path.exists():
        return
    ckpt = load_checkpoint(ckpt_path)  # on the CPU: a checkpoint of any device resumes on this one
    changed = differences(ckpt.get("fingerprint"), state.identity)
    if not changed and ckpt["epoch"] < cfg.epochs:
        state.model.load_state_dict(ckpt["model"])
        state.ema.ema.load_state_dict(ckpt["ema"])
        state.ema.updates = int(ckpt["ema_updates"])
        state.optimizer.load_state_dict(ckpt["optimizer"])  # moves its state to the parameters' device
        _like_parameters(state.optimizer)
        state.precision.load_state_dict(ckpt.get("scaler"))
        _set_rng_state(ckpt["rng"])
        state.epoch, state.history = int(ckpt["epoch"]), list(ckpt["history"])
        state.init_report = ckpt.get("init")
        if world.is_main:
            print(f"resuming {ckpt_path} after epoch {state.epoch}/{cfg.epochs}")
    elif changed and world.is_main:
        print(f"not resuming {ckpt_path}: made with other inputs ({', '.join(changed)} differ); starting over")


def check_same_start(state: TrainState, ckpt_path: Path, world: World) -> None:
    """Every rank must start at the same epoch, or the collectives would pair up different steps. A ValueError: a
    set-up problem (stages.train says it in one line), typically nodes that do not all hold rank 0's checkpoint."""
    if not same_on_all_ranks(state.epoch, world):
        raise ValueError(f"rank {world.rank}: the ranks resume {ckpt_path} at different epochs (this one: "
                         f"{state.epoch}); every node needs rank 0's checkpoint: share {ckpt_path.parent} or copy "
                         f"{CHECKPOINT_NAME} to each node")


def save(state: TrainState, ckpt_path: Path, iters_per_epoch: int) -> None:
    """The checkpoint after ``state.epoch`` epochs (rank 0 only)."""
    save_checkpoint(ckpt_path, {
        "fingerprint": state.identity, "epoch": state.epoch, "iteration": state.epoch * iters_per_epoch,
        "model": state.model.state_dict(), "ema": state.ema.ema.state_dict(),   # to the CPU: save_checkpoint
        "ema_updates": state.ema.updates, "optimizer": _optimizer_state(state.optimizer),
        "scaler": state.precision.state_dict(), "rng": _rng_state(), "history": state.history,
        "network": asdict(unwrap(state.model).config), "init": dict(state.init_report or {}),
    })


def _optimizer_state(optimizer: torch.optim.Optimizer) -> dict[str, Any]:
    """The optimizer's state_dict with its per-parameter state in parameter order, whichever step first filled
    each one in."""
    sd = optimizer.state_dict()
    return {**sd, "state": dict(sorted(sd["state"].items()))}


def _like_parameters(optimizer: torch.optim.Optimizer) -> None:
    """Loaded optimizer buffers take their parameter's memory layout (a checkpoint holds contiguous tensors; an
    uninterrupted run's momentum is channels_last where its weights are): the same values either way, and the
    same speed."""
    for param, slots in optimizer.state.items():
        for name, value in slots.items():
            if isinstance(value, torch.Tensor) and value.shape == param.shape and value.dtype == param.dtype:
                slots[name] = torch.empty_like(param).copy_(value)


def _rng_state() -> dict[str, Any]:
    return {"torch": torch.get_rng_state(), "python": random.getstate()}


def _set_rng_state(state: Mapping[str, Any]) -> None:
    torch.set_rng_state(state["torch"])
    random.setstate(_as_tuple(state["python"]))


def _as_tuple(x):
    return tuple(_as_tuple(v) for v in x) if isinstance(x, (list, tuple)) else x
