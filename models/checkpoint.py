"""Checkpoints: written atomically once per epoch, loaded safely (weights_only), and partial weight loading
for initialisation (a 2D-only checkpoint into a depth model, or official COCO YOLOX-Tiny weights).

A checkpoint's bytes are a function of its values alone, never of the process's history, so that a run resumed
after a kill writes the file an uninterrupted run writes: every tensor is saved contiguous, on the CPU, as the
whole of its storage (copied where it is not: no view into another tensor's storage, no stride the process
happened to choose, such as a momentum buffer's channels_last in one run and not after a resume), and the pickle
carries no memo (pickle refers back to an object it has already written by identity: a key string unpickled on
resume is another object than the same literal in a fresh process, and the two files then differ).
"""

from __future__ import annotations

import io
import pickle
import types
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch
from torch import nn

from pipeline.core.atomic import write_bytes_atomic

CHECKPOINT_NAME = "last.pt"
FORMAT_VERSION = 1


class _MemolessPickler(pickle.Pickler):
    """pickle in "fast" mode: no memo, every object written out in full where it occurs."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.fast = True


_MEMOLESS = types.ModuleType("memoless_pickle")   # torch.save's pickle_module: only its Pickler is used
_MEMOLESS.Pickler = _MemolessPickler


def canonical(value: Any) -> Any:
    """``value`` with every tensor contiguous on the CPU and the sole user of its storage (copied where it is not)
    and every container rebuilt (dict order kept)."""
    if isinstance(value, torch.Tensor):
        t = value.detach()
        if t.device.type == "cpu" and t.stride() == _row_major(t.shape) and t.storage_offset() == 0 \
                and t.untyped_storage().nbytes() == t.nbytes:
            return t
        return t.to("cpu", copy=True, memory_format=torch.contiguous_format)
    if isinstance(value, Mapping):
        return {k: canonical(v) for k, v in value.items()}
    if type(value) in (list, tuple):
        return type(value)(canonical(v) for v in value)
    return value


def _row_major(shape: torch.Size) -> tuple[int, ...]:
    """The strides a fresh contiguous tensor of ``shape`` has (``is_contiguous`` also passes other strides where a
    dimension is 1, which a process's history then decides)."""
    return torch.empty(shape, device="meta").stride()


def checkpoint_bytes(state: Mapping[str, Any]) -> bytes:
    """The file ``save_checkpoint`` writes for ``state``."""
    buf = io.BytesIO()
    torch.save(canonical({"format_version": FORMAT_VERSION, **state}), buf, pickle_module=_MEMOLESS)
    return buf.getvalue()


def save_checkpoint(path: str | Path, state: Mapping[str, Any]) -> None:
    """Serialised in memory (its size is then known: a full disk is named with the space it needs), then written
    through a temporary name and a rename: an interruption never leaves a half-written last.pt."""
    write_bytes_atomic(path, checkpoint_bytes(state))


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    return torch.load(path, map_location="cpu", weights_only=True)


def load_matching(model: nn.Module, state_dict: Mapping[str, torch.Tensor], *,
                  skip_prefixes: tuple[str, ...] = ()) -> dict[str, Any]:
    """Copy every tensor whose name and shape match; report what was loaded, skipped and left at its init."""
    own = model.state_dict()
    loaded, mismatched, unknown, skipped = [], [], [], []
    for name, tensor in state_dict.items():
        if name not in own:
            unknown.append(name)
        elif any(name.startswith(p) for p in skip_prefixes):
            skipped.append(name)
        elif own[name].shape != tensor.shape:
            mismatched.append(name)
        else:
            own[name] = tensor
            loaded.append(name)
    model.load_state_dict(own)
    fresh = sorted(set(own) - set(loaded))
    return {
        "loaded": len(loaded),
        "total": len(own),
        "shape_mismatch": sorted(mismatched),
        "not_in_model": sorted(unknown),
        "skipped": sorted(skipped),
        "left_at_init": fresh,
    }


def init_from_checkpoint(model: nn.Module, path: str | Path) -> dict[str, Any]:
    """Initialise from one of our checkpoints: its EMA weights (those the predictions come from)."""
    ckpt = load_checkpoint(path)
    report = load_matching(model, ckpt.get("ema") or ckpt["model"])
    return {"source": str(path), **report}


def load_coco_weights(model: nn.Module, path: str | Path, *, keep_class_layers: bool = False) -> dict[str, Any]:
    """Official COCO YOLOX-Tiny weights (a file the user owns, ``{"model": state_dict}``): everything but the class
    predictors, which are re-initialised for our 6 classes. ``keep_class_layers``: load those too (a model built
    with COCO's 80 classes: tests/test_coco_weights.py checks Megvii's model that way, key for key)."""
    ckpt = torch.load(path, map_location="cpu", weights_only=True)
    skip = () if keep_class_layers else ("head.cls_preds.",)
    report = load_matching(model, ckpt.get("model", ckpt), skip_prefixes=skip)
    if not keep_class_layers:
        model.head.reset_class_layers()
    return {"source": str(path), "coco": True, **report}
