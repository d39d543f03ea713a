"""Benchmark: the labels-only curation of all three AOT parts -- ``download -> ingest -> fix_labels -> subsample
-> split -> suspects`` (its model-free checks) -- each stage's wall time and peak memory.

    python -m bench.bench_curation                    # the real counts: 1,311 / 1,312 / 1,531 flights of 120 s
    python -m bench.bench_curation --fraction 0.01    # 1 % of the flights of each part

The input is ``aotdepth synth --labels-only`` (pipeline.sources.synthetic) for part1-3: ground truth and valid
encounters only, part3 as camera 1 re-recording part1/part2 flights. ``download`` is the ``local`` source over
that tree (structure checks and MD5s, the manifest); ``ingest`` runs with ``match_manifest: false`` (no images).
Each stage runs as dvc.yaml's ``cmd`` gives it, in its own process in a scratch work folder, so its peak RSS
(``ru_maxrss`` from ``wait4``) is its own. Targets: all the stages within 3 minutes and 2 GB peak
on 2 cores, at the full size. The synthesis itself is timed too but is not a curation stage.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

from bench.record import Row, add_option, write

REPO = Path(__file__).resolve().parents[1]
REAL_FLIGHTS = {"part1": 1311, "part2": 1312, "part3": 1531}
STAGES = ("download", "ingest", "fix_labels", "subsample", "split", "suspects")
# Labels only: no trained models, so the suspects queue runs its model-free checks alone.
STAGE_ARGS = {"suspects": ["--physics-only"]}
TARGET_S, TARGET_MIB = 180.0, 2048.0   # all the stages, at the real flight counts


def stage_command(name: str) -> list[str]:
    """The stage's command as dvc.yaml gives it (dvc.yaml owns every path), run by this interpreter."""
    cmd = shlex.split(yaml.safe_load((REPO / "dvc.yaml").read_text(encoding="utf-8"))["stages"][name]["cmd"])
    if cmd[:3] != ["python", "-m", f"stages.{name}"] or any("${" in a for a in cmd):
        raise SystemExit(f"bench_curation: dvc.yaml: stage {name}'s cmd is not a plain `python -m stages.{name} ...`")
    return [sys.executable, *cmd[1:], *STAGE_ARGS.get(name, [])]


def run_stage(name: str, work: Path) -> dict:
    """One stage in a fresh process: wall seconds and peak RSS (MiB) of that process alone."""
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    start = time.perf_counter()
    proc = subprocess.Popen(stage_command(name), cwd=work, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    out = proc.stdout.read()
    _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    wall = time.perf_counter() - start
    if proc.returncode != 0:
        raise SystemExit(f"bench_curation: stage {name} failed (exit {proc.returncode}): {out.strip()[-500:]}")
    return {"stage": name, "seconds": round(wall, 2), "peak_rss_mib": round(usage.ru_maxrss / 1024, 1),
            "output": out.strip().splitlines()[-1] if out.strip() else ""}


def rows(result: dict, args: argparse.Namespace) -> list[Row]:
    """The curation's total against its target (at the real flight counts only), each stage's share in the text."""
    full = args.fraction == 1 and args.seconds == 120
    stages = ", ".join(f"{r['stage']} {r['seconds']:.1f} s" for r in result["stages"])
    top = max(result["stages"], key=lambda r: r["peak_rss_mib"])
    what = (f"labels-only curation of part1-3, {result['flights']:,} flights x {args.seconds:g} s "
            f"({sum(result['groundtruth_mib'].values()):,.1f} MiB of ground truth), each stage in its own process")
    ours = f"{result['curation_seconds']:.1f} s ({stages}); peak {top['peak_rss_mib']:,.0f} MiB ({top['stage']})"
    out = [Row(what, ours,
               target=f"within {TARGET_S / 60:g} min and {TARGET_MIB / 1024:g} GB" + ("" if full else
                                                                                      " (at the real counts only)"),
               met=(result["curation_seconds"] <= TARGET_S and top["peak_rss_mib"] <= TARGET_MIB) if full else None)]
    if result["synth_seconds"] is not None:
        out.append(Row(f"the curation's input, `aotdepth synth --labels-only` of {result['flights']:,} flights x "
                       f"{args.seconds:g} s",
                       f"{result['synth_seconds']:.1f} s"))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.bench_curation", description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--fraction", type=float, default=1.0, help="share of the real flight counts (default: 1)")
    ap.add_argument("--seconds", type=float, default=120.0, help="length of each flight (default: %(default)s)")
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--workers", type=int, default=2, help="synthesis processes (default: %(default)s)")
    ap.add_argument("--workdir", type=Path, help="keep the tree and outputs here (default: a temporary folder)")
    ap.add_argument("--reuse-tree", action="store_true",
                    help="with --workdir: reuse the tree an earlier run made there with the same settings")
    ap.add_argument("--json", type=Path, help="also write the figures to this JSON file")
    add_option(ap)
    args = ap.parse_args(argv)
    if not 0 < args.fraction <= 1:
        ap.error(f"--fraction {args.fraction}: must lie in (0, 1]")
    flights = sum(max(1, round(n * args.fraction)) for n in REAL_FLIGHTS.values())
    with tempfile.TemporaryDirectory() as tmp:
        work = args.workdir or Path(tmp)
        tree = work / "tree"
        from pipeline.sources.synthetic import generate

        settings = {"seed": args.seed, "flights": flights, "seconds": args.seconds}
        stamp = work / "tree.json"   # what the tree in the work folder was made with
        synth_s = None
        if not (args.reuse_tree and stamp.is_file() and json.loads(stamp.read_text()) == settings):
            stamp.unlink(missing_ok=True)
            start = time.perf_counter()
            generate(tree, seed=args.seed, parts=list(REAL_FLIGHTS), flights=flights, seconds=args.seconds,
                     images=False, workers=args.workers, progress=True)
            synth_s = round(time.perf_counter() - start, 1)
            stamp.write_text(json.dumps(settings) + "\n")
        gt_mib = {p: round((tree / p / "ImageSets/groundtruth.json").stat().st_size / 2**20, 1) for p in REAL_FLIGHTS}
        params = yaml.safe_load((REPO / "params.yaml").read_text())
        params["download"].update(source="local", out="data/raw")
        params["download"]["local"].update(root=str(tree), parts=list(REAL_FLIGHTS), partial=True, flights=None)
        params["ingest"]["match_manifest"] = False
        from pipeline.sources.synthetic.camera import DEFAULT_HFOV_DEG
        params["suspects"]["hfov_deg"] = DEFAULT_HFOV_DEG   # the generator's camera (the source reads as local)
        (work / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
        stages = [run_stage(s, work) for s in STAGES]
        split = json.loads((work / "data/curated/split_metrics.json").read_text())
    total_s = sum(r["seconds"] for r in stages)
    result = {"fraction": args.fraction, "flights": flights, "seconds_per_flight": args.seconds,
              "groundtruth_mib": gt_mib, "synth_seconds": synth_s, "stages": stages,
              "curation_seconds": round(total_s, 2), "peak_rss_mib": max(r["peak_rss_mib"] for r in stages),
              "split_flights": split["flights"], "cross_part_flights": split["cross_part_flights"],
              "load_avg_1min": round(os.getloadavg()[0], 2)}
    print(f"{flights} flights x {args.seconds:g} s (fraction {args.fraction:g}); ground truth MiB {gt_mib}; "
          f"synth {'reused' if synth_s is None else f'{synth_s:.1f} s'}")
    print(f"{'stage':12s} {'wall s':>8s} {'peak MiB':>9s}")
    for r in stages:
        print(f"{r['stage']:12s} {r['seconds']:8.2f} {r['peak_rss_mib']:9.1f}")
    print(f"{'curation':12s} {total_s:8.2f} {result['peak_rss_mib']:9.1f}")
    if args.json:
        args.json.write_text(json.dumps(result, indent=2) + "\n")
    write(args.record, "bench_curation", rows(result, args), argv, figures=result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
