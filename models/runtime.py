"""Runtime benchmark of table 02_performance's rows: inference = model forward only (as prediction runs it: BN
folded into the convs, channels_last), batch 1; post-processing = decode + NMS + depth decode (+ the row's bin
interpolation). On CUDA each call is timed with CUDA events (the calls are asynchronous: wall time of the call would
time the launch only), on the CPU with perf_counter.

Every row is timed in one process, round by round (``time_rows``): in each round every row runs ``runs`` timed
calls in turn, the order rotating from round to round, and a row's figure is the median of its round medians, with
their range as its spread. A drift of the machine (another job, a clock change) then falls on every row alike
instead of on whichever row ran in its minutes, so two rows of the same network agree within the spread, and a
difference between rows means something only beyond it. Writes the runtime JSON of docs/CONTRACTS.md with the
machine it ran on (timings are measurements: they differ from run to run and from machine to machine)."""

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
    runs: int = 10                # timed calls of each row per round
    rounds: int = 9               # rounds, every row in each (its figure: the median of its round medians)
    warmup: int = 5
    device: str = "auto"          # auto | cpu | cuda | cuda:N
    precision: str = "auto"       # auto (fp16 on CUDA, fp32 on the CPU) | fp32 | fp16 (CUDA only)

    @classmethod
    def from_params(cls, runtime: Mapping[str, Any] | None, *, file: str = "params.yaml") -> "RuntimeConfig":
        from pipeline.core.params import ParamsError, config_from_section

        # models and seed are dvc.yaml's: the rows and whose checkpoints (results/checkpoints/<v>/seed<seed>)
        cfg = config_from_section(cls, runtime, "runtime", file=file, extra=("models", "seed"))
        if cfg.runs < 1 or cfg.rounds < 1 or cfg.warmup < 0:
            raise ParamsError(f"{file}: runtime: runs and rounds must be >= 1 and warmup >= 0 (runs={cfg.runs}, "
                              f"rounds={cfg.rounds}, warmup={cfg.warmup})")
        if cfg.precision not in RUNTIME_PRECISIONS:
            raise ParamsError(f"{file}: runtime.precision: expected one of {RUNTIME_PRECISIONS}, "
                              f"got {cfg.precision!r}")
        return cfg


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


@dataclass
class TimedRow:
    """One row of table 02 made ready to time: its fused model on the device, its input and what it counts."""
    name: str
    variant: str
    interpolation: str
    model: torch.nn.Module
    x: torch.Tensor
    post: Callable[[], Any]
    info: dict[str, Any]


@torch.no_grad()
def prepare_row(name: str, variant: str, model: torch.nn.Module, cfg: PredictConfig, *, codec: Any = None,
                image: np.ndarray | None = None, device: str | None = None, precision: str = "auto",
                interpolation: str | None = None) -> TimedRow:
    """``model`` (as trained: its parameters counted, then fused) on one frame (``image``: a real frame makes NMS see
    realistic candidates; default a grey frame); ``interpolation`` (a pipeline.interpolation name) adds the bin
    refinement to the post-processing."""
    from pipeline.interpolation import refine

    dev = resolve_device(device or "auto")
    prec = _precision(precision, dev)
    half = prec == "fp16"
    params = count_parameters(model)       # of the network as trained (BN layers included), as the paper counts
    gflops = count_gflops(model, cfg.input_size)
    model = inference_model(model.to(dev))  # timed as prediction runs it: BN folded, channels_last
    if half:
        model = model.half()
    frame = image if image is not None else np.full((cfg.input_size, cfg.input_size), 114, np.uint8)
    batch = collate([letterbox(frame, object_labels({}), cfg.input_size, resize=cfg.resize)], ["bench"])
    x = batch.images.to(dev, torch.float16 if half else torch.float32, memory_format=memory_format_of(model))
    raw = model(x)
    anchors = make_anchors((cfg.input_size, cfg.input_size), model.strides)

    def post():
        det = postprocess(raw.float().cpu(), anchors, model.config.num_classes, cfg)[0]
        if codec is not None and len(det.scores):
            _, probs = codec.decode(det.depth_raw.float())
            if interpolation not in (None, "none") and probs is not None:
                refine(probs.numpy(), interpolation)

    info = {"parameters": params, "gflops": round(gflops, 4), "gflops_convention": CONVENTION.format(n=cfg.input_size),
            "input_size": cfg.input_size, "device": device_name(dev), "precision": prec, "machine": machine(dev),
            "threads": torch.get_num_threads(), "torch": torch.__version__, "interpolation": interpolation or "none"}
    return TimedRow(name, variant, interpolation or "none", model, x, post, info)


@torch.no_grad()
def time_rows(rows: list[TimedRow], *, runs: int = 10, rounds: int = 9, warmup: int = 5,
              timer: Timer | None = None) -> dict[str, dict[str, Any]]:
    """Every row's inference and post-processing milliseconds, round by round (the module docstring): name ->
    the row's info plus ``inference_ms`` / ``postprocess_ms`` (medians of the round medians), their
    ``*_spread`` ([lowest, highest] round median) and ``runs`` / ``rounds``. ``timer``: the device's (tests give
    their own clock)."""
    if not rows:
        return {}
    timer = timer or Timer(rows[0].x.device)
    for row in rows:
        for _ in range(warmup):
            row.model(row.x)
            row.post()
    per_round: dict[str, dict[str, list[float]]] = {r.name: {"inference": [], "postprocess": []} for r in rows}
    for k in range(rounds):
        for row in rows[k % len(rows):] + rows[:k % len(rows)]:
            row.model(row.x)          # one untimed call: the row's weights back in the caches after the others
            if timer.cuda:
                torch.cuda.synchronize()
            per_round[row.name]["inference"].append(
                statistics.median(timer.time_ms(lambda: row.model(row.x)) for _ in range(runs)))
            per_round[row.name]["postprocess"].append(statistics.median(timer.time_ms(row.post) for _ in range(runs)))
    out = {}
    for row in rows:
        result = dict(row.info)
        for what, values in per_round[row.name].items():
            result[f"{what}_ms"] = round(statistics.median(values), 3)
            result[f"{what}_ms_spread"] = [round(min(values), 3), round(max(values), 3)]
        out[row.name] = {**result, "runs": runs, "rounds": rounds}
    return out


def write_runtime(path: str | Path, result: dict[str, Any], *, name: str, variant: str) -> None:
    """``name``: table 02's row (params.yaml runtime.models); ``variant``: the trained variant it times."""
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text(json.dumps({"name": name, "variant": variant, **result}, indent=2, sort_keys=True) + "\n")


def benchmark(model: torch.nn.Module, cfg: PredictConfig, *, codec: Any = None, image: np.ndarray | None = None,
              runs: int = 30, warmup: int = 5, device: str | None = None, precision: str = "auto",
              interpolation: str | None = None) -> dict[str, Any]:
    """One model timed alone (``runs`` calls in one round): the GPU check's and the tests' entry."""
    row = prepare_row("model", "model", model, cfg, codec=codec, image=image, device=device, precision=precision,
                      interpolation=interpolation)
    return time_rows([row], runs=runs, rounds=1, warmup=warmup)["model"]
