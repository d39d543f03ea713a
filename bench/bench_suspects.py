"""Benchmark: the suspects queue measured on planted label defects with a known truth, beside cleanlab's ObjectLab
on its own, on the same tree and the same predictions.

    python -m bench.bench_suspects                       # the default tree with profiles/planted.yaml's defects
    python -m bench.bench_suspects --write-docs          # ... and its table into docs/REVIEW.md
    python -m bench.bench_suspects --epochs 2 --folds 2  # a quicker, weaker detector

In a scratch folder (``--workdir``, else a temporary one): params.yaml is the project's with profiles/planted.yaml
merged (the planted defects, val and test predictions) and the registry reduced to the detector (``2d_only``, one
seed); the curation stages run as dvc.yaml's cmds (``download`` ... ``shard``); the detector trains on the train
split (models.train.train_variant) and predicts val and test; cross-fitting (models/crossfit.py) trains ``--folds``
detectors on folds of the train flights, each scoring the flights it did not see; then the ``suspects`` stage runs
with every check. cleanlab's ``get_label_quality_scores`` ranks the same curated frames with the same predictions
(lowest quality first) and ``find_label_issues`` flags some of them.

Reported per kind of defect (pipeline/review/measure.py): recall within the first K items for K = 1 %, 2 % and 5 %
of the curated object-frames and 2x the planted events, average precision, hits among the first 50; precision in
the first 50. An item is a queue row (ours) or an image (cleanlab's). Then the restore test: the first 2x-planted
rows' suggested decisions accepted blindly (pipeline/review/accept.py), fix_labels and subsample re-run, and how
many planted defects came back to their true value against how many clean labels changed. The wall time of each
part, cross-fitting's against the detector's own training, measured in the same run.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import polars as pl
import yaml

from bench.record import Row, add_option, write, x

REPO = Path(__file__).resolve().parents[1]
CURATION = ("download", "ingest", "fix_labels", "subsample", "split", "shard")
DETECTOR = "2d_only"
SEED = 0
TWO_D = ("class_frame", "class_track", "box_shift", "box_scale", "box_placeholder", "overlooked", "spurious",
         "id_switch")
RANGE = ("range_frame", "range_stretch", "range_track_scale", "range_track_offset")
DOC = REPO / "docs" / "REVIEW.md"
BEGIN, END = "<!-- bench_suspects: begin -->", "<!-- bench_suspects: end -->"


def scratch_params(folds: int, epochs: int | None) -> dict:
    from pipeline.core.profiles import deep_merge

    params = yaml.safe_load((REPO / "params.yaml").read_text(encoding="utf-8"))
    params = deep_merge(params, yaml.safe_load((REPO / "profiles" / "planted.yaml").read_text(encoding="utf-8")))
    params["profile"] = "planted + bench_suspects"
    params["variants"] = {DETECTOR: params["variants"][DETECTOR]}
    params["depth_variants"] = []
    params["seeds"] = [SEED]
    params["train"]["val_split"] = None        # no validation curves: the bench reads the predictions only
    if epochs is not None:
        params["train"]["epochs"] = epochs
    params["suspects"].update(crossfit_folds=folds, detector_variant=DETECTOR, seed=SEED)
    params["fix_labels"]["decisions"] = "review/decisions.csv"
    return params


def stage_argv(name: str) -> list[str]:
    """The stage's cmd in dvc.yaml (the plain stages: no foreach), as ``python -m stages.<name> ...``."""
    cmd = yaml.safe_load((REPO / "dvc.yaml").read_text(encoding="utf-8"))["stages"][name]["cmd"]
    words = shlex.split(cmd)
    return words[words.index("-m") + 1:]


def run_stage(name: str, work: Path, *extra: str) -> float:
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    start = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", *stage_argv(name), *extra], cwd=work, env=env,
                          capture_output=True, text=True)
    if proc.returncode:
        raise SystemExit(f"bench_suspects: stage {name} failed ({proc.returncode}): {proc.stderr.strip()[-800:]}")
    return time.perf_counter() - start


def train_detector(work: Path) -> float:
    """The detector on the whole train split, then its val and test predictions (as features@ would write)."""
    from models.predict import predict_checkpoint, predict_settings
    from models.train import train_variant
    from pipeline.core.variants import get_variant

    params = work / "params.yaml"
    variant = get_variant(DETECTOR, params, seed=SEED)
    ckpt = work / "results" / "checkpoints" / DETECTOR / f"seed{SEED}"
    start = time.perf_counter()
    train_variant(variant, work / "data" / "shards" / "train", ckpt, resume=False, progress=False, seed=SEED)
    cfg, splits = predict_settings(params, variant)
    predict_checkpoint(variant, ckpt / "last.pt", work / "data" / "shards",
                       work / "results" / "predictions" / DETECTOR / f"seed{SEED}", cfg, splits, "bench")
    return time.perf_counter() - start


def cleanlab_ranking(work: Path) -> tuple[list[dict], list[dict]]:
    """cleanlab on its own: every curated frame the predictions score (val/test, and train out of sample), ranked
    by ``get_label_quality_scores`` (lowest first, ties by key), and the frames ``find_label_issues`` flags."""
    from cleanlab.object_detection.filter import find_label_issues
    from cleanlab.object_detection.rank import get_label_quality_scores

    from pipeline.review.model_checks import cleanlab_lists, read_variant_predictions
    from pipeline.review.physics import frame_key

    preds = read_variant_predictions(work / "results" / "predictions", DETECTOR, SEED, work / "results" / "crossfit")
    frames = (pl.read_parquet(work / "data" / "curated" / "frames.parquet").select("part", "flight_id", "frame")
              .with_columns(frame_key().alias("key")))
    splits = pl.read_csv(work / "data" / "curated" / "splits.csv", schema_overrides={"part": pl.String,
                                                                                     "flight_id": pl.String})
    scored = set(preds["split"].unique().to_list())
    frames = frames.join(splits.filter(pl.col("split").is_in(list(scored))), on=["part", "flight_id"]).sort("key")
    objects = (pl.read_parquet(work / "data" / "curated" / "objects.parquet")
               .with_columns(frame_key().alias("key")).sort("key", "object_id"))
    objects = objects.filter(pl.col("key").is_in(frames["key"].implode()))
    preds = preds.sort("key", "score", "x", "y", "w", "h", descending=[False, True, False, False, False, False])
    keys = frames["key"].to_list()
    labels, predictions = cleanlab_lists(objects, preds, keys)
    scores = get_label_quality_scores(labels, predictions)
    flags = find_label_issues(labels, predictions)
    info = frames.with_columns(pl.Series("score", scores), pl.Series("issue", flags)).sort("score", "key")
    ranked = info.select("part", "flight_id", "frame").to_dicts()
    flagged = info.filter(pl.col("issue")).select("part", "flight_id", "frame").to_dicts()
    return ranked, flagged


def restore(work: Path, queue: pl.DataFrame, top: int, truth: pl.DataFrame) -> dict:
    """Accepts the first ``top`` rows' suggestions, re-runs fix_labels and subsample in a copy of the work folder,
    and compares the curated objects before and after with the truth."""
    from pipeline.review.accept import accepted_decisions, write_decisions
    from pipeline.review.measure import restored
    from pipeline.sources.synthetic.defects import KINDS

    copy = work / "restore"
    if copy.exists():
        shutil.rmtree(copy)
    for rel in ("params.yaml", "data/interim"):     # what fix_labels and subsample read
        src, dst = work / rel, copy / rel
        dst.parent.mkdir(parents=True, exist_ok=True)
        (shutil.copytree if src.is_dir() else shutil.copy2)(src, dst)
    lines, counts = accepted_decisions(queue.head(top).iter_rows(named=True), reviewer="bench")
    (copy / "review").mkdir(exist_ok=True)
    write_decisions(copy / "review" / "decisions.csv", lines)
    for name in ("fix_labels", "subsample"):
        run_stage(name, copy)
    before = pl.read_parquet(work / "data" / "curated" / "objects.parquet")
    after = pl.read_parquet(copy / "data" / "curated" / "objects.parquet")
    rows, clean = restored(truth, before, after, list(KINDS))
    return {"top": top, "accepted": counts, "kinds": rows, "clean": clean}


def measured(queue: pl.DataFrame, model_free: pl.DataFrame, ranked: list[dict], flagged: list[dict],
             truth: pl.DataFrame, n_objects: int) -> dict:
    from pipeline.review.measure import item_table, measure, precision_at
    from pipeline.sources.synthetic.defects import KINDS

    n_events = truth["defect"].n_unique()
    budgets = {"1%": math.ceil(0.01 * n_objects), "2%": math.ceil(0.02 * n_objects),
               "5%": math.ceil(0.05 * n_objects), "2x": 2 * n_events}
    groups = {"range kinds": RANGE, "2D kinds": TWO_D}
    lists = {"ours": (item_table(queue.iter_rows(named=True)), queue.height),
             "ours, model-free checks": (item_table(model_free.iter_rows(named=True)), model_free.height),
             "cleanlab": (item_table(ranked, image_items=True), len(ranked)),
             "cleanlab find_label_issues": (item_table(flagged, image_items=True), len(flagged))}
    out = {"budgets": budgets, "events": n_events, "object_frames": n_objects, "methods": {}}
    for name, (items, n) in lists.items():
        out["methods"][name] = {"items": n, "precision@50": precision_at(items, n, truth),
                                "kinds": measure(items, n, truth, budgets=budgets, kinds=list(KINDS), groups=groups)}
    return out


def _f(v) -> str:
    return "--" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.2f}"


def markdown(result: dict) -> str:
    m = result["measure"]
    b = m["budgets"]
    ours, cl = m["methods"]["ours"], m["methods"]["cleanlab"]
    free, flags = m["methods"]["ours, model-free checks"], m["methods"]["cleanlab find_label_issues"]
    lines = [f"`python -m bench.bench_suspects` on the default tree with profiles/planted.yaml's defects: "
             f"{m['object_frames']:,} curated object-frames, {m['events']} planted defects in them; detector "
             f"{DETECTOR} ({result['epochs']} epochs, seed {SEED}), the train split scored out of sample by "
             f"{result['folds']} cross-fitted folds. Budgets: 1 % = {b['1%']}, 2 % = {b['2%']}, 5 % = {b['5%']} items, "
             f"2x = {b['2x']}. Ours: the suspects queue ({ours['items']} rows); cleanlab: "
             f"`get_label_quality_scores` ranking the same {cl['items']:,} frames on the same predictions (an item is "
             "an image). Recall at each budget / average precision (AP):", "",
             "| kind | defects | ours R@1% | R@2% | R@5% | R@2x | AP | cleanlab R@1% | R@2% | R@5% | R@2x | AP |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for a, c in zip(ours["kinds"], cl["kinds"]):
        cells = [a["kind"], str(a["events"])] + [_f(a[f"recall@{k}"]) for k in b] + [_f(a["ap"])]
        cells += [_f(c[f"recall@{k}"]) for k in b] + [_f(c["ap"])]
        if a["kind"] in ("range kinds", "2D kinds", "all"):
            cells = [f"**{x}**" for x in cells]
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", f"Precision in the first 50 items: ours {_f(ours['precision@50'])}, cleanlab {_f(cl['precision@50'])}; "
              f"our model-free checks alone ({free['items']} rows): recall at 2x "
              f"{_f(free['kinds'][-1]['recall@2x'])}, AP {_f(free['kinds'][-1]['ap'])}; cleanlab's "
              f"`find_label_issues` flags {flags['items']} frames, which hold "
              f"{_f(flags['kinds'][-1]['found'] / max(1, flags['kinds'][-1]['events']))} of the defects at "
              f"precision {_f(flags['precision@50'])} in its first 50.", ""]
    r = result["restore"]
    acc = r["accepted"]
    lines += [f"Accepting the first {r['top']} rows' suggestions blindly ({acc['decisions']} decisions; "
              f"{acc['skipped']} skipped as contradictions, {acc['without']} rows without one): planted defects back "
              "to their true value (range within 10 %, box IoU >= 0.5, class, spurious label removed) / changed at "
              "all, per kind:", "", "| kind | defects | restored | changed |", "|---|---:|---:|---:|"]
    for k in r["kinds"]:
        lines.append(f"| {k['kind']} | {k['events']} | {k['restored']} | {k['changed']} |")
    c = r["clean"]
    lines += ["", f"Clean labels changed: {c['removed'] + c['box'] + c['range'] + c['class']} of {c['labels']:,} "
              f"({c['removed']} removed, {c['box']} boxes, {c['range']} ranges, {c['class']} classes).", ""]
    t, im = result["seconds"], result["images"]
    lines += [f"Cross-fitting's cost: its {result['folds']} detectors train on {im['crossfit']:,} frames "
              f"({result['epochs']} epochs of each fold's complement), {im['crossfit'] / im['detector']:.2f}x the "
              f"detector's own {im['detector']:,}, and predict the {im['crossfit_scored']:,} train frames once. Wall "
              f"time on this machine ({result['machine']}, shared, so the seconds carry its load): curation "
              f"{t['curation']:.0f} s, detector (training and prediction) {t['detector']:.0f} s, cross-fitting "
              f"{t['crossfit']:.0f} s, suspects stage {t['suspects']:.0f} s, cleanlab {t['cleanlab']:.1f} s."]
    return "\n".join(lines) + "\n"


def rows(result: dict) -> list[Row]:
    """The issue's targets: every kind found; the range kinds' recall at the 2x budget >= 0.9; the 2D kinds'
    recall (2x) and AP at least cleanlab's + 0.1; and what cross-fitting costs against the detector's training."""
    m = result["measure"]["methods"]
    ours = {r["kind"]: r for r in m["ours"]["kinds"]}
    cl = {r["kind"]: r for r in m["cleanlab"]["kinds"]}
    from pipeline.sources.synthetic.defects import KINDS

    missed = [k for k in KINDS if ours[k]["events"] and not ours[k]["recall@2x"]]
    out = [Row("planted defect kinds the queue finds within 2x the planted count",
               f"{len(KINDS) - len(missed)} of {len(KINDS)}" + (f" (none of {', '.join(missed)})" if missed else ""),
               target="every kind", met=not missed),
           Row("range kinds: recall within 2x the planted count", _f(ours["range kinds"]["recall@2x"]),
               reference=f"cleanlab {_f(cl['range kinds']['recall@2x'])}", target=">= 0.90",
               met=ours["range kinds"]["recall@2x"] >= 0.9)]
    for metric, label in (("recall@2x", "recall within 2x the planted count"), ("ap", "average precision")):
        a, b = ours["2D kinds"][metric], cl["2D kinds"][metric]
        out.append(Row(f"2D kinds: {label}", _f(a), reference=f"cleanlab {_f(b)}", ratio=f"+{a - b:.2f}",
                       target=">= cleanlab + 0.10", met=a >= b + 0.1))
    t, im = result["seconds"], result["images"]
    out.append(Row(f"cross-fitting, {result['folds']} folds (the train split scored out of sample): frames trained on",
                   f"{im['crossfit']:,} ({t['crossfit']:.0f} s)",
                   reference=f"the detector's {im['detector']:,} ({t['detector']:.0f} s with its predictions)",
                   ratio=x(im["crossfit"] / im["detector"])))
    return out


def write_docs(table: str) -> None:
    text = DOC.read_text(encoding="utf-8")
    if BEGIN not in text or END not in text:
        raise SystemExit(f"bench_suspects: {DOC}: no {BEGIN} ... {END} block to replace")
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    DOC.write_text(f"{head}{BEGIN}\n{table}{END}{tail}", encoding="utf-8")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--workdir", type=Path, help="keep everything here (default: a temporary folder)")
    ap.add_argument("--folds", type=int, default=2, help="cross-fitting folds (default: %(default)s)")
    ap.add_argument("--epochs", type=int, default=None, help="detector epochs (default: params.yaml's)")
    ap.add_argument("--reuse", action="store_true",
                    help="with --workdir: keep the curated tree, detector and cross-fitting found there")
    ap.add_argument("--json", type=Path, help="also write the figures here")
    ap.add_argument("--write-docs", action="store_true", help=f"replace the table block in {DOC.relative_to(REPO)}")
    add_option(ap)
    args = ap.parse_args(argv)
    if args.folds < 2:
        ap.error("--folds: at least 2")
    from models.crossfit import crossfit
    from pipeline.review.measure import curated_truth
    from pipeline.review.queue import read_queue
    from pipeline.sources.synthetic.defects import TRUTH_NAME, read_truth

    with tempfile.TemporaryDirectory(prefix="bench_suspects-") as tmp:
        work = args.workdir or Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        params = scratch_params(args.folds, args.epochs)
        seconds = {}
        fresh = not (args.reuse and (work / "data" / "shards" / "train" / "manifest.json").is_file())
        (work / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False), encoding="utf-8")
        timings = work / "bench_seconds.json"       # the times of the run that built and trained (--reuse keeps them)
        trained = json.loads(timings.read_text()) if timings.is_file() and not fresh else {}
        start = time.perf_counter()
        if fresh:
            for name in CURATION:
                run_stage(name, work)
        seconds["curation"] = time.perf_counter() - start if fresh else trained.get("curation", math.nan)
        ckpt = work / "results" / "checkpoints" / DETECTOR / f"seed{SEED}" / "last.pt"
        seconds["detector"] = train_detector(work) if fresh or not ckpt.is_file() else trained.get("detector", math.nan)
        oof = work / "results" / "crossfit" / DETECTOR / f"seed{SEED}" / "train.parquet"
        start = time.perf_counter()
        if fresh or not oof.is_file():
            crossfit(DETECTOR, work / "params.yaml", seed=SEED, folds=args.folds, curated=work / "data" / "curated",
                     raw=work / "data" / "raw", out=work / "results" / "crossfit", work=work, progress=False)
            seconds["crossfit"] = time.perf_counter() - start
        else:
            seconds["crossfit"] = trained.get("crossfit", math.nan)
        timings.write_text(json.dumps({k: seconds[k] for k in ("curation", "detector", "crossfit")}) + "\n",
                           encoding="utf-8")
        # what each costs in frames trained on (epochs x frames), which no other load on the machine changes
        summary = json.loads((work / "results" / "crossfit" / "crossfit.json").read_text(encoding="utf-8"))
        train_frames = json.loads((work / "data" / "shards" / "train" / "manifest.json").read_text())["samples"]
        epochs = params["train"]["epochs"]
        images = {"detector": epochs * train_frames,
                  "crossfit": epochs * sum(f["train_frames"] for f in summary["folds"]),
                  "crossfit_scored": sum(f["scored_frames"] for f in summary["folds"])}
        seconds["suspects"] = run_stage("suspects", work, "--crossfit", "results/crossfit")
        queue = read_queue(work / "results" / "review" / "suspects.parquet")
        run_stage("suspects", work, "--physics-only", "--queue-out", "results/review/model_free.parquet",
                  "--page-out", "results/review/model_free.md")
        model_free = read_queue(work / "results" / "review" / "model_free.parquet")
        objects = pl.read_parquet(work / "data" / "curated" / "objects.parquet")
        frames = pl.read_parquet(work / "data" / "curated" / "frames.parquet")
        truth = curated_truth(read_truth(work / "data" / "raw" / TRUTH_NAME), objects, frames)
        start = time.perf_counter()
        ranked, flagged = cleanlab_ranking(work)
        seconds["cleanlab"] = time.perf_counter() - start
        result = {"folds": args.folds, "epochs": params["train"]["epochs"], "seconds": seconds, "images": images,
                  "machine": f"{os.cpu_count()} CPU cores",
                  "measure": measured(queue, model_free, ranked, flagged, truth, objects.height),
                  "restore": restore(work, queue, 2 * truth["defect"].n_unique(), truth)}
    table = markdown(result)
    print(table)
    if args.json:
        args.json.write_text(json.dumps(result, indent=2, sort_keys=True, default=str) + "\n", encoding="utf-8")
    if args.write_docs:
        write_docs(table)
    write(args.record, "bench_suspects", rows(result), argv, figures=result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
