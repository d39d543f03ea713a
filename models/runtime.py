"""Runtime benchmark of a variant (table 02_performance): inference = model forward only (as predict@ runs it: BN
folded into the convs, channels_last), batch 1; post-processing
= decode + NMS + depth decode. Median over repeated runs after warm-up; on CUDA each run is timed with CUDA events
(the calls are asynchronous: wall time of the call would time the launch only), on the CPU with perf_counter.
Writes the runtime JSON of docs/CONTRACTS.md with the machine it ran on (timings are measurements: they differ
from run to run and from machine to machine)."""

from __future__ import annotations

import json
import os
import platform
import statistics
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from models.data import collate, letterbox, object_labels
from models.decode import make_anchors
from models.device import DeviceError, Timer, resolve_device
from models.info import CONVENTION, count_gflops
from models.network.yolox import count_parameters
from models.predict import PredictConfig, inference_model, memory_format_of, postprocess

RUNTIME_PRECISIONS = ("auto", "fp32", "fp16")


@dataclass(frozen=True)
class RuntimeConfig:
    runs: int = 30
    warmup: int = 5
    device: str = "auto"          # auto | cpu | cuda | cuda:N
    precision: str = "auto"       # auto (fp16 on CUDA, fp32 on the CPU) | fp32 | fp16 (CUDA only)

    @classmethod
    def from_params(cls, runtime: Mapping[str, Any] | None, *, file: str = "params.yaml") -> "RuntimeConfig":
        from pipeline.core.params import ParamsError, config_from_section

        # models and seed are dvc.yaml's: the rows and whose checkpoints (results/checkpoints/<v>/seed<seed>)
        cfg = config_from_section(cls, runtime, "runtime", file=file, extra=("models", "seed"))
        if cfg.runs < 1 or cfg.warmup < 0:
            raise ParamsError(f"{file}: runtime: runs must be >= 1 and warmup >= 0 (runs={cfg.runs}, "
                              f"warmup={cfg.warmup})")
        if cfg.precision not in RUNTIME_PRECISIONS:
            raise ParamsError(f"{file}: runtime.precision: expected one of {RUNTIME_PRECISIONS}, "
                              f"got {cfg.precision!r}")
        return cfg


def _median_ms(fn: Callable[[], Any], runs: int, warmup: int, timer: Timer) -> float:
    for _ in range(warmup):
        fn()
    if timer.cuda:
        torch.cuda.synchronize()
    return statistics.median(timer.time_ms(fn) for _ in range(runs))


def cpu_model() -> str:
    """The CPU's model name (/proc/cpuinfo on Linux, else what platform knows)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown cpu"


def machine(device: torch.device) -> str:
    """What ran the benchmark: the CPU model and core count, plus the GPU's name on CUDA."""
    cpu = f"{cpu_model()} ({os.cpu_count()} cores)"
    return f"{torch.cuda.get_device_name(device)}; {cpu}" if device.type == "cuda" else cpu


def device_name(device: torch.device) -> str:
    if device.type == "cuda":
        return torch.cuda.get_device_name(device)
    return f"cpu ({torch.get_num_threads()} threads, {os.cpu_count()} cores)"


def _precision(precision: str, dev: torch.device) -> str:
    if precision == "auto":
        return "fp16" if dev.type == "cuda" else "fp32"
    if precision == "fp16" and dev.type != "cuda":
        raise DeviceError("runtime.precision fp16 needs a CUDA device; use auto or fp32")
    return precision


@torch.no_grad()
def benchmark(model: torch.nn.Module, cfg: PredictConfig, *, codec: Any = None, image: np.ndarray | None = None,
              runs: int = 30, warmup: int = 5, device: str | None = None, precision: str = "auto",
              interpolation: str | None = None) -> dict[str, Any]:
    """Times one frame (``image``: a real frame makes NMS see realistic candidates; default a grey frame).

    ``interpolation`` (a pipeline.interpolation name) adds the bin refinement to the post-processing time.
    """
    from pipeline.interpolation import refine

    dev = resolve_device(device or "auto")
    prec = _precision(precision, dev)
    half = prec == "fp16"
    params = count_parameters(model)       # of the network as trained (BN layers included), as the paper counts
    gflops = count_gflops(model, cfg.input_size)
    model = inference_model(model.to(dev))  # timed as predict@ runs it: BN folded, channels_last
    if half:
        model = model.half()
    frame = image if image is not None else np.full((cfg.input_size, cfg.input_size), 114, np.uint8)
    batch = collate([letterbox(frame, object_labels({}), cfg.input_size, resize=cfg.resize)], ["bench"])
    x = batch.images.to(dev, torch.float16 if half else torch.float32, memory_format=memory_format_of(model))
    timer = Timer(dev)
    inference_ms = _median_ms(lambda: model(x), runs, warmup, timer)
    raw = model(x)
    anchors = make_anchors((cfg.input_size, cfg.input_size), model.strides)

    def post():
        det = postprocess(raw.float().cpu(), anchors, model.config.num_classes, cfg)[0]
        if codec is not None and len(det.scores):
            _, probs = codec.decode(det.depth_raw.float())
            if interpolation not in (None, "none") and probs is not None:
                refine(probs.numpy(), interpolation)

    postprocess_ms = _median_ms(post, runs, warmup, timer)
    return {
        "parameters": params, "gflops": round(gflops, 4), "gflops_convention": CONVENTION.format(n=cfg.input_size),
        "input_size": cfg.input_size, "device": device_name(dev), "precision": prec,
        "machine": machine(dev), "threads": torch.get_num_threads(), "torch": torch.__version__,
        "inference_ms": round(inference_ms, 3), "postprocess_ms": round(postprocess_ms, 3), "runs": runs,
        "interpolation": interpolation or "none",
    }


def write_runtime(path: str | Path, result: dict[str, Any], *, name: str, variant: str) -> None:
    """``name``: table 02's row (params.yaml runtime.models); ``variant``: the trained variant it times."""
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text(json.dumps({"name": name, "variant": variant, **result}, indent=2, sort_keys=True) + "\n")
