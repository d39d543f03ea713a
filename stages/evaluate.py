"""DVC stage ``evaluate@<variant>-<seed>``: one variant's predictions of one training seed
(``<predictions>/<variant>/seed<S>/``) on params ``evaluate.split`` against the curated labels of the frames that
were predicted (the split's shard manifest: quarantined frames left out) -> ``<metrics-out>/<variant>/seed<S>.json``
(DVC metrics, with 95 % flight-bootstrap intervals), ``<plots-out>/<variant>/seed<S>/`` (DVC plots and PNGs, plus
``evaluation.json``: byte for byte what ``aotdepth evaluate --json`` prints for those predictions; both run
``pipeline.metrics.stage``), ``<bootstrap-out>/<variant>/seed<S>.json`` (every resample's values: the tables stage
combines seeds and flights). The seed must be one of params ``seeds``. Variants listed in
``evaluate.interpolate_variants`` get every function of ``evaluate.interpolations`` evaluated too.
"""

from __future__ import annotations

import sys

from pipeline.core.params import load_params
from stages.common import add_paths, run_stage, stage_parser


def evaluate(args) -> None:
    from pipeline.metrics.config import evaluate_config
    from pipeline.metrics.stage import evaluate_variant, write_outputs
    from pipeline.core.errors import AOTFormatError
    from pipeline.core.variants import is_2d_only, training_seeds

    params = load_params(args.params)
    variants = params.get("variants") or {}
    two_d = is_2d_only(variants, args.variant, file=args.params)
    seeds = training_seeds(params, file=args.params)
    if args.seed not in seeds:   # the tables stage reads exactly params seeds: another seed would go unseen
        raise AOTFormatError(f"--seed {args.seed} is not one of params seeds {seeds}", file=args.params,
                             record="seeds")
    cfg = evaluate_config(params.get("evaluate"), variants=set(variants), file=args.params)
    result = evaluate_variant(args.variant, cfg, curated=args.curated, predictions_dir=args.predictions,
                              shards_dir=args.shards, has_depth=not two_d, seed=args.seed)
    metrics_path, plot_paths = write_outputs(result, args.metrics_out, args.plots_out, args.bootstrap_out)
    m = result.metrics

    def ci(name: str, scale: float, unit: str) -> str:
        if m[name] is None:
            return "--"
        lo, hi = m[f"{name}_lo"], m[f"{name}_hi"]
        span = "" if lo is None else f" [{scale * lo:.1f}, {scale * hi:.1f}]"
        return f"{scale * m[name]:.1f}{unit}{span}"

    print(f"evaluate@{args.variant}-{args.seed}: {m['frames_evaluated']} frames ({m['frames_quarantined']} "
          f"quarantined left "
          f"out), {m['matching']} matching; mAP {ci('map', 100, ' %')}, Fitness {ci('fitness', 100, ' %')}, "
          f"MALE {ci('male', 1, ' m')} (95 % over {m['bootstrap_samples']} resamples of "
          f"{m['bootstrap_flights']} flights) -> {metrics_path}, {len(plot_paths)} files")
    for name, r in (m.get("interpolation") or {}).items():
        print(f"  interpolation {name}: MALE {'--' if r['male'] is None else format(r['male'], '.1f') + ' m'}")


def main(argv: list[str] | None = None) -> int:
    parser = stage_parser("evaluate", __doc__)
    parser.add_argument("--variant", required=True, help="a name from params.yaml 'variants'")
    parser.add_argument("--seed", type=int, required=True, help="the training seed (one of params.yaml 'seeds')")
    # the folders that hold the inputs and outputs (<variant>/seed<S>/, <variant>/seed<S>.json, <split>/manifest.json)
    add_paths(parser, "curated", "predictions", "shards", "metrics-out", "plots-out", "bootstrap-out")
    return run_stage("evaluate", parser, evaluate, argv, where=lambda a: f"evaluate@{a.variant}-{a.seed}")


if __name__ == "__main__":
    sys.exit(main())
