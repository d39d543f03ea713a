"""DVC stage ``evaluate@<variant>``: one variant's predictions of every training seed of params ``seeds``
(``<predictions>/<variant>/seed<S>/``), in one process, on params ``evaluate.split`` against the curated labels of
the frames that were predicted (the split's shard manifest: quarantined frames left out) -> per seed
``<metrics-out>/<variant>/seed<S>.json`` (DVC metrics, with 95 % flight-bootstrap intervals),
``<plots-out>/<variant>/seed<S>/`` (DVC plots and PNGs, plus ``evaluation.json``: byte for byte what
``aotdepth evaluate --json`` prints for those predictions; both run ``pipeline.metrics.stage``),
``<bootstrap-out>/<variant>/seed<S>.json`` (every resample's values: the tables stage combines seeds and flights).
One stage per variant, not per variant x seed: the imports and DVC's per-stage cost are paid once, and the ground
truth is read once. ``--seeds`` scores a subset, each one of params ``seeds``. Variants listed in
``evaluate.interpolate_variants`` get every function of ``evaluate.interpolations`` evaluated too.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from pipeline.core.params import load_params
from stages.common import add_paths, exit_stage, run_stage, stage_parser


def chosen_seeds(requested: list[int] | None, seeds: list[int], *, file: str) -> list[int]:
    """``--seeds`` (None: every seed of params ``seeds``); one outside them is refused: the tables stage reads exactly
    params seeds, so another seed's files would go unseen."""
    from pipeline.core.errors import AOTFormatError

    if requested is None:
        return list(seeds)
    unknown = [s for s in requested if s not in seeds]
    if unknown:
        raise AOTFormatError(f"--seeds {' '.join(map(str, unknown))} not in params seeds {seeds}", file=file,
                             record="seeds")
    if len(set(requested)) != len(requested):
        raise AOTFormatError(f"--seeds {' '.join(map(str, requested))}: a seed is named twice", file=file,
                             record="seeds")
    return list(requested)


def summary_line(variant: str, seed: int, m: dict[str, Any], metrics_path: Path, n_files: int) -> str:
    """The one line printed per seed: frames, matching, mAP, Fitness, MALE with their intervals, what was written."""
    def ci(name: str, scale: float, unit: str) -> str:
        if m[name] is None:
            return "--"
        lo, hi = m[f"{name}_lo"], m[f"{name}_hi"]
        span = "" if lo is None else f" [{scale * lo:.1f}, {scale * hi:.1f}]"
        return f"{scale * m[name]:.1f}{unit}{span}"

    return (f"evaluate@{variant}-{seed}: {m['frames_evaluated']} frames ({m['frames_quarantined']} quarantined left "
            f"out), {m['matching']} matching; mAP {ci('map', 100, ' %')}, Fitness {ci('fitness', 100, ' %')}, "
            f"MALE {ci('male', 1, ' m')} (95 % over {m['bootstrap_samples']} resamples of "
            f"{m['bootstrap_flights']} flights) -> {metrics_path}, {n_files} files")


def evaluate(args) -> None:
    from pipeline.metrics.evaluate_config import evaluate_config
    from pipeline.metrics.stage import evaluate_seeds, write_outputs
    from pipeline.core.variants import is_2d_only, training_seeds

    params = load_params(args.params)
    variants = params.get("variants") or {}
    two_d = is_2d_only(variants, args.variant, file=args.params)
    seeds = chosen_seeds(args.seeds, training_seeds(params, file=args.params), file=args.params)
    cfg = evaluate_config(params.get("evaluate"), variants=set(variants), file=args.params)
    for result in evaluate_seeds(args.variant, cfg, seeds, curated=args.curated, predictions_dir=args.predictions,
                                 shards_dir=args.shards, has_depth=not two_d):
        metrics_path, plot_paths = write_outputs(result, args.metrics_out, args.plots_out, args.bootstrap_out)
        print(summary_line(args.variant, result.seed, result.metrics, metrics_path, len(plot_paths)), flush=True)
        for name, r in (result.metrics.get("interpolation") or {}).items():
            print(f"  interpolation {name}: MALE {'--' if r['male'] is None else format(r['male'], '.1f') + ' m'}")


def main(argv: list[str] | None = None) -> int:
    parser = stage_parser("evaluate", __doc__)
    parser.add_argument("--variant", required=True, help="a name from params.yaml 'variants'")
    parser.add_argument("--seeds", type=int, nargs="+", metavar="S",
                        help="the training seeds to score (default: every one of params.yaml 'seeds')")
    # the folders that hold the inputs and outputs (<variant>/seed<S>/, <variant>/seed<S>.json, <split>/manifest.json)
    add_paths(parser, "curated", "predictions", "shards", "metrics-out", "plots-out", "bootstrap-out")
    return run_stage("evaluate", parser, evaluate, argv, where=lambda a: f"evaluate@{a.variant}")


if __name__ == "__main__":
    exit_stage(main())
