"""Runtime benchmark of a variant (table 02_performance): inference = model forward only, batch 1; post-processing
= decode + NMS + depth decode. Median over repeated runs after warm-up; CUDA FP16 when available, else CPU FP32.
Writes the runtime JSON of docs/CONTRACTS.md (timings are measurements: they differ from run to run)."""

from __future__ import annotations

import json
import os
import statistics
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from models.data import collate, letterbox, object_labels
from models.decode import make_anchors
from models.info import CONVENTION, count_gflops
from models.network.yolox import count_parameters
from models.predict import PredictConfig, postprocess


def _median_ms(fn: Callable[[], Any], runs: int, warmup: int, sync: Callable[[], None]) -> float:
    for _ in range(warmup):
        fn()
    sync()
    times = []
    for _ in range(runs):
        t = time.perf_counter()
        fn()
        sync()
        times.append((time.perf_counter() - t) * 1000)
    return statistics.median(times)


def device_name(device: torch.device) -> str:
    if device.type == "cuda":
        return torch.cuda.get_device_name(device)
    return f"cpu ({torch.get_num_threads()} threads, {os.cpu_count()} cores)"


@torch.no_grad()
def benchmark(model: torch.nn.Module, cfg: PredictConfig, *, codec: Any = None, image: np.ndarray | None = None,
              runs: int = 50, warmup: int = 10, device: str | None = None,
              interpolation: str | None = None) -> dict[str, Any]:
    """Times one frame (``image``: a real frame makes NMS see realistic candidates; default a grey frame).

    ``interpolation`` (a pipeline.interpolation name) adds the bin refinement to the post-processing time.
    """
    from pipeline.interpolation import refine

    dev = torch.device(device or ("cuda" if torch.cuda.is_available() else "cpu"))
    half = dev.type == "cuda"
    params = count_parameters(model)
    gflops = count_gflops(model, cfg.input_size)
    model = model.to(dev).eval()
    if half:
        model = model.half()
    frame = image if image is not None else np.full((cfg.input_size, cfg.input_size), 114, np.uint8)
    batch = collate([letterbox(frame, object_labels({}), cfg.input_size)], ["bench"])
    x = batch.images.to(dev, torch.float16 if half else torch.float32)
    sync = torch.cuda.synchronize if dev.type == "cuda" else (lambda: None)
    inference_ms = _median_ms(lambda: model(x), runs, warmup, sync)
    raw = model(x)
    anchors = make_anchors((cfg.input_size, cfg.input_size), model.strides)

    def post():
        det = postprocess(raw.float().cpu(), anchors, model.config.num_classes, cfg)[0]
        if codec is not None and len(det.scores):
            _, probs = codec.decode(det.depth_raw.float())
            if interpolation not in (None, "none") and probs is not None:
                refine(probs.numpy(), interpolation)

    postprocess_ms = _median_ms(post, runs, warmup, sync)
    return {
        "parameters": params, "gflops": round(gflops, 4), "gflops_convention": CONVENTION.format(n=cfg.input_size),
        "input_size": cfg.input_size, "device": device_name(dev), "precision": "fp16" if half else "fp32",
        "inference_ms": round(inference_ms, 3), "postprocess_ms": round(postprocess_ms, 3), "runs": runs,
        "interpolation": interpolation or "none",
    }


def write_runtime(path: str | Path, variant: str, result: dict[str, Any]) -> None:
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text(json.dumps({"variant": variant, **result}, indent=2, sort_keys=True) + "\n")
