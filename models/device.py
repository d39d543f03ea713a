"""Where and in what precision the network runs: ``device`` auto | cpu | cuda | cuda:N, ``precision`` fp32 | fp16 |
bf16 (torch autocast; a GradScaler for fp16) | auto (what the device runs natively: fp16 on CUDA, bf16 on a CPU
with bf16 instructions, else fp32), optional channels_last, and timing that waits for the device.

Only the network's forward pass runs under autocast: the loss (SimOTA costs, IoU, log-softmax of depth bins, the
ordinal loss) is computed from the outputs cast to fp32, so those parts never see half precision.
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import torch

DEVICES_HELP = "auto | cpu | cuda | cuda:N"
PRECISIONS = ("fp32", "fp16", "bf16", "auto")
# CPU flags of native bf16 arithmetic (/proc/cpuinfo): without them oneDNN emulates bf16, slower than fp32.
BF16_CPU_FLAGS = ("avx512_bf16", "amx_bf16")
DTYPES = {"fp16": torch.float16, "bf16": torch.bfloat16}


class DeviceError(ValueError):
    """A device or precision that this machine cannot give: one line, no traceback."""


def resolve_device(name: str, *, local_rank: int | None = None) -> torch.device:
    """``auto`` = CUDA when present; under torchrun a bare ``cuda`` (or auto) means this rank's GPU."""
    name = str(name).strip().lower()
    if name == "auto":
        name = "cuda" if torch.cuda.is_available() else "cpu"
    if name == "cpu":
        return torch.device("cpu")
    if name == "cuda" or name.startswith("cuda:"):
        if not torch.cuda.is_available():
            raise DeviceError(f"device {name!r} asked for, but this machine has no CUDA device "
                              f"(torch {torch.__version__}); use device: cpu or auto")
        if name == "cuda":
            index = local_rank or 0
        else:
            try:
                index = int(name.split(":", 1)[1])
            except ValueError:
                raise DeviceError(f"device {name!r}: expected {DEVICES_HELP}") from None
        if not 0 <= index < torch.cuda.device_count():
            raise DeviceError(f"device cuda:{index} asked for, but this machine has "
                              f"{torch.cuda.device_count()} CUDA device(s)")
        return torch.device("cuda", index)
    raise DeviceError(f"device {name!r}: expected {DEVICES_HELP}")


def cpu_has_native_bf16(cpuinfo: str = "/proc/cpuinfo") -> bool:
    """Whether this CPU computes bf16 natively (``BF16_CPU_FLAGS``); False where the flags cannot be read."""
    try:
        with open(cpuinfo, encoding="utf-8", errors="replace") as fh:
            for line in fh:
                if line.startswith("flags"):
                    return any(flag in line.split() for flag in BF16_CPU_FLAGS)
    except OSError:
        pass
    return False


def check_precision(precision: str, device: torch.device) -> str:
    """``precision`` as it runs on ``device``: ``auto`` resolved (fp16 on CUDA, bf16 on a CPU with native bf16,
    else fp32), an impossible one refused."""
    if precision == "auto":
        return "fp16" if device.type == "cuda" else "bf16" if cpu_has_native_bf16() else "fp32"
    if precision not in PRECISIONS:
        raise DeviceError(f"precision {precision!r}: expected one of {', '.join(PRECISIONS)}")
    if precision == "fp16" and device.type != "cuda":
        raise DeviceError("precision fp16 needs a CUDA device (CPU autocast is bf16 only); use bf16 or fp32")
    return precision


@dataclass
class Precision:
    """Autocast for the forward pass and the matching loss scaling (fp16 only)."""
    device: torch.device
    precision: str = "fp32"

    def __post_init__(self):
        self.precision = check_precision(self.precision, self.device)
        self.scaler = torch.amp.GradScaler("cuda") if self.precision == "fp16" else None

    def autocast(self) -> contextlib.AbstractContextManager:
        if self.precision == "fp32":
            return contextlib.nullcontext()
        return torch.autocast(self.device.type, dtype=DTYPES[self.precision])

    def backward_and_step(self, loss: torch.Tensor, optimizer: torch.optim.Optimizer) -> None:
        if self.scaler is None:
            loss.backward()
            optimizer.step()
            return
        self.scaler.scale(loss).backward()
        self.scaler.step(optimizer)  # skips the step when the scaled gradients overflowed
        self.scaler.update()

    def state_dict(self) -> dict[str, Any]:
        return {} if self.scaler is None else self.scaler.state_dict()

    def load_state_dict(self, state: dict[str, Any] | None) -> None:
        if self.scaler is not None and state:
            self.scaler.load_state_dict(state)


def to_device(model: torch.nn.Module, device: torch.device, channels_last: bool = False) -> torch.nn.Module:
    model = model.to(device)
    return model.to(memory_format=torch.channels_last) if channels_last else model


def images_to_device(images: torch.Tensor, device: torch.device, channels_last: bool = False) -> torch.Tensor:
    """uint8 [B, 1, S, S] (or float [B, 3, S, S]) -> float32 [B, 3, S, S] 0-255 on the device: the grey channel
    is copied to 3 there, so a third of the bytes cross the bus."""
    x = images.to(device, non_blocking=True)
    if x.dtype == torch.uint8:
        x = x.float()
    if x.shape[1] == 1:
        x = x.expand(-1, 3, -1, -1)
    x = x.contiguous(memory_format=torch.channels_last if channels_last else torch.contiguous_format)
    return x


def set_cpu_threads(local_world_size: int = 1) -> int:
    """All the cores for torch, shared between the processes of one machine (no oversubscription), unless
    OMP_NUM_THREADS says how many: the user's choice, or torchrun's 1 per process. It matters where the cores
    seen are not this process's share (two torchrun "nodes" on one machine) and for bit-identical runs across
    launch layouts (tests/test_multinode.py: the thread count changes the rounding)."""
    explicit = os.environ.get("OMP_NUM_THREADS", "")
    n = int(explicit) if explicit.isdigit() and int(explicit) > 0 else \
        max(1, (os.cpu_count() or 1) // max(1, local_world_size))
    torch.set_num_threads(n)
    return n


class Timer:
    """Milliseconds of a call: CUDA events on a GPU (its calls are asynchronous), perf_counter on the CPU."""

    def __init__(self, device: torch.device):
        self.cuda = device.type == "cuda"

    def time_ms(self, fn: Callable[[], Any]) -> float:
        if self.cuda:
            start, end = torch.cuda.Event(enable_timing=True), torch.cuda.Event(enable_timing=True)
            start.record()
            fn()
            end.record()
            end.synchronize()
            return float(start.elapsed_time(end))
        t = time.perf_counter()
        fn()
        return (time.perf_counter() - t) * 1000
