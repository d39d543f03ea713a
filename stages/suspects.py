"""DVC stage ``suspects``: the ranked queue of suspect labels -> results/review/suspects.{parquet,md}.

Model-free checks on every curated object (pipeline.review.physics, pipeline.review.tracks), model-assisted checks
on the val/test predictions of every variant and, with ``--crossfit`` (the crossfit stage's folder) where params
``suspects.crossfit_folds`` is set, on the train split's out-of-sample ones (pipeline.review.model_checks);
``--physics-only`` skips the model checks (benchmarks, or a pipeline that has not trained yet).
"""

from __future__ import annotations

from pathlib import Path

import polars as pl

from pipeline.curation.schemas import CURATED_OBJECTS, FRAMES, read_table
from pipeline.core.errors import AOTFormatError
from pipeline.core.params import ParamsError, load_params
from pipeline.review.physics import camera_hfov_deg, prepare_objects
from pipeline.review.suspects import model_suspects, physics_suspects, rank_suspects, suspects_options, write_queue
from stages.common import add_paths, exit_stage, run_stage, stage_parser


def _table(path: Path, schema) -> pl.DataFrame:
    if not path.is_file():
        raise AOTFormatError("not found (run `dvc repro split` first)", file=str(path))
    return pl.from_arrow(read_table(path, schema))


def _fixes(path: Path) -> pl.DataFrame:
    """Which rules fired where (the audit's key and rule columns only: its review columns are not needed)."""
    if not path.is_file():
        raise AOTFormatError("not found (run `dvc repro fix_labels` first)", file=str(path))
    return pl.read_parquet(path, columns=["part", "flight_id", "frame", "object_id", "rule"])


def _splits(path: Path) -> pl.DataFrame:
    if not path.is_file():
        raise AOTFormatError("not found (run `dvc repro split` first)", file=str(path))
    return pl.read_csv(path, schema={"part": pl.String, "flight_id": pl.String, "split": pl.String})


def suspects(args) -> None:
    params = load_params(args.params)
    section = params.get("suspects")
    if section is None:
        raise ParamsError(f"{args.params}: no section 'suspects'")
    opts = suspects_options(section, args.params)
    hfov = camera_hfov_deg(opts.hfov_deg, params["download"])
    labels = prepare_objects(_table(args.objects, CURATED_OBJECTS), _table(args.frames, FRAMES),
                             _splits(args.splits), _fixes(args.fixes), hfov)
    rows = [physics_suspects(labels, opts.physics, opts.tracks)]
    if not args.physics_only:
        crossfit = None
        if opts.crossfit_folds:
            if args.crossfit is None:
                raise ParamsError(f"{args.params}: suspects.crossfit_folds is {opts.crossfit_folds}: pass --crossfit "
                                  "(the crossfit stage's folder)")
            crossfit = args.crossfit
            oof = crossfit / opts.model.detector_variant / f"seed{opts.model.seed}" / "train.parquet"
            if not oof.is_file():
                raise AOTFormatError("the train split's out-of-sample predictions are missing (run `dvc repro "
                                     "crossfit`)", file=str(oof))
        rows.append(model_suspects(labels, args.predictions, params["variants"], opts.model, tracks=opts.tracks,
                                   crossfit=crossfit, file=args.params))
    queue = rank_suspects(pl.concat(rows))
    write_queue(args.queue_out, args.page_out, queue, top_n=opts.top_n, model_checks=not args.physics_only)
    counts = dict(sorted(queue.group_by("check").len().iter_rows()))
    print(f"suspects: {queue.height} suspects of {labels.objects.height} objects {counts}")


def main(argv: list[str] | None = None) -> int:
    parser = stage_parser("suspects", __doc__)
    add_paths(parser, "frames", "objects", "splits", "fixes", "predictions", "queue-out", "page-out")
    parser.add_argument("--crossfit", type=Path, default=None, metavar="PATH",
                        help="the crossfit stage's out-of-sample train predictions (<variant>/seed<S>/train.parquet)")
    parser.add_argument("--physics-only", action="store_true",
                        help="only the model-free checks (no predictions read)")
    return run_stage("suspects", parser, suspects, argv)


if __name__ == "__main__":
    exit_stage(main())
