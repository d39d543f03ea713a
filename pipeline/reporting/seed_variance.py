"""Seed variance as a table: per variant and metric, each training seed's value on the test split, the mean +-
sample sd over seeds, and in how many seeds MALE beats the constant predictor. REPORT.md's "Seed variance"
renders this run's own seeds so (``seed_section``). A study of other settings over seeds is a DVC experiment
(``dvc exp run -S train.epochs=8``): its REPORT.md carries the same section."""

from __future__ import annotations

import statistics

from pipeline.core import markdown
from pipeline.reporting.over_seeds import SeededResults, points

SEED_METRICS = (("map", "mAP", 100, " %"), ("fitness", "Fitness", 100, " %"), ("male", "MALE", 1, " m"))


def summarise(values: list[float | None]) -> dict:
    """Mean and sample sd of the known values (a seed without the metric is None) and how many there are."""
    known = [v for v in values if v is not None]
    return {"mean": statistics.fmean(known) if known else None,
            "sd": statistics.stdev(known) if len(known) > 1 else None, "n": len(known)}


def _over_seeds(per_seed: list, scale: float, unit: str) -> str:
    """Mean +- sample sd of the known values, then each seed's value: ``4.1 +- 1.8 % (5.3, 2.8)``."""
    s = summarise(per_seed)
    if s["mean"] is None:
        return "--"
    sd = "" if s["sd"] is None else f" +- {s['sd'] * scale:.1f}"
    each = ", ".join("--" if v is None else f"{v * scale:.1f}" for v in per_seed)
    return f"{s['mean'] * scale:.1f}{sd}{unit} ({each})"


def _beats_constant(per_seed: dict) -> str:
    """In how many seeds the variant's MALE is below the constant predictor's on the same objects."""
    pairs = [(m, c) for m, c in zip(per_seed.get("male") or [], per_seed.get("male_constant") or [])
             if m is not None and c is not None]
    return f"{sum(m < c for m, c in pairs)} of {len(pairs)}" if pairs else "--"


def seed_table(record: dict, this_run: dict[str, dict] | None = None) -> list[str]:
    """A seed record (``run_record``) as a table: per variant mAP, Fitness and MALE over the seeds (mean +-
    sample sd, then each seed) and in how many seeds MALE beats the constant predictor; with ``this_run`` (the
    run's metrics by variant) each metric's single-run value beside its seeds."""
    seeds = ", ".join(map(str, record.get("seeds", [])))
    head, rows = ["variant"], []
    for _, name, _, _ in SEED_METRICS:
        if this_run is not None:
            head.append(f"{name} (this run)")
        head.append(f"{name} (seeds {seeds})")
    head.append("MALE < constant")
    for variant, row in record.get("variants", {}).items():
        per_seed = row.get("per_seed", {})
        cells = [variant]
        for key, _, scale, unit in SEED_METRICS:
            if this_run is not None:
                v = (this_run.get(variant) or {}).get(key)
                cells.append("--" if v is None else f"{v * scale:.1f}{unit}")
            cells.append(_over_seeds(per_seed.get(key) or [], scale, unit))
        cells.append(_beats_constant(per_seed))
        rows.append(cells)
    return markdown.table(head, rows, "l" + "r" * (len(head) - 1))


def run_record(run: SeededResults, variants: list[str]) -> dict:
    """This run's own seeds as a record (per variant and metric, each seed's value), which ``seed_table``
    renders."""
    keys = [k for k, *_ in SEED_METRICS] + ["male_constant"]
    return {"seeds": list(run.seeds),
            "variants": {v: {"per_seed": {k: points(run, v, k) for k in keys}} for v in variants if v in run.metrics}}


def seed_section(run: SeededResults | None, variants: list[str]) -> list[str]:
    """REPORT.md's seed variance: measured by this run itself (every variant trained and evaluated once per seed
    of params ``seeds``). No separate record is quoted: none carries a fingerprint that could show it is this
    run's."""
    if run is None or not run.metrics:
        return ["(no per-seed results)"]
    seeds = ", ".join(map(str, run.seeds))
    return [f"Each variant trained and evaluated once per training seed ({seeds}; params.yaml `seeds`), every depth "
            "variant fine-tuned from its own seed's 2d_only; mean +- sample sd over the seeds, then each seed's value "
            "(`results/metrics/<variant>/seed<S>.json`).", "", *seed_table(run_record(run, variants))]
