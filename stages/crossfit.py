"""DVC stage ``crossfit``: the train split's out-of-sample detections -> ``results/crossfit/`` (models/crossfit.py).

Params ``suspects.crossfit_folds`` detectors of ``suspects.detector_variant`` (seed ``suspects.seed``), each trained
on the other folds' train flights, score the flights of their fold: ``<out>/<variant>/seed<S>/train.parquet`` and
``crossfit.json``. The suspects stage reads them (``--crossfit``) to judge train labels too. With 0 folds (the
default) it writes only ``crossfit.json`` and the train split gets no model rows.
"""

from __future__ import annotations

import json

from pipeline.core.params import ParamsError, load_params
from pipeline.review.suspects import suspects_options
from stages.common import add_paths, exit_stage, run_stage, stage_parser


def crossfit(args) -> None:
    from models.crossfit import crossfit as run, no_crossfit

    params = load_params(args.params)
    if params.get("suspects") is None:
        raise ParamsError(f"{args.params}: no section 'suspects'")
    opts = suspects_options(params["suspects"], args.params)
    if not opts.crossfit_folds:
        no_crossfit(args.out)
        print("crossfit: suspects.crossfit_folds is 0: no cross-fitting (the train split gets no model rows)")
        return
    summary = run(opts.model.detector_variant, args.params, seed=opts.model.seed, folds=opts.crossfit_folds,
                  curated=args.curated, raw=args.manifest.parent, out=args.out)
    print(f"crossfit: {json.dumps(summary, sort_keys=True)}")


def main(argv: list[str] | None = None) -> int:
    parser = stage_parser("crossfit", __doc__)
    add_paths(parser, "curated", "manifest", "out")   # --manifest stands for the downloaded tree beside it
    return run_stage("crossfit", parser, crossfit, argv)


if __name__ == "__main__":
    exit_stage(main())
