"""The GPU check (``make gpu-check``): one script, no edits needed on a CUDA machine, about 10 minutes.

    python -m bench.bench_gpu                      # on a machine with a CUDA GPU
    python -m bench.bench_gpu --device cpu --width 256 --height 214 --size 128 --steps 4 --runs 3   # dry run

1. Renders a synthetic AOT tree at AOT's own camera (``aotdepth synth --width 2448 --height 2048``).
2. Trains 2D only with the project's training loop (models.engine.loop.fit: data-loader workers, fp16 autocast +
   GradScaler, channels_last) for ``--steps`` steps at 2464 px, 7 images per GPU, the paper's stretch; prints
   images/s and the peak GPU memory.
3. Times bare train steps (one fixed batch) in fp16 and fp32: the fp16/fp32 speed-up.
4. Times table 02's rows (params.yaml runtime.models) at 2464 px, FP16, batch 1 (the paper, RTX 3090: 21.5 ms
   for 2D only, about +4 ms with a depth head). Weights are random: speed does not depend on them.

Without CUDA it prints one line saying so and exits 0. Every figure printed is from the device named in its line.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from bench.record import Row, add_option, write, x


@dataclass
class RawSample:
    key: str
    image: bytes                   # PNG bytes: decoded by the data-loader workers, as from the shards
    meta: dict[str, Any] = field(default_factory=dict)


def synthetic_samples(root: Path, *, width: int, height: int, flights: int, seconds: float,
                      seed: int = 0) -> list[RawSample]:
    """Renders a synthetic AOT tree (the ``aotdepth synth`` generator) and reads its frames as training samples
    (PNG bytes and labels in the shards' JSON form); objects of an unknown class or with no box are left out."""
    from pipeline.aot.classes import class_from_id
    from pipeline.aot.groundtruth import iter_entities, load_groundtruth
    from pipeline.core.errors import AOTFormatError
    from pipeline.sources.synthetic.generate import generate

    generate(root, seed=seed, parts=["part1"], flights=flights, seconds=seconds, width=width, height=height,
             progress=False, workers=max(1, min(16, flights)))
    part = root / "part1"
    frames: dict[str, dict[str, Any]] = {}
    for ent in iter_entities(load_groundtruth(str(part / "ImageSets" / "groundtruth.json"))):
        key = f"{ent['flight_id']}/{ent['img_name']}"
        frame = frames.setdefault(key, {"width": width, "height": height, "objects": []})
        if ent.get("id") is None or not ent.get("bb"):
            continue
        try:
            cls = class_from_id(ent["id"])
        except AOTFormatError:
            continue
        x, y, w, h = (float(v) for v in ent["bb"])
        r = ent["blob"].get("range_distance_m")
        frame["objects"].append({"class": cls, "x": x, "y": y, "w": w, "h": h,
                                 "range_m": None if r is None or math.isnan(r) else float(r)})
    out = []
    for i, key in enumerate(sorted(frames)):
        png = (part / "Images" / key).read_bytes()
        out.append(RawSample(f"part1_{key.split('/')[0]}_{i:06d}", png, frames[key]))
    return out


def train_throughput(samples, *, device: str, size: int, per_gpu: int, steps: int, workers: int,
                     out_dir: Path) -> dict[str, Any]:
    """The project's training loop, fp16: images/s over the whole run (data loading, EMA, checkpoints included)."""
    from models.data import list_source
    from models.engine.train_config import TrainConfig
    from models.engine.loop import FitOptions, ShardSteps, fit
    from models.network.yolox import build_yolox

    epochs = max(1, math.ceil(steps * per_gpu / len(samples)))
    cfg = TrainConfig(input_size=size, crop=None, epochs=epochs, batch=per_gpu, warmup_epochs=min(1.0, epochs / 2),
                      no_aug_epochs=0, workers=workers, resize="stretch", device=device,
                      precision="fp16" if device.startswith("cuda") else "fp32",
                      channels_last=device.startswith("cuda"))
    torch.manual_seed(0)
    model = build_yolox()
    if device.startswith("cuda"):
        torch.cuda.reset_peak_memory_stats()
    t0 = time.perf_counter()
    summary = fit(model, ShardSteps(list_source(samples, 0)), cfg, out_dir, FitOptions(progress=False, resume=False))
    if device.startswith("cuda"):
        torch.cuda.synchronize()
    seconds = time.perf_counter() - t0
    images = sum(h["iterations"] for h in summary["history"]) * per_gpu
    return {"steps": sum(h["iterations"] for h in summary["history"]), "images": images, "seconds": seconds,
            "images_per_s": images / seconds, "precision": cfg.precision,
            "peak_gpu_mem_gib": (torch.cuda.max_memory_allocated() / 2**30) if device.startswith("cuda") else None,
            "final_loss": summary["history"][-1]["total"]}


def bare_step(samples, *, device: str, size: int, batch: int, precision: str, resize: str = "stretch",
              channels_last: bool | None = None, compile: bool = False):
    """One bare train step (forward, fp32 loss, backward, SGD) on one fixed batch, as a function of no arguments;
    ``channels_last`` None: on CUDA only; ``compile``: the network under ``torch.compile`` (the loss stays eager)."""
    from models.data import collate, prepare
    from models.decode import make_anchors
    from models.device import Precision, images_to_device, resolve_device
    from models.yolox_loss import yolox_loss
    from models.network.yolox import build_yolox

    dev = resolve_device(device)
    items = [prepare(s, i, size, aug=None, seed=0, epoch=0, resize=resize) for i, s in enumerate(samples[:batch])]
    b = collate(items, [s.key for s in samples[:batch]], grey=True)
    torch.manual_seed(0)
    channels_last = dev.type == "cuda" if channels_last is None else channels_last
    model = build_yolox().to(dev).train()
    if channels_last:
        model = model.to(memory_format=torch.channels_last)
    opt = torch.optim.SGD(model.parameters(), lr=1e-4, momentum=0.9, nesterov=True)
    net = torch.compile(model) if compile else model
    prec = Precision(dev, precision)
    anchors = make_anchors((size, size), model.strides, device=dev)
    labels = [t.to(dev) for t in b.labels]

    def step():
        x = images_to_device(b.images, dev, channels_last)
        with prec.autocast():
            raw = net(x)
        loss = yolox_loss(raw.float(), labels, anchors, 6)["total"]
        opt.zero_grad(set_to_none=True)
        prec.backward_and_step(loss, opt)

    return step


def bare_step_speed(samples, *, device: str, size: int, batch: int, precision: str, steps: int,
                    resize: str = "stretch") -> float:
    """Images/s of bare train steps (forward, fp32 loss, backward, SGD) on one fixed batch."""
    step = bare_step(samples, device=device, size=size, batch=batch, precision=precision, resize=resize)
    cuda = torch.device(device).type == "cuda"
    for _ in range(3):
        step()
    if cuda:
        torch.cuda.synchronize()
    t0 = time.perf_counter()
    for _ in range(steps):
        step()
    if cuda:
        torch.cuda.synchronize()
    return steps * batch / (time.perf_counter() - t0)


def table02_rows(*, device: str, size: int, runs: int, image: np.ndarray | None) -> list[dict[str, Any]]:
    """Table 02's rows (params.yaml runtime.models) at ``size`` px, batch 1, FP16 on CUDA."""
    from models.predict import PredictConfig
    from models.runtime import benchmark
    from models.build import build_codec, build_model
    from pipeline.core.variants import load_variants
    from pipeline.core.params import load_params

    params = load_params("params.yaml")
    variants = load_variants(params)
    rows = []
    for name, spec in params["runtime"]["models"].items():
        v = variants[spec["variant"]]
        codec = build_codec(v)
        model = build_model(v, codec)
        cfg = PredictConfig(input_size=size, resize="stretch", conf_threshold=0.01)
        r = benchmark(model, cfg, codec=codec, image=image, runs=runs, warmup=max(3, runs // 10), device=device,
                      precision="fp16" if device.startswith("cuda") else "fp32",
                      interpolation=spec.get("interpolation"))
        rows.append({"name": name, **{k: r[k] for k in ("inference_ms", "postprocess_ms", "precision", "device",
                                                        "parameters", "gflops")}})
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.bench_gpu", description=__doc__.splitlines()[0])
    parser.add_argument("--device", default="cuda", help="cuda (default) or cpu for a dry run")
    parser.add_argument("--width", type=int, default=2448)
    parser.add_argument("--height", type=int, default=2048)
    parser.add_argument("--size", type=int, default=2464, help="input side (default: the paper's 2464)")
    parser.add_argument("--per-gpu", type=int, default=7, help="images per GPU (the paper: 14 over 2 GPUs)")
    parser.add_argument("--steps", type=int, default=200, help="train steps of the loop run (default 200)")
    parser.add_argument("--bare-steps", type=int, default=15, help="bare steps per precision (default 15)")
    parser.add_argument("--workers", type=int, default=8, help="data-loader workers (default 8)")
    parser.add_argument("--flights", type=int, default=4)
    parser.add_argument("--seconds", type=float, default=3.0, help="seconds per synthetic flight at 10 Hz")
    parser.add_argument("--runs", type=int, default=100, help="timed runs per table-02 row")
    parser.add_argument("--json", default=None, help="also write the figures to this JSON file")
    add_option(parser)
    args = parser.parse_args(argv)

    if args.device.startswith("cuda") and not torch.cuda.is_available():
        print(f"bench_gpu: no CUDA device on this machine (torch {torch.__version__}): nothing measured")
        return 0
    from models.device import set_cpu_threads

    set_cpu_threads()
    cuda = args.device.startswith("cuda")
    dev_name = torch.cuda.get_device_name(0) if cuda else f"cpu ({torch.get_num_threads()} threads)"
    print(f"bench_gpu on {dev_name}, torch {torch.__version__}, {torch.cuda.device_count()} CUDA device(s)")
    results: dict[str, Any] = {"device": dev_name, "torch": torch.__version__}
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        samples = synthetic_samples(Path(tmp) / "synth", width=args.width, height=args.height,
                                    flights=args.flights, seconds=args.seconds)
        print(f"synthetic tree: {len(samples)} frames {args.width} x {args.height} in "
              f"{time.perf_counter() - t0:.0f} s")
        loop = train_throughput(samples, device=args.device, size=args.size, per_gpu=args.per_gpu,
                                steps=args.steps, workers=args.workers, out_dir=Path(tmp) / "ckpt")
        results["train_loop"] = loop
        mem = f", peak GPU memory {loop['peak_gpu_mem_gib']:.1f} GiB" if loop["peak_gpu_mem_gib"] else ""
        print(f"train loop ({loop['precision']}, {args.size} px, {args.per_gpu}/GPU, {args.workers} workers): "
              f"{loop['steps']} steps, {loop['images_per_s']:.1f} images/s{mem}, final loss {loop['final_loss']:.3f}")
        speeds = {}
        for prec in (["fp16", "fp32"] if args.device.startswith("cuda") else ["fp32", "bf16"]):
            if args.device.startswith("cuda"):
                torch.cuda.empty_cache()
            speeds[prec] = bare_step_speed(samples, device=args.device, size=args.size, batch=args.per_gpu,
                                           precision=prec, steps=args.bare_steps)
            print(f"bare train step {prec}: {speeds[prec]:.1f} images/s")
        results["bare_step_images_per_s"] = speeds
        first, second = list(speeds)
        print(f"speed-up {first}/{second}: {speeds[first] / speeds[second]:.2f}x")
        from pipeline.shards.reader import decode_png

        image = decode_png(samples[0].image, {"key": samples[0].key, **samples[0].meta})
        table02 = table02_rows(device=args.device, size=args.size, runs=args.runs, image=image)
        results["table02"] = table02
        print(f"table 02 rows at {args.size} px, batch 1 ({table02[0]['precision']}, {table02[0]['device']}); "
              f"the paper (RTX 3090, TensorRT FP16): 2D only 21.5 ms, about +4 ms with a depth head")
        for r in table02:
            print(f"  {r['name']:<20} inference {r['inference_ms']:8.2f} ms   post-processing "
                  f"{r['postprocess_ms']:7.2f} ms")
    if torch.cuda.device_count() >= 2:
        print("2 or more GPUs: the DDP path is train.launcher `torchrun --standalone --nproc_per_node N` "
              "(dvc repro train@2d_only; not timed here)")
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2, sort_keys=True) + "\n")
    write(args.record, "bench_gpu", rows(results, args), argv, figures=results,
          extra_machine={"gpu": dev_name, "gpus": torch.cuda.device_count()} if cuda else None)
    return 0


def rows(results: dict[str, Any], args: argparse.Namespace) -> list[Row]:
    """What the GPU check measured; no targets (it checks that the paper's settings run, and how fast)."""
    loop, speeds = results["train_loop"], results["bare_step_images_per_s"]
    mem = f", peak GPU memory {loop['peak_gpu_mem_gib']:.1f} GiB" if loop["peak_gpu_mem_gib"] else ""
    out = [Row(f"on {results['device']}: our training loop ({loop['precision']}, {args.size} px, {args.per_gpu} images "
               f"per GPU, {args.workers} workers, {loop['steps']} steps on {args.width} x {args.height} frames)",
               f"{loop['images_per_s']:.1f} images/s{mem}")]
    (first, a), (second, b) = speeds.items()
    out.append(Row(f"on {results['device']}: bare train step, {first} against {second}, {args.size} px, "
                   f"{args.per_gpu} images", f"{first} {a:.1f} images/s", f"{second} {b:.1f} images/s", x(a / b)))
    paper = "the paper (RTX 3090, TensorRT FP16, 2464 px): 21.5 ms for 2D only, about +4 ms with a depth head"
    for i, r in enumerate(results["table02"]):
        out.append(Row(f"on {results['device']}: table 02 row {r['name']} ({r['precision']}, {args.size} px, batch 1)",
                       f"inference {r['inference_ms']:.2f} ms, post-processing {r['postprocess_ms']:.2f} ms",
                       paper if i == 0 else ""))
    return out


if __name__ == "__main__":
    sys.exit(main())
