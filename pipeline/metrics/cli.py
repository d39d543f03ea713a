"""``aotdepth evaluate``: COCO mAP, Fitness (operating point, mF1_OD, mF1_DE), MALE and the depth confusion of a
predictions Parquet against one split of the curated labels."""

from __future__ import annotations

import argparse
import json
import sys

from pipeline.depthbins import LABELS
from pipeline.metrics.evaluate import evaluate
from pipeline.metrics.groundtruth import load_groundtruth
from pipeline.predictions import read_predictions

HELP = "evaluate a predictions Parquet on a split: COCO mAP, Fitness, MALE, depth confusion"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--predictions", required=True, help="predictions Parquet (docs/CONTRACTS.md)")
    parser.add_argument("--split", default="test", help="split of the curated labels (default: test)")
    parser.add_argument("--curated", default="data/curated",
                        help="folder with frames.parquet, objects.parquet, splits.csv (default: data/curated)")
    parser.add_argument("--interpolation", default=None,
                        help="replace depth_m by a bin interpolation of depth_probs: none, equiangular, parabola, "
                             "sinfit, maxfit, sinatanfit (classification models)")
    parser.add_argument("--variant", default=None,
                        help="the variant of params.yaml 'variants' that made the predictions: its registry entry "
                             "says whether it is 2D-only (needed for an empty table; otherwise read from the table)")
    parser.add_argument("--params", default="params.yaml", help="params file with 'variants' (default: params.yaml)")
    parser.add_argument("--matching", default="iou", choices=("iou", "centre"),
                        help="iou (the paper's) or centre distance (radius from params 'evaluate.centre')")
    parser.add_argument("--json", action="store_true", help="print everything as JSON, the F1_comb grid included")


def _pct(v) -> str:
    return "--" if v is None else f"{100 * v:.1f} %"


def _m(v) -> str:
    return "--" if v is None else f"{v:.1f} m"


def format_report(res: dict, predictions: str) -> str:
    c = res["counts"]
    lines = [
        f"predictions   {predictions} ({c['detections']} detections)",
        f"split         {res['split']}: {c['frames']} frames, {c['objects']} objects, "
        f"{c['objects_with_range']} with range",
    ]
    if res["interpolation"]:
        lines.append(f"interpolation {res['interpolation']}")
    lines += [
        f"mAP@[.5:.95]  {_pct(res.get('map'))}",
        f"mAP@.5        {_pct(res.get('map50'))}",
    ]
    if res["fitness"] is None:
        lines.append("Fitness       -- (no depth predicted)")
        return "\n".join(lines) + "\n"
    lines += [
        f"Fitness       {_pct(res['fitness'])} at t_c {res['t_c']:.2f}, "
        f"{'centre matching' if res['t_iou'] is None else format(res['t_iou'], '.2f').join(['t_IoU ', ''])} "
        f"(mF1_OD {_pct(res['mf1_od'])}, mF1_DE {_pct(res['mf1_de'])})",
        f"MALE          {_m(res['male'])} over {res['male_pairs']} matched detections with a range",
        "",
        "true range     MALE        n",
    ]
    lines += [f"{label:<12} {_m(v['male']):>8} {v['n']:>8}" for label, v in res["male_per_bin"].items()]
    lines += ["", "depth-bin confusion (rows: true bin, columns: predicted bin)",
              " " * 12 + "".join(f"{lab:>11}" for lab in LABELS)]
    lines += [f"{lab:<12}" + "".join(f"{n:>11}" for n in row)
              for lab, row in zip(LABELS, res["confusion"]["matrix"])]
    return "\n".join(lines) + "\n"


def main(args: argparse.Namespace) -> int:
    gt = load_groundtruth(args.curated, args.split)
    table = read_predictions(args.predictions)
    has_depth, radius = None, (8.0, 0.5)
    if args.variant is not None or args.matching == "centre":
        from pipeline.metrics.config import evaluate_config
        from pipeline.metrics.stage import is_2d_only
        from pipeline.params import load_params

        from pipeline.errors import AOTFormatError
        from pipeline.params import ParamsError

        try:
            params = load_params(args.params)
            c = evaluate_config(params.get("evaluate"), file=args.params).centre
        except (OSError, ParamsError) as exc:
            raise AOTFormatError(str(exc), file=args.params) from None
        if args.variant is not None:
            has_depth = not is_2d_only(params.get("variants") or {}, args.variant, file=args.params)
        radius = (c.radius_px, c.radius_factor)
    res = evaluate(table, gt, args.interpolation, file=str(args.predictions), has_depth=has_depth,
                   matching=args.matching, centre_radius=radius)
    if args.json:
        json.dump(res, sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        sys.stdout.write(format_report(res, str(args.predictions)))
    return 0
