"""Benchmark: training throughput on the CPU against the reference implementation (Megvii's YOLOX 0.3.0), side by
side in one process at the CPU default's settings (batch 8, 320 px, 6 classes, YOLOX-Tiny: both 5,034,321
parameters).

    make bench-env                      # once: the reference, bench-only, in .bench-env/ (never in the venv)
    python -m bench.bench_reference     # about 2 minutes on 2 cores
    python -m bench.bench_reference --steps 8 --loop-steps 16 --workers 0 2 --profile-steps 6

Measured, in images/s:
1. the reference's bare train step: its YOLOX in training mode (forward + its own loss) + backward + SGD step;
2. our bare train step: models.network.yolox + models.yolox_loss.yolox_loss + backward + SGD step;
   1 and 2 on the same random batch, alternating step by step (the machine's load drifts alike for both), half of
   the steps before the loop run and half after it; with ``--channels-last`` also ours in NHWC (train.channels_last),
   taking its turn in the same rounds;
3. our whole ``train@2d_only`` loop (models.engine.loop.fit, measured by bench.bench_train.loop_speed on synthetic
   frames: data preparation, augmentation, EMA, LR schedule, checkpoints), with ``--channels-last`` in NHWC too;
then the ratios (the target: whole loop >= 1.2x the reference's bare step) and a cProfile of one short loop run
that says where the loop's time beyond the bare step goes.

The reference is imported from the unpacked source package (.bench-env/yolox-0.3.0, see the Makefile's bench-env
target), with the small pure-Python packages it imports (.bench-env/site) and bench/reference_shims (a stand-in for
torchvision) on sys.path: this script is the only place that adds them. Without .bench-env it prints one line
saying how to make it and exits 0.
"""

from __future__ import annotations

import argparse
import cProfile
import importlib.util
import io
import pstats
import sys
import tempfile
import time
import warnings
from pathlib import Path
from typing import Any, Callable

import torch

from bench.record import Row, add_option, write, x

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_ENV = ROOT / ".bench-env"
YOLOX_DIR = "yolox-0.3.0"
YOLOX_VERSION = "0.3.0"
SHIMS = Path(__file__).resolve().parent / "reference_shims"
PARAMETERS = 5_034_321       # YOLOX-Tiny (depth 0.33, width 0.375) with 6 classes, both implementations
NUM_CLASSES = 6
TARGET = 1.2                 # the whole loop at least 1.2x the reference's bare step


# ---------------------------------------------------------------- the bench-only environment

def env_paths(env: Path) -> list[Path]:
    """What goes on sys.path for the reference, in order: the unpacked yolox source tree and its small imports."""
    return [env / YOLOX_DIR, env / "site"]


def missing_env(env: Path) -> str | None:
    """One line saying how to make the environment, or None when it is there."""
    need = [env / ".ready", env / YOLOX_DIR / "yolox" / "__init__.py", env / "site"]
    if all(p.exists() for p in need):
        return None
    return (f"bench_reference: the reference environment {env} is missing or incomplete: make it with "
            f"`make bench-env` (nothing measured)")


def real_torchvision() -> bool:
    """Whether a torchvision other than the stand-in is importable."""
    spec = importlib.util.find_spec("torchvision")
    return spec is not None and not (spec.origin and Path(spec.origin).resolve().is_relative_to(SHIMS))


def add_reference_paths(env: Path) -> list[str]:
    """Puts the reference's paths first on sys.path, and the torchvision stand-in last unless a real torchvision
    is importable (the stand-in then stays off). Returns the entries added."""
    added = [str(p) for p in env_paths(env)]
    if not real_torchvision():
        added.append(str(SHIMS))
    for p in reversed(added):
        if p not in sys.path:
            sys.path.insert(0, p)
    return added


def import_reference(env: Path):
    """The reference's ``yolox`` package, checked to be the unpacked 0.3.0 of ``env`` (not some other install)."""
    add_reference_paths(env)
    # its head calls torch.cuda.amp.autocast, deprecated in our torch: one FutureWarning per step, not ours to fix
    warnings.filterwarnings("ignore", category=FutureWarning, module=r"yolox(\.|$)")
    import yolox

    where = Path(yolox.__file__).resolve()
    if yolox.__version__ != YOLOX_VERSION or (env / YOLOX_DIR).resolve() not in where.parents:
        raise RuntimeError(f"bench_reference: imported yolox {yolox.__version__} from {where}; expected "
                           f"{YOLOX_VERSION} from {env / YOLOX_DIR} (rebuild it with `make bench-env`)")
    return yolox


def reference_model(env: Path) -> torch.nn.Module:
    """The reference's YOLOX-Tiny with 6 classes, built the way its experiment file builds it (Exp.get_model:
    BN eps/momentum, head bias init), in training mode."""
    import_reference(env)
    from yolox.exp import Exp

    exp = Exp()
    exp.depth, exp.width, exp.num_classes = 0.33, 0.375, NUM_CLASSES   # exps/default/yolox_tiny.py + 6 classes
    return exp.get_model().train()


# ---------------------------------------------------------------- the shared random batch

def random_batch(batch: int, size: int, *, seed: int = 0, max_objects: int = 4) -> tuple[torch.Tensor,
                                                                                         list[torch.Tensor]]:
    """Images [B, 3, S, S] of 0-255 floats and our labels (one [n, 6] tensor per image: class, cx, cy, w, h in
    input pixels, range in m), 1 to ``max_objects`` small boxes per image as in AOT frames."""
    g = torch.Generator().manual_seed(seed)
    images = torch.rand(batch, 3, size, size, generator=g) * 255
    labels = []
    for _ in range(batch):
        n = int(torch.randint(1, max_objects + 1, (1,), generator=g))
        wh = 8 + torch.rand(n, 2, generator=g) * 56
        cxy = wh / 2 + torch.rand(n, 2, generator=g) * (size - wh)
        cls = torch.randint(0, NUM_CLASSES, (n, 1), generator=g).float()
        rng = 100 + torch.rand(n, 1, generator=g) * 600
        labels.append(torch.cat((cls, cxy, wh, rng), 1))
    return images, labels


def reference_targets(labels: list[torch.Tensor], max_labels: int = 120) -> torch.Tensor:
    """Our labels as the reference's training targets: [B, max_labels, 5] (class, cx, cy, w, h), zero rows pad
    (its head counts the rows whose sum is > 0), as its data loader pads them to 120."""
    out = torch.zeros(len(labels), max_labels, 5)
    for b, t in enumerate(labels):
        if len(t) > max_labels:
            raise ValueError(f"image {b}: {len(t)} boxes, more than the reference's {max_labels}")
        out[b, :len(t)] = t[:, :5]
    return out


# ---------------------------------------------------------------- the two bare train steps

def sgd(model: torch.nn.Module) -> torch.optim.SGD:
    # the same optimiser for both (lr tiny: the weights hardly move, so every timed step does the same work)
    return torch.optim.SGD(model.parameters(), lr=1e-5, momentum=0.9, nesterov=True)


def reference_step(model: torch.nn.Module, images: torch.Tensor, labels: list[torch.Tensor]) -> Callable[[], float]:
    """The reference's train step as its Trainer does it: model(images, targets)["total_loss"], backward, step."""
    opt = sgd(model)
    targets = reference_targets(labels)

    def step() -> float:
        loss = model(images, targets)["total_loss"]
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        return float(loss.detach())

    return step


def our_step(model: torch.nn.Module, images: torch.Tensor, labels: list[torch.Tensor], *,
             channels_last: bool = False) -> Callable[[], float]:
    """Our train step as models.engine.loop.fit does it, without the loop: forward, yolox_loss, backward, step;
    ``channels_last``: the model and the batch in NHWC, as train.channels_last makes them."""
    from models.decode import make_anchors
    from models.yolox_loss import yolox_loss

    if channels_last:
        model.to(memory_format=torch.channels_last)
        images = images.contiguous(memory_format=torch.channels_last)
    opt = sgd(model)
    anchors = make_anchors((images.shape[2], images.shape[3]), model.strides)

    def step() -> float:
        loss = yolox_loss(model(images).float(), labels, anchors, NUM_CLASSES)["total"]
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        return float(loss.detach())

    return step


def time_alternating(steps: dict[str, Callable[[], float]], n: int) -> dict[str, float]:
    """Seconds spent in each step function over ``n`` rounds, the functions taking turns within each round."""
    spent = dict.fromkeys(steps, 0.0)
    for _ in range(n):
        for name, fn in steps.items():
            t0 = time.perf_counter()
            loss = fn()
            spent[name] += time.perf_counter() - t0
            if not loss == loss:  # NaN
                raise FloatingPointError(f"bench_reference: {name} gave a NaN loss")
    return spent


# ---------------------------------------------------------------- the whole loop and its profile

def loop_samples(tmp: Path, steps: int, batch: int) -> list:
    """Synthetic frames at the default camera, as bench.bench_train makes them for ``steps`` steps."""
    from bench.bench_gpu import synthetic_samples

    frames = steps * batch // 2
    flights = max(1, frames // 50)
    return synthetic_samples(tmp / "synth", width=512, height=432, flights=flights,
                             seconds=max(1.0, frames / flights / 10))


# where the loop's time goes: (label, file suffix, function name), cumulative seconds of each in the profile
PROFILE_PARTS = [
    ("forward (network)", "models/network/yolox.py", "forward"),
    ("loss (yolox_loss)", "models/yolox_loss.py", "yolox_loss"),
    ("backward + SGD step", "models/device.py", "backward_and_step"),
    ("data prep (read, decode, letterbox, augment, collate)", "models/engine/loader.py", "__iter__"),
    ("EMA update", "models/engine/ema.py", "update"),
    ("EMA copy at start", "models/engine/ema.py", "__init__"),
    ("checkpoint save", "models/checkpoint.py", "save_checkpoint"),
    ("images/labels to device", "models/device.py", "images_to_device"),
    ("LR schedule", "models/engine/schedule.py", "learning_rate"),
    ("progress bar (tqdm)", "tqdm/std.py", "update"),
]


def _cumulative(stats: pstats.Stats, suffix: str, func: str) -> float:
    return sum(v[3] for (file, _, name), v in stats.stats.items()  # type: ignore[attr-defined]
               if name == func and file.replace("\\", "/").endswith(suffix))


def profile_breakdown(stats: pstats.Stats) -> list[tuple[str, float]]:
    """(label, seconds) of each part of fit, the remainder of fit last ("loop bookkeeping": loss values to
    floats, finiteness check, loss sums, model setup)."""
    total = _cumulative(stats, "models/engine/loop.py", "fit")
    rows = [(label, _cumulative(stats, suffix, func)) for label, suffix, func in PROFILE_PARTS]
    rows.append(("loop bookkeeping (rest of fit)", total - sum(s for _, s in rows)))
    return [("fit, total", total)] + rows


def profiled_loop(samples, *, steps: int, batch: int, size: int, out_dir: Path) -> pstats.Stats:
    """cProfile of one short ``train@2d_only`` loop run (workers 0: all its work is in this process)."""
    from bench.bench_train import loop_speed

    prof = cProfile.Profile()
    prof.enable()
    loop_speed(samples, steps=steps, batch=batch, size=size, workers=0, out_dir=out_dir)
    prof.disable()
    return pstats.Stats(prof, stream=io.StringIO())


# ---------------------------------------------------------------- main

def parameters(model: torch.nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())


def progress(line: str) -> None:
    print(f"  ... {line}", file=sys.stderr, flush=True)


def measure(args: argparse.Namespace, env: Path) -> dict[str, Any]:
    from bench.bench_train import loop_speed
    from models.network.yolox import build_yolox

    torch.manual_seed(0)
    ref = reference_model(env)
    ours = build_yolox(num_classes=NUM_CLASSES).train()
    counts = {"reference": parameters(ref), "ours": parameters(ours)}
    assert counts == {"reference": PARAMETERS, "ours": PARAMETERS}, \
        f"bench_reference: parameter counts {counts}, expected {PARAMETERS:,} each"
    images, labels = random_batch(args.batch, args.size)
    steps = {"reference": reference_step(ref, images, labels), "ours": our_step(ours, images, labels)}
    if args.channels_last:
        torch.manual_seed(0)
        nhwc = build_yolox(num_classes=NUM_CLASSES).train()
        steps["ours, channels_last"] = our_step(nhwc, images, labels, channels_last=True)
    time_alternating(steps, 2)                                       # warm-up
    halves = [args.steps // 2, args.steps - args.steps // 2]
    spent = [time_alternating(steps, halves[0])]
    speed = lambda sec, n: {k: n * args.batch / v for k, v in sec.items()}  # noqa: E731
    progress(f"bare steps before the loop: { {k: round(v, 2) for k, v in speed(spent[0], halves[0]).items()} }")
    out: dict[str, Any] = {"parameters": counts, "loop": {}, "loop_channels_last": {}}
    with tempfile.TemporaryDirectory() as tmp:
        samples = loop_samples(Path(tmp), max(args.loop_steps, args.profile_steps), args.batch)
        out["frames"] = len(samples)
        for w in args.workers:
            out["loop"][w] = loop_speed(samples, steps=args.loop_steps, batch=args.batch, size=args.size,
                                        workers=w, out_dir=Path(tmp) / f"ckpt{w}")
            progress(f"whole loop, workers {w}: {out['loop'][w]:.2f} images/s")
            if args.channels_last:
                out["loop_channels_last"][w] = loop_speed(
                    samples, steps=args.loop_steps, batch=args.batch, size=args.size, workers=w,
                    out_dir=Path(tmp) / f"ckpt{w}_nhwc", channels_last=True)
                progress(f"whole loop, workers {w}, channels_last: {out['loop_channels_last'][w]:.2f} images/s")
        spent.append(time_alternating(steps, halves[1]))
        out["bare_halves"] = [speed(sec, n) for sec, n in zip(spent, halves) if n]
        out["bare"] = {k: args.steps * args.batch / (spent[0][k] + spent[1][k]) for k in steps}
        if args.profile_steps:
            progress(f"profiling one loop run of {args.profile_steps} steps")
            stats = profiled_loop(samples, steps=args.profile_steps, batch=args.batch, size=args.size,
                                  out_dir=Path(tmp) / "ckpt_profile")
            out["profile"] = profile_breakdown(stats)
            out["profile_images"] = args.profile_steps * args.batch
    return out


def report(r: dict[str, Any], args: argparse.Namespace) -> list[str]:
    ref, ours = r["bare"]["reference"], r["bare"]["ours"]
    lines = [f"  parameters: reference {r['parameters']['reference']:,}, ours {r['parameters']['ours']:,}",
             f"  reference bare train step (YOLOX {YOLOX_VERSION}): {ref:6.2f} images/s",
             f"  our bare train step:                    {ours:6.2f} images/s  ({ours / ref:.2f}x the reference)",
             "    (reference / ours by half: " + "; ".join(
                 f"{h['reference']:.2f} / {h['ours']:.2f}" for h in r["bare_halves"]) + ", before / after the loop)"]
    nhwc = r["bare"].get("ours, channels_last")
    if nhwc is not None:
        lines.append(f"  our bare train step, channels_last:     {nhwc:6.2f} images/s  ({nhwc / ref:.2f}x the reference, "
                     f"{nhwc / ours:.2f}x ours in NCHW)")
    loops = [(w, loop, "") for w, loop in r["loop"].items()]
    loops += [(w, loop, ", channels_last") for w, loop in r.get("loop_channels_last", {}).items()]
    for w, loop, layout in loops:
        verdict = "meets" if loop / ref >= TARGET else "misses"
        lines.append(f"  our whole train@2d_only loop, workers {w}{layout}: {loop:6.2f} images/s  ({loop / ref:.2f}x "
                     f"the reference's bare step, {verdict} the {TARGET}x target; {loop / ours:.2f}x our bare step)")
    if "profile" in r:
        total = r["profile"][0][1]
        n = r["profile_images"]
        lines.append(f"  cProfile of one loop run, workers 0, {n} images ({total:.1f} s under the profiler, "
                     f"which inflates Python-heavy parts):")
        for label, s in r["profile"][1:]:
            lines.append(f"    {label:<56} {s:6.2f} s  {100 * s / total:5.1f} %  {1000 * s / n:7.1f} ms/image")
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.bench_reference", description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=8, help="timed bare steps of each implementation (default 8)")
    parser.add_argument("--loop-steps", type=int, default=16, help="steps of each whole-loop run (default 16)")
    parser.add_argument("--workers", type=int, nargs="+", default=[0],
                        help="data-loader workers of the loop runs (default: 0, train@2d_only's)")
    parser.add_argument("--profile-steps", type=int, default=6, help="steps of the profiled loop run (0: none)")
    parser.add_argument("--batch", type=int, default=8)
    parser.add_argument("--size", type=int, default=320)
    parser.add_argument("--threads", type=int, default=None,
                        help="torch threads (default: all the cores, as training uses them)")
    parser.add_argument("--channels-last", action="store_true",
                        help="also time our bare step and loop with train.channels_last (NHWC)")
    parser.add_argument("--bench-env", type=Path, default=DEFAULT_ENV, help="the bench-only environment")
    add_option(parser)
    args = parser.parse_args(argv)
    problem = missing_env(args.bench_env)
    if problem:
        print(problem)
        return 0
    from models.device import set_cpu_threads

    threads = set_cpu_threads()
    if args.threads:
        torch.set_num_threads(threads := args.threads)
    print(f"bench_reference: CPU, {threads} torch thread(s), torch {torch.__version__}: batch {args.batch} at "
          f"{args.size} px, {NUM_CLASSES} classes, one random batch for both bare steps")
    r = measure(args, args.bench_env)
    print("\n".join(report(r, args)))
    write(args.record, "bench_reference", rows(r, args), argv, figures=r, calibration=calibration(r, args))
    return 0


def calibration(r: dict[str, Any], args: argparse.Namespace) -> list[float]:
    """The reference's bare step as the sitting's calibration reading: only at the CPU default's settings (batch 8
    at 320 px, every core's thread), the only ones that readings of other sittings share."""
    return [r["bare"]["reference"]] if (args.batch, args.size, args.threads) == (8, 320, None) else []


def rows(r: dict[str, Any], args: argparse.Namespace) -> list[Row]:
    """The bare steps side by side, then the whole loop against the reference's bare step (target: >= 1.2x)."""
    ref = r["bare"]["reference"]
    setting = (f"batch {args.batch} at {args.size} px, {NUM_CLASSES} classes, both {PARAMETERS:,} parameters, "
               f"one random batch, alternating, {args.steps} steps each")
    reference = f"Megvii's YOLOX {YOLOX_VERSION}, bare train step: {ref:.2f} images/s"
    out = [Row(f"CPU training, bare train step (forward, loss, backward, SGD), {setting}",
               f"{r['bare']['ours']:.2f} images/s", reference, x(r["bare"]["ours"] / ref))]
    nhwc = r["bare"].get("ours, channels_last")
    if nhwc is not None:
        out.append(Row(f"CPU training, bare train step in channels_last (`train.channels_last`), {setting}",
                       f"{nhwc:.2f} images/s ({x(nhwc / r['bare']['ours'])} ours in NCHW)", reference, x(nhwc / ref)))
    loops = [(w, v, "") for w, v in r["loop"].items()]
    loops += [(w, v, " in channels_last") for w, v in r.get("loop_channels_last", {}).items()]
    for w, loop, layout in loops:
        out.append(Row(f"CPU training, our whole `train@2d_only` loop{layout}, `train.workers` {w}, {args.loop_steps} "
                       f"steps on {r['frames']} synthetic frames (the loop runs between the two halves of the bare "
                       f"steps)", f"{loop:.2f} images/s", reference, x(loop / ref),
                       f">= {TARGET}x the reference's bare step", loop / ref >= TARGET))
    return out


if __name__ == "__main__":
    sys.exit(main())
