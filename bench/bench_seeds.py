"""Benchmark: seed variance of the default's results -- the same data and settings trained with other
``train.seed`` values, each seed's variants predicted and evaluated on the test split as ``dvc repro`` does.

    dvc repro shard                                          # once: the default's shards (data/)
    python -m bench.bench_seeds --seeds 0 1 2                # 2d_only over three seeds
    python -m bench.bench_seeds --seeds 0 1 2 --variants 2d_only direct_sl1 cls_ce ordinal
    python -m bench.bench_seeds --seeds 0 1 --set train.epochs=8 train.channels_last=true --out /tmp/epochs8.json

Each seed runs in ``<workdir>/seed-<s>/`` (``data/`` linked to the project's, ``params.yaml`` the project's with
``train.seed: s``), stage by stage in fresh processes: ``stages.train``, ``stages.predict``, ``stages.evaluate``.
A depth variant fine-tunes from ITS seed's 2d_only checkpoint, so 2d_only runs first. A seed whose metrics exist
in its folder is not run again (interrupt and rerun freely) unless the folder's inputs changed: each folder keeps
the sha256 of its params.yaml and of every file that dvc.yaml names as a dep of the train, predict and evaluate
stages (code, shards, curated tables), and a folder whose fingerprint differs has its results cleared first, so
no stale number is reused. The seed of params.yaml (0) is the committed ``dvc repro`` run: its metrics are taken from ``results/metrics/`` unless
``--rerun-committed`` (training is bit-identical on one machine, so the numbers are the same;
``tests/test_train.py`` proves it over a few hundred steps).

``--set section.key=value`` (values read as YAML, keys checked against params.yaml) studies other settings, e.g.
a longer schedule: its seeds run in ``<workdir>/<the settings>/``, every seed is trained (the committed run is of
the default's settings), and the record, which must be named with ``--out``, keeps the settings under
``overrides``; REPORT.md only shows a record without them.

The record (``--out``, default ``bench/records/seeds.json``; git tracks it) holds every seed's mAP, mAP@.5,
Fitness and MALE per variant, their mean and sample standard deviation, 2d_only's val mAP after each epoch, and
the machine it ran on; README quotes it. Minutes per seed and variant on a 2-core CPU: about 14 for 2d_only and
3 to 4 for a depth fine-tune.
"""

from __future__ import annotations

import argparse
import copy
import hashlib
import json
import os
import platform
import shlex
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import yaml

from pipeline.reporting.curves import read_curves
from pipeline.reporting.seeds import describe_overrides, seed_table, summarise

REPO = Path(__file__).resolve().parents[1]
KEYS = ("map", "map50", "fitness", "male", "male_constant")   # male_constant: the constant predictor's MALE
                                                               # on the same objects (a variant must beat it)


def machine() -> str:
    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import torch

    return f"{model}, {os.cpu_count()} cores, torch {torch.__version__}, {torch.get_num_threads()} threads"


def parse_overrides(pairs: list[str], params: dict) -> dict[str, Any]:
    """``section.key=value`` pairs, values read as YAML, each key one that params.yaml has; sorted by key."""
    out = {}
    for pair in pairs:
        key, sep, text = pair.partition("=")
        if not sep or not key:
            raise ValueError(f"--set {pair!r}: expected section.key=value, e.g. train.epochs=8")
        node: Any = params
        for part in key.split("."):
            if not isinstance(node, dict) or part not in node:
                raise ValueError(f"--set {key}: params.yaml has no such key")
            node = node[part]
        out[key] = yaml.safe_load(text)
    return dict(sorted(out.items()))


def with_overrides(params: dict, overrides: dict[str, Any]) -> dict:
    params = copy.deepcopy(params)
    for key, value in overrides.items():
        *parents, leaf = key.split(".")
        node = params
        for part in parents:
            node = node[part]
        node[leaf] = value
    return params


def study_folder(overrides: dict[str, Any]) -> str:
    """The folder name of a study's seeds: its settings, e.g. ``train.channels_last=True,train.epochs=8``."""
    return describe_overrides(overrides, sep=",").replace("/", "_").replace(" ", "")


STAGES = ("train", "predict", "evaluate")   # what a seed folder runs; their dvc.yaml deps are its inputs


def stage_inputs() -> list[Path]:
    """The project files that dvc.yaml names as deps of the train, predict and evaluate stages (folders expanded,
    templated deps left out: they are this folder's own outputs), sorted: what a seed's results depend on besides
    its params.yaml."""
    stages = yaml.safe_load((REPO / "dvc.yaml").read_text())["stages"]
    deps = {d for name in STAGES for d in (stages[name].get("do") or stages[name])["deps"] if "${" not in d}
    files = set()
    for dep in deps:
        path = REPO / dep
        files |= {f for f in path.rglob("*") if f.is_file() and "__pycache__" not in f.parts} if path.is_dir() \
            else {path}
    return sorted(files)


def inputs_fingerprint(params_text: str) -> str:
    """sha256 of a seed folder's inputs: its params.yaml and the files its stages depend on (stage_inputs; one not
    made yet counts as missing, so making it changes the fingerprint)."""
    h = hashlib.sha256(params_text.encode())
    for f in stage_inputs():
        h.update(f.relative_to(REPO).as_posix().encode() + b"\0" + (f.read_bytes() if f.is_file() else b"missing"))
    return h.hexdigest()


def prepare_seed(work: Path, seed: int, overrides: dict[str, Any] | None = None) -> Path:
    """``<work>/seed-<seed>/``: data linked to the project's, params.yaml the project's with ``train.seed`` (and the
    overrides); results of other inputs (the fingerprint) are cleared."""
    folder = work / f"seed-{seed}"
    folder.mkdir(parents=True, exist_ok=True)
    data = folder / "data"
    if not data.exists():
        os.symlink(REPO / "data", data, target_is_directory=True)
    params = with_overrides(yaml.safe_load((REPO / "params.yaml").read_text()), overrides or {})
    params["train"]["seed"] = seed
    text = yaml.safe_dump(params, sort_keys=False)
    (folder / "params.yaml").write_text(text)
    stamp, fingerprint = folder / "inputs.sha256", inputs_fingerprint(text)
    if (folder / "results").exists() and (not stamp.is_file() or stamp.read_text().strip() != fingerprint):
        print(f"bench_seeds: {folder}: its params, code or shards changed since its results; clearing them",
              flush=True)
        shutil.rmtree(folder / "results")
    stamp.write_text(fingerprint + "\n")
    return folder


def stage_argv(stage: str, variant: str) -> list[str]:
    """``<stage>@<variant>``'s arguments as dvc.yaml's cmd passes them (its paths, relative to a seed folder): the
    words after ``-m stages.<stage>``, ``${key}`` the variant."""
    cmd = yaml.safe_load((REPO / "dvc.yaml").read_text())["stages"][stage]["do"]["cmd"]
    words = shlex.split(cmd.replace("${key}", variant))
    return words[words.index(f"stages.{stage}") + 1:]


def run_stage(folder: Path, stage: str, variant: str) -> float:
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", f"stages.{stage}", *stage_argv(stage, variant)], cwd=folder,
                          env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    if done.returncode != 0:
        raise SystemExit(f"bench_seeds: {stage} --variant {variant} failed in {folder} (exit {done.returncode}):\n"
                         f"{done.stdout.strip()[-2000:]}")
    return time.perf_counter() - start


def seed_metrics(folder: Path, variant: str, *, log) -> dict:
    path = folder / "results" / "metrics" / f"{variant}.json"
    if not path.is_file():
        seconds = {s: round(run_stage(folder, s, variant), 1) for s in STAGES}
        log(f"  {folder.name} {variant}: " + ", ".join(f"{k} {v:.0f} s" for k, v in seconds.items()))
    return json.loads(path.read_text())


def val_curve(folder: Path, variant: str) -> list[float] | None:
    """Val mAP after each epoch of a training (its dvclive curves, read by pipeline.reporting.curves); None when it was
    trained without validation."""
    curve = read_curves(folder / "results" / "curves", [variant]).get(variant, {}).get("val/map")
    return None if curve is None else [value for _, value in curve]


def curve_table(record: dict) -> list[str]:
    """2d_only's learning curve in each seed: val mAP after every epoch, then test mAP."""
    curves = record.get("val_map_per_epoch") or {}
    if not any(curves.values()):
        return []
    epochs = max(len(c or []) for c in curves.values())
    test = record["variants"].get("2d_only", {}).get("per_seed", {}).get("map") or [None] * len(record["seeds"])
    pct = lambda v: "--" if v is None else f"{100 * v:.1f} %"  # noqa: E731
    lines = ["| seed | " + " | ".join(f"val mAP, epoch {e + 1}" for e in range(epochs)) + " | test mAP |",
             "|---:|" + "---:|" * (epochs + 1)]
    for seed, m in zip(record["seeds"], test):
        c = curves.get(str(seed)) or []
        lines.append(f"| {seed} | " + " | ".join(pct(c[e] if e < len(c) else None) for e in range(epochs))
                     + f" | {pct(m)} |")
    return lines


def markdown(record: dict) -> str:
    """The record as REPORT.md's seed table (pipeline.reporting.seeds.seed_table), without a single run's columns, and
    2d_only's learning curve in each seed."""
    curve = curve_table(record)
    settings = describe_overrides(record.get("overrides") or {})
    head = [f"Settings: the default's with {settings}.", ""] if settings else []
    return "\n".join(head + seed_table(record) + (["", "2d_only's learning curve:", ""] + curve if curve else []))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.bench_seeds", description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], help="train.seed values (default: 0 1 2)")
    ap.add_argument("--variants", nargs="+", default=["2d_only"], help="variants of params.yaml (default: 2d_only)")
    ap.add_argument("--workdir", type=Path, default=REPO / ".seeds", help="scratch folder (default: .seeds/)")
    ap.add_argument("--out", type=Path, default=REPO / "bench" / "records" / "seeds.json", help="the record")
    ap.add_argument("--rerun-committed", action="store_true",
                    help="train the seed of params.yaml too instead of taking results/metrics/")
    ap.add_argument("--set", nargs="+", default=[], metavar="KEY=VALUE", dest="overrides",
                    help="study other settings, e.g. train.epochs=8 (needs --out; every seed is trained)")
    args = ap.parse_args(argv)
    params = yaml.safe_load((REPO / "params.yaml").read_text())
    try:
        overrides = parse_overrides(args.overrides, params)
    except ValueError as exc:
        ap.error(str(exc))
    if overrides and args.out.resolve() == ap.get_default("out").resolve():
        ap.error("--set changes the settings: name the study's record with --out "
                 f"({ap.get_default('out').relative_to(REPO)} is the default's, which REPORT.md quotes)")
    work = args.workdir / study_folder(overrides) if overrides else args.workdir
    unknown = [v for v in args.variants if v not in params["variants"]]
    if unknown:
        ap.error(f"unknown variant(s) {unknown}; params.yaml has {sorted(params['variants'])}")
    if not (REPO / "data" / "shards" / "train" / "manifest.json").is_file():
        ap.error("no data/shards/train: run `dvc repro shard` first")
    variants = sorted(set(args.variants), key=lambda v: (v != "2d_only", args.variants.index(v)))
    if any(params["variants"][v].get("init") for v in variants) and "2d_only" not in variants:
        variants.insert(0, "2d_only")   # the depth variants fine-tune from their seed's 2d_only
    committed_seed = int(params["train"]["seed"])

    def log(msg: str) -> None:
        print(msg, flush=True)

    per_seed: dict[str, dict[str, list]] = {v: {k: [] for k in KEYS} for v in variants}
    curves: dict[str, list[float] | None] = {}
    for seed in args.seeds:
        reuse = seed == committed_seed and not args.rerun_committed and not overrides
        folder = REPO if reuse else prepare_seed(work, seed, overrides)
        for variant in variants:
            m = json.loads((REPO / "results/metrics" / f"{variant}.json").read_text()) if reuse else \
                seed_metrics(folder, variant, log=log)
            for k in KEYS:
                per_seed[variant][k].append(m.get(k))
            log(f"seed {seed} {variant}: " + ", ".join(f"{k} {m.get(k)}" for k in KEYS))
            if variant == "2d_only":
                curves[str(seed)] = val_curve(folder, variant)
    record = {"machine": machine(), "profile": params.get("profile"), "seeds": args.seeds,
              "committed_seed": committed_seed, "split": "test", "overrides": overrides,
              "variants": {v: {"per_seed": per_seed[v], "summary": {k: summarise(per_seed[v][k]) for k in KEYS}}
                           for v in variants},
              "val_map_per_epoch": curves}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(record, indent=2) + "\n")
    args.out.with_suffix(".md").write_text(markdown(record) + "\n")
    print(markdown(record))
    print(f"record: {args.out} (and {args.out.with_suffix('.md').name}); machine: {record['machine']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
