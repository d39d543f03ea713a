"""Benchmark: the forward pass as predict@, validation and runtime@ run it (BN folded into the convs, NHWC, SPP as
repeated 5 x 5 pools) against the network as trained (NCHW, BN layers, SPP's parallel 5/9/13 pools), side by side
in one run: the ways alternate round by round on the same batch and weights, so load drift on a shared machine
enters every ratio alike. Prints images/s, the ratio to the plain model and the largest output difference.

Then the depth head both ways: on every anchor's maps (the forward as trained), or only at the detections NMS keeps
(``YOLOXHead.depth_at`` after a forward without it, what predict@ runs), ``--detections`` anchors per frame.

    python -m bench.bench_inference                 # batch 8 at 320 px, 6 rounds, a depth-head network
    python -m bench.bench_inference --batch 1 --size 640 --rounds 10
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from collections.abc import Callable

import torch
from torch import nn

from bench.record import Row, add_option, write, x

WAYS = ("as trained (NCHW, BN, parallel SPP pools)", "SPP as repeated 5x5 pools", "+ channels_last",
        "+ BN folded (what predict@ runs)")
PREDICT_WAYS = ("depth head on the whole maps", "only at the kept detections (predict@)")
# "the same outputs": float rounding of BN folding (raw maps: logits and box pixels)
TOLERANCE = {"forward": 1e-3, "depth": 1e-5}


def trained_like(depth_outputs: int = 8, seed: int = 0) -> nn.Module:
    """A YOLOX-Tiny with BN statistics away from their init (folding an identity BN would prove nothing)."""
    from models.network.yolox import build_yolox

    torch.manual_seed(seed)
    model = build_yolox(depth_outputs).eval()
    for bn in (m for m in model.modules() if isinstance(m, nn.BatchNorm2d)):
        bn.running_mean.uniform_(-0.5, 0.5)
        bn.running_var.uniform_(0.5, 2.0)
        bn.weight.data.uniform_(0.5, 1.5)
        bn.bias.data.uniform_(-0.2, 0.2)
    return model


def _set_spp_cascade(model: nn.Module, on: bool) -> nn.Module:
    from models.network.blocks import SPPBottleneck

    for m in model.modules():
        if isinstance(m, SPPBottleneck):
            m.cascade = on
    return model


def candidates(model: nn.Module) -> dict[str, tuple[nn.Module, torch.memory_format]]:
    import copy

    from models.predict import inference_model

    plain = _set_spp_cascade(copy.deepcopy(model), False)
    cascade = _set_spp_cascade(copy.deepcopy(model), True)
    nhwc = inference_model(_set_spp_cascade(copy.deepcopy(model), True), fuse=False)
    fused = inference_model(_set_spp_cascade(copy.deepcopy(model), True))
    cl = torch.channels_last
    return dict(zip(WAYS, ((plain, torch.contiguous_format), (cascade, torch.contiguous_format), (nhwc, cl),
                           (fused, cl))))


def _seconds(fn: Callable[[], object]) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


@torch.no_grad()
def measure(model: nn.Module, *, batch: int, size: int, rounds: int) -> dict[str, dict[str, float]]:
    x = torch.rand(batch, 3, size, size, generator=torch.Generator().manual_seed(1)) * 255
    ways = candidates(model)
    reference = ways[WAYS[0]][0](x)
    diff = {name: float((m(x.contiguous(memory_format=fmt)) - reference).abs().max()) for name, (m, fmt) in
            ways.items()}  # also the warm-up run of each
    times: dict[str, list[float]] = {name: [] for name in ways}
    for _ in range(rounds):
        for name, (m, fmt) in ways.items():
            xi = x.contiguous(memory_format=fmt)
            times[name].append(_seconds(lambda: m(xi)))
    return {name: {"images_per_s": batch / statistics.median(t), "max_abs_diff": diff[name]}
            for name, t in times.items()}


@torch.no_grad()
def measure_predict(model: nn.Module, *, batch: int, size: int, rounds: int,
                    detections: int) -> dict[str, dict[str, float]]:
    """The fused NHWC forward with its depth head on the whole maps, against the forward without it plus the head
    at ``detections`` anchors per frame (drawn at random: decode and NMS, the same both ways, are left out),
    alternating round by round; the largest difference of those anchors' raw depth outputs."""
    import copy

    from models.predict import captured_stems, inference_model

    fused = inference_model(_set_spp_cascade(copy.deepcopy(model), True))
    x = (torch.rand(batch, 3, size, size, generator=torch.Generator().manual_seed(1)) * 255).contiguous(
        memory_format=torch.channels_last)
    n_anchors = sum((size // s) ** 2 for s in fused.strides)
    pick = torch.randperm(n_anchors, generator=torch.Generator().manual_seed(2))[:detections]
    kept = torch.stack((torch.arange(batch).repeat_interleave(len(pick)), pick.repeat(batch)), 1)

    def whole_maps():
        return fused(x)

    def kept_only():
        with captured_stems(fused) as stems:
            fused(x, with_depth=False)
        return fused.head.depth_at(stems, kept)

    ways = dict(zip(PREDICT_WAYS, (whole_maps, kept_only)))
    full, at_kept = (fn() for fn in ways.values())   # also the warm-up run of each
    diff = float((full[kept[:, 0], kept[:, 1], -at_kept.shape[1]:] - at_kept).abs().max())
    times: dict[str, list[float]] = {name: [] for name in ways}
    for _ in range(rounds):
        for name, fn in ways.items():
            times[name].append(_seconds(fn))
    return {name: {"images_per_s": batch / statistics.median(t), "max_abs_diff": diff,
                   "kept_per_frame": float(len(pick))} for name, t in times.items()}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.bench_inference", description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, default=8)
    parser.add_argument("--size", type=int, default=320, help="square input side, a multiple of 32")
    parser.add_argument("--rounds", type=int, default=6, help="timed rounds of each way (median)")
    parser.add_argument("--detections", type=int, nargs="+", default=[10],
                        help="anchors per frame the depth head runs at, as if NMS kept them (the default's test frames "
                             "keep about 7); several: one comparison each")
    add_option(parser)
    args = parser.parse_args(argv)
    from models.device import set_cpu_threads

    threads = set_cpu_threads()
    forward = measure(trained_like(), batch=args.batch, size=args.size, rounds=args.rounds)
    base = forward[WAYS[0]]["images_per_s"]
    print(f"CPU, {threads} torch threads: forward of a batch of {args.batch} at {args.size} px, median of "
          f"{args.rounds} alternating rounds")
    for name, r in forward.items():
        print(f"  {name:44s} {r['images_per_s']:6.2f} images/s  {r['images_per_s'] / base:4.2f}x  "
              f"max |diff| {r['max_abs_diff']:.2e}")
    predict = {}
    for n in args.detections:
        predict[n] = result = measure_predict(trained_like(), batch=args.batch, size=args.size, rounds=args.rounds,
                                              detections=n)
        base = result[PREDICT_WAYS[0]]["images_per_s"]
        print(f"the forward's depth head, {result[PREDICT_WAYS[1]]['kept_per_frame']:.0f} detections kept per frame")
        for name, r in result.items():
            print(f"  {name:44s} {r['images_per_s']:6.2f} images/s  {r['images_per_s'] / base:4.2f}x  "
                  f"max |diff| {r['max_abs_diff']:.2e}")
    write(args.record, "bench_inference", rows(forward, predict, args), argv,
          figures={"forward": forward, "predict": predict})
    return 0


def rows(forward: dict, predict: dict, args: argparse.Namespace) -> list[Row]:
    """Each way against the network as trained, then the depth head at the kept detections against the whole maps:
    the target is faster with the same outputs (to float rounding)."""
    setting = (f"batch {args.batch} at {args.size} px, the same weights and batch, median of {args.rounds} "
               "alternating rounds")
    groups = [(f"forward pass, {setting}", WAYS, forward, TOLERANCE["forward"])]
    groups += [(f"the depth head at prediction, fused NHWC, {n} detections kept per frame, {setting}", PREDICT_WAYS, r,
                TOLERANCE["depth"]) for n, r in predict.items()]
    out = []
    for what, ways, result, tol in groups:
        base = result[ways[0]]["images_per_s"]
        for way in ways[1:]:
            r = result[way]
            ratio = r["images_per_s"] / base
            out.append(Row(f"{what}: {way}",
                           f"{r['images_per_s']:.2f} images/s (largest difference {r['max_abs_diff']:.1e})",
                           f"{ways[0]}: {base:.2f} images/s", x(ratio),
                           f"faster, the same outputs (to {tol:g})", ratio > 1 and r["max_abs_diff"] <= tol))
    return out


if __name__ == "__main__":
    sys.exit(main())
