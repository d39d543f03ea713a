"""DVC stage ``evaluate@<variant>``: the variant's predictions on params ``evaluate.split`` against the curated
labels -> ``results/metrics/<variant>.json`` (DVC metrics), ``results/plots/<variant>/`` (DVC plots and PNGs, plus
``evaluation.json``: everything ``aotdepth evaluate --json`` prints). Variants listed in
``evaluate.interpolate_variants`` get every function of ``evaluate.interpolations`` evaluated too.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from pipeline.errors import AOTFormatError
from pipeline.params import load_params

CURATED = Path("data/curated")
PREDICTIONS = Path("results/predictions")
METRICS = Path("results/metrics")
PLOTS = Path("results/plots")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m stages.evaluate", description=__doc__.splitlines()[0])
    parser.add_argument("--variant", required=True, help="a name from params.yaml 'variants'")
    parser.add_argument("--params", default="params.yaml", help="params file (default: params.yaml)")
    args = parser.parse_args(argv)
    from pipeline.metrics.stage import evaluate_variant, write_outputs

    try:
        all_params = load_params(args.params)
        variant = (all_params.get("variants") or {}).get(args.variant)
        if variant is None:
            raise AOTFormatError(f"unknown variant {args.variant!r}", file=args.params)
        result = evaluate_variant(args.variant, all_params.get("evaluate") or {}, curated=CURATED,
                                  predictions_dir=PREDICTIONS, has_depth=variant.get("depth") is not None)
    except AOTFormatError as exc:
        print(f"evaluate: error: {exc}", file=sys.stderr)
        return 2
    metrics_path, plot_paths = write_outputs(result, METRICS, PLOTS)
    m = result.metrics
    fit = "--" if m["fitness"] is None else f"{100 * m['fitness']:.1f} %"
    male = "--" if m["male"] is None else f"{m['male']:.1f} m"
    print(f"evaluate@{args.variant}: mAP {100 * (m['map'] or 0):.1f} %, Fitness {fit}, MALE {male} -> "
          f"{metrics_path}, {len(plot_paths)} plots")
    for name, r in (m.get("interpolation") or {}).items():
        print(f"  interpolation {name}: MALE {'--' if r['male'] is None else format(r['male'], '.1f') + ' m'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
