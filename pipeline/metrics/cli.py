"""``aotdepth evaluate``: the ``evaluate@<variant>`` stage's evaluation, printed. COCO mAP, Fitness (operating
point, mF1_OD, mF1_DE), MALE, per-bin MALE and recall, the depth confusion and the flight-bootstrap intervals of a
variant's predictions against one split of the curated labels.

One code path with the stage (``pipeline.metrics.stage``): the same frames (the shard manifest's: quarantined
frames were never predicted and are left out), the same params ``evaluate`` defaults (split, matching, grids,
centre radius, bootstrap), so ``--json`` prints byte for byte the stage's ``results/plots/<variant>/evaluation.json``.
``--all-frames`` is the explicit way to score a predictions file on every curated frame of the split without shards.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

from pipeline.depthbins import LABELS
from pipeline.metrics.evaluate import MATCHINGS

HELP = ("the evaluate@ stage's evaluation of a variant's predictions, printed: the split's predicted frames (shard "
        "manifest), params 'evaluate' defaults; mAP, Fitness, MALE, confusion, bootstrap intervals")

PARAMS = "params.yaml"
CURATED = Path("data/curated")
SHARDS = Path("data/shards")
PREDICTIONS = Path("results/predictions")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--variant", required=True,
                        help="the variant of params.yaml 'variants' that made the predictions (its registry entry "
                             "says whether it is 2D-only; --json's 'variant')")
    parser.add_argument("--params", default=PARAMS,
                        help=f"params file with 'variants' and 'evaluate' (default: {PARAMS})")
    parser.add_argument("--predictions", default=None,
                        help=f"predictions Parquet (docs/CONTRACTS.md), or any detector's COCO results JSON "
                             f"(*.json: [{{image_id, category_id, bbox, score[, depth_m]}}], ids as aotdepth "
                             f"export; docs/EXPORTS.md); default: the stage's {PREDICTIONS}/<variant>/seed<seed>/<split>.parquet")
    parser.add_argument("--seed", type=int, default=0,
                        help="the training seed whose predictions are read by default (default: 0)")
    parser.add_argument("--coco-gt", default=None,
                        help="with a COCO results JSON: the aotdepth export COCO file of the split whose image and "
                             "category ids the results use (default: the ids computed from --curated)")
    parser.add_argument("--split", default=None, help="split of the curated labels (default: params evaluate.split)")
    parser.add_argument("--matching", default=None, choices=MATCHINGS,
                        help="iou (the paper's) or centre distance (radius from params evaluate.centre); default: "
                             "params evaluate.matching")
    parser.add_argument("--curated", default=str(CURATED),
                        help=f"folder with frames.parquet, objects.parquet, splits.csv (default: {CURATED})")
    frames = parser.add_mutually_exclusive_group()
    frames.add_argument("--shards", default=str(SHARDS),
                        help=f"shards folder whose <split>/manifest.json lists the predicted frames (default: "
                             f"{SHARDS}); the frames it quarantined are left out, as in the stage")
    frames.add_argument("--all-frames", action="store_true",
                        help="read no shard manifest: score every curated frame of the split (a quarantined "
                             "frame's objects then count as misses; not what the stage reports)")
    parser.add_argument("--interpolation", default=None,
                        help="replace depth_m by a bin interpolation of depth_probs: none, equiangular, parabola, "
                             "sinfit, maxfit, sinatanfit (classification models)")
    parser.add_argument("--json", action="store_true",
                        help="print everything as JSON (grid and bootstrap intervals included): without "
                             "--interpolation and --all-frames, the stage's evaluation.json byte for byte")


def _pct(v) -> str:
    return "--" if v is None else f"{100 * v:.1f} %"


def _m(v) -> str:
    return "--" if v is None else f"{v:.1f} m"


def _interval(res: dict, key: str, scale: float, unit: str) -> str:
    ci = ((res.get("bootstrap") or {}).get("intervals") or {}).get(key) or {}
    if ci.get("lo") is None or ci.get("hi") is None:
        return ""
    return f" [{scale * ci['lo']:.1f}, {scale * ci['hi']:.1f}]{unit}"


def format_report(res: dict, predictions: str, frames_note: str = "") -> str:
    c = res["counts"]
    lines = [
        f"predictions   {predictions} ({c['detections']} detections)",
        f"split         {res['split']}: {c['frames']} frames{frames_note}, {c['objects']} objects, "
        f"{c['objects_with_range']} with range",
        f"matching      {res['matching']}",
    ]
    if res["interpolation"]:
        lines.append(f"interpolation {res['interpolation']}")
    lines += [
        f"mAP@[.5:.95]  {_pct(res.get('map'))}{_interval(res, 'map', 100, ' %')}",
        f"mAP@.5        {_pct(res.get('map50'))}",
    ]
    if res.get("map_by_class"):
        lines.append("AP by class   " + ", ".join(f"{name} {_pct(c['ap'])} ({c['truths']} truths)"
                                                  for name, c in res["map_by_class"].items())
                     + f"; class-agnostic mAP {_pct(res.get('map_class_agnostic'))}")
    if res["fitness"] is None:
        lines.append("Fitness       -- (no depth predicted)")
    else:
        lines += [
            f"Fitness       {_pct(res['fitness'])} at t_c {res['t_c']:.2f}, "
            f"{'centre matching' if res['t_iou'] is None else format(res['t_iou'], '.2f').join(['t_IoU ', ''])} "
            f"(mF1_OD {_pct(res['mf1_od'])}, mF1_DE {_pct(res['mf1_de'])}){_interval(res, 'fitness', 100, ' %')}",
            f"MALE          {_m(res['male'])} over {res['male_pairs']} matched detections with a range"
            f"{_interval(res, 'male', 1, ' m')}",
        ]
    boot = res.get("bootstrap")
    if boot:
        lines.append(f"intervals     95 % over {boot['samples']} resamples of {boot['flights']} flights "
                     f"(seed {boot['seed']})")
    if res["fitness"] is None:
        return "\n".join(lines) + "\n"
    lines += ["", "true range     MALE        n"]
    lines += [f"{label:<12} {_m(v['male']):>8} {v['n']:>8}" for label, v in res["male_per_bin"].items()]
    lines += ["", "depth-bin confusion (rows: true bin, columns: predicted bin)",
              " " * 12 + "".join(f"{lab:>11}" for lab in LABELS)]
    lines += [f"{lab:<12}" + "".join(f"{n:>11}" for n in row)
              for lab, row in zip(LABELS, res["confusion"]["matrix"])]
    return "\n".join(lines) + "\n"


def main(args: argparse.Namespace) -> int:
    from pipeline.core.errors import AOTFormatError
    from pipeline.metrics.evaluate_config import evaluate_config
    from pipeline.core.variants import is_2d_only
    from pipeline.metrics.stage import dumps, evaluation_json, load_inputs, main_evaluation, predictions_path
    from pipeline.core.params import ParamsError, load_params

    try:
        params = load_params(args.params)
        variants = params.get("variants") or {}
        cfg = evaluate_config(params.get("evaluate"), variants=set(variants), file=args.params)
    except FileNotFoundError:
        raise AOTFormatError("file not found (evaluate reads 'variants' and 'evaluate' from it)",
                             file=args.params) from None
    except (OSError, ParamsError) as exc:
        raise AOTFormatError(str(exc), file=args.params) from None
    cfg = replace(cfg, split=args.split or cfg.split, matching=args.matching or cfg.matching)
    has_depth = not is_2d_only(variants, args.variant, file=args.params)
    predictions = Path(args.predictions) if args.predictions else predictions_path(PREDICTIONS, args.variant,
                                                                                   cfg.split, args.seed)
    inputs = load_inputs(predictions, cfg, curated=Path(args.curated),
                         shards_dir=None if args.all_frames else Path(args.shards), has_depth=has_depth,
                         coco_gt=Path(args.coco_gt) if args.coco_gt else None)
    ev = main_evaluation(inputs, cfg, has_depth=has_depth, interpolation=args.interpolation)
    if args.json:
        sys.stdout.write(dumps(evaluation_json(args.variant, ev)))
    else:
        note = (" (every curated frame: --all-frames)" if inputs.n_quarantined is None
                else f" ({inputs.n_quarantined} quarantined left out)")
        sys.stdout.write(format_report(ev.summary, str(predictions), note))
    return 0
