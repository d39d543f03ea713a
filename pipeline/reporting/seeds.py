"""The seed-variance record of ``bench.bench_seeds`` (``bench/records/seeds.json``: per variant and metric, each
training seed's value on the test split) read for REPORT.md and rendered as its "Seed variance" table, this run
beside the mean +- sample sd over seeds. The record is committed with the machine it ran on; the report says when it
is of another profile or no longer agrees with this run."""

from __future__ import annotations

import json
import statistics
from pathlib import Path
from typing import Any

from pipeline.core.errors import AOTFormatError


def load_seed_record(path: str | None) -> dict | None:
    """The seed record named by ``tables.seeds_record`` (None: none named); unreadable: an error naming it."""
    if path is None:
        return None
    try:
        record = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise AOTFormatError(f"{path}: cannot read the seed record named by params.yaml tables.seeds_record "
                             f"({exc}); run `python -m bench.bench_seeds` or set it to null") from None
    if not isinstance(record, dict) or not isinstance(record.get("variants"), dict) or \
            not isinstance(record.get("seeds"), list):
        raise AOTFormatError(f"{path}: not a seed record of bench.bench_seeds (needs 'seeds' and 'variants')")
    return record


SEED_METRICS = (("map", "mAP", 100, " %"), ("fitness", "Fitness", 100, " %"), ("male", "MALE", 1, " m"))


def describe_overrides(overrides: dict[str, Any], sep: str = ", ") -> str:
    """A study's settings (``bench_seeds --set``) as text: ``train.epochs=8, train.channels_last=True``."""
    return sep.join(f"{k}={v}" for k, v in overrides.items())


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
    """A seed record of ``bench.bench_seeds`` as a table: per variant mAP, Fitness and MALE over the seeds (mean +-
    sample sd, then each seed) and in how many seeds MALE beats the constant predictor; with ``this_run`` (the
    run's metrics by variant) each metric's single-run value beside its seeds."""
    seeds = ", ".join(map(str, record.get("seeds", [])))
    head, rule, rows = ["variant"], ["---"], []
    for _, name, _, _ in SEED_METRICS:
        if this_run is not None:
            head.append(f"{name} (this run)")
            rule.append("---:")
        head.append(f"{name} (seeds {seeds})")
        rule.append("---:")
    head.append("MALE < constant")
    rule.append("---:")
    for variant, row in record.get("variants", {}).items():
        per_seed = row.get("per_seed", {})
        cells = [variant]
        for key, _, scale, unit in SEED_METRICS:
            if this_run is not None:
                v = (this_run.get(variant) or {}).get(key)
                cells.append("--" if v is None else f"{v * scale:.1f}{unit}")
            cells.append(_over_seeds(per_seed.get(key) or [], scale, unit))
        cells.append(_beats_constant(per_seed))
        rows.append("| " + " | ".join(cells) + " |")
    return ["| " + " | ".join(head) + " |", "|" + "|".join(rule) + "|", *rows]


def seed_section(record: dict | None, source: str | None, metrics: dict[str, dict],
                 params: dict[str, Any]) -> list[str]:
    """REPORT.md's seed section: the committed record beside this run, if the record is of this run's profile and
    its seed of this run (train.seed) agrees with this run's metrics; otherwise why not."""
    if record is None:
        return ["(no seed record: params.yaml `tables.seeds_record` is null)"]
    if record.get("overrides"):
        return [f"(`{source}` is a study of other settings ({describe_overrides(record['overrides'])}), not of this run's: name a record of the "
                "default's settings in params.yaml `tables.seeds_record`)"]
    profile = params.get("profile")
    if record.get("profile") != profile:
        return [f"(`{source}` is a record of the profile {record.get('profile') or 'default'}, not of this run's "
                f"({profile or 'default'}): run `python -m bench.bench_seeds` to measure this one)"]
    seed = (params.get("train") or {}).get("seed")
    seeds = record.get("seeds", [])
    stale = []
    if seed in seeds:
        i = seeds.index(seed)
        for variant, row in record.get("variants", {}).items():
            for key, _, _, _ in SEED_METRICS:
                recorded = (row.get("per_seed", {}).get(key) or [None] * len(seeds))[i]
                now = (metrics.get(variant) or {}).get(key)
                if variant in metrics and recorded != now:
                    stale.append(f"{variant} {key}")
    lines = [f"From `{source}` (`python -m bench.bench_seeds`), measured on: {record.get('machine', '--')}. The "
             f"default trained with `train.seed` in {{{', '.join(map(str, seeds))}}}, each seed's variants "
             f"predicted and evaluated on the {record.get('split', 'test')} split as `dvc repro` does (a depth "
             "variant fine-tunes from its own seed's 2d_only); mean +- sample sd, then each seed's value. This "
             f"run is train.seed {seed}.", ""]
    if stale:
        lines += [f"**The record is stale**: its seed {seed} differs from this run's metrics in "
                  f"{', '.join(stale[:6])}{' ...' if len(stale) > 6 else ''}; rerun `python -m bench.bench_seeds`.",
                  ""]
    return lines + seed_table(record, metrics)
