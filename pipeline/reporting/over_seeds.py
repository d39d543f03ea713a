"""The run's results over its training seeds: every variant x seed's metrics and bootstrap JSON
(``results/metrics/<V>/seed<S>.json``, ``results/bootstrap/<V>/seed<S>.json``), read strictly, and the numbers
REPORT.md prints from them.

A figure of a variant is the MEAN over the seeds; its interval covers both the seeds and the test flights
(``pipeline.metrics.hierarchical.combine``); a comparison of two variants is their paired difference over the same
seeds and the same flight resamples (``paired_difference``): a verdict "holds" only where that interval excludes 0.
``aggregate`` folds one variant's seeds into one metrics dict of the per-seed layout (means, and ``<name>_lo`` /
``<name>_hi`` from ``combine``), so the paper's tables read it as they read one run.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.core.errors import AOTFormatError
from pipeline.metrics.hierarchical import combine, paired_difference
from pipeline.reporting.comparisons import draws_of, values

# The per-seed metrics whose interval is recomputed over seeds x flights (the bootstrap JSON holds their draws).
INTERVAL_METRICS = ("fitness", "map", "male")
PER_BIN = (("male", "male_per_bin"), ("recall", "recall_per_bin"))   # per_bin key -> bootstrap values key
# What differs between seeds by construction and so has no mean.
PER_SEED_KEYS = ("training_seed",)


@dataclass(frozen=True)
class SeededResults:
    """Every variant's metrics and bootstrap JSON of every training seed, in the order of params ``seeds``."""

    seeds: tuple[int, ...]
    metrics: dict[str, dict[int, dict]]      # variant -> seed -> results/metrics/<V>/seed<S>.json
    bootstrap: dict[str, dict[int, dict]]    # variant -> seed -> results/bootstrap/<V>/seed<S>.json
    metrics_dir: str = "results/metrics"
    bootstrap_dir: str = "results/bootstrap"

    @property
    def variants(self) -> list[str]:
        return list(self.metrics)

    def flights(self) -> int | None:
        """The number of test flights the draws resample (the same for every file: ``check_paired_seeds``)."""
        for per_seed in self.bootstrap.values():
            for boot in per_seed.values():
                return len(boot.get("flights") or ()) or None
        return None

    def samples(self) -> int | None:
        for per_seed in self.bootstrap.values():
            for boot in per_seed.values():
                return boot.get("samples")
        return None


def seed_file(folder: str | Path, variant: str, seed: int) -> Path:
    """``<folder>/<variant>/seed<S>.json`` (what ``pipeline.metrics.stage.output_json`` writes)."""
    return Path(folder) / variant / f"seed{seed}.json"


def _read(path: Path, what: str, variant: str, seed: int) -> dict:
    if not path.is_file():
        raise AOTFormatError(f"no {what} of variant {variant!r}, training seed {seed} (params seeds): run "
                             f"evaluate@{variant}", file=str(path))
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except ValueError as exc:
        raise AOTFormatError(f"not JSON ({exc})", file=str(path)) from None
    if not isinstance(data, dict):
        raise AOTFormatError(f"expected a JSON object of {what}", file=str(path))
    recorded = data.get("training_seed", seed)
    if recorded != seed or data.get("variant", variant) != variant:
        raise AOTFormatError(f"records variant {data.get('variant')!r}, training seed {recorded!r}, not "
                             f"{variant!r}, {seed}: a stale file; rerun evaluate@{variant}", file=str(path))
    return data


def read_seeded(metrics_dir: str | Path, bootstrap_dir: str | Path, variants: Sequence[str],
                seeds: Sequence[int]) -> SeededResults:
    """Every (variant, seed)'s two files; a missing, unreadable or mislabelled one is an error naming it, and the
    draws must be paired across all of them (``check_paired_seeds``)."""
    metrics = {v: {s: _read(seed_file(metrics_dir, v, s), "metrics", v, s) for s in seeds} for v in variants}
    boot = {v: {s: _read(seed_file(bootstrap_dir, v, s), "bootstrap resamples", v, s) for s in seeds}
            for v in variants}
    check_paired_seeds(boot, str(bootstrap_dir))
    return SeededResults(tuple(seeds), metrics, boot, str(metrics_dir), str(bootstrap_dir))


def check_paired_seeds(bootstrap: dict[str, dict[int, dict]], folder: str = "results/bootstrap") -> None:
    """Every file must hold the same draws (seed, samples, flights, split), or no difference is paired."""
    draws = {f"{v}/seed{s}.json": draws_of(b) for v, per_seed in bootstrap.items() for s, b in per_seed.items()}
    if len(set(draws.values())) > 1:
        first = next(iter(draws))
        other = next(n for n, d in draws.items() if d != draws[first])
        raise AOTFormatError(f"{first} and {other} were resampled differently (bootstrap seed, samples, flights or "
                             "split differ): rerun evaluate for every variant and seed", file=folder)


# ---------------------------------------------------------------- one subject's numbers, seed by seed

def _leaf(d: dict | None, path: Sequence[str]) -> Any:
    for key in path:
        if not isinstance(d, dict):
            return None
        d = d.get(key)
    return d


def _metric_path(subject: str, metric: str) -> tuple[str, tuple[str, ...], str]:
    """(variant, path in the metrics JSON, name in the bootstrap JSON) of ``<variant>[@<interpolation>]``."""
    variant, _, interp = subject.partition("@")
    if interp:
        return variant, ("interpolation", interp, metric), f"interpolation.{interp}.{metric}"
    return variant, (metric,), metric


def points(run: SeededResults, subject: str, metric: str) -> list[float | None]:
    """The subject's ``metric`` in each seed (None where a seed lacks it)."""
    variant, path, _ = _metric_path(subject, metric)
    per_seed = run.metrics.get(variant) or {}
    return [_leaf(per_seed.get(s), path) for s in run.seeds]


def draws(run: SeededResults, subject: str, metric: str) -> np.ndarray | None:
    """[seeds, resamples] flight-bootstrap values of ``metric`` (None when a seed's file lacks them)."""
    variant, _, name = _metric_path(subject, metric)
    per_seed = run.bootstrap.get(variant) or {}
    rows = [values(per_seed.get(s), name) for s in run.seeds]
    if any(r is None for r in rows) or len({len(r) for r in rows}) != 1:
        return None
    return np.vstack(rows)


def _bin_draws(run: SeededResults, variant: str, key: str, label: str) -> np.ndarray | None:
    rows = []
    for s in run.seeds:
        v = (((run.bootstrap.get(variant) or {}).get(s) or {}).get("values") or {}).get(key)
        col = v.get(label) if isinstance(v, dict) else None
        if col is None:
            return None
        rows.append([np.nan if x is None else x for x in col])
    return np.asarray(rows, np.float64) if len({len(r) for r in rows}) == 1 else None


def summary(run: SeededResults, subject: str, metric: str) -> dict:
    """``combine`` of the subject's per-seed points and draws, plus ``points`` (one per seed)."""
    p = points(run, subject, metric)
    if any(v is None for v in p):
        return {"mean": None, "low": None, "high": None, "sd_seeds": None, "points": p, "seeds": len(p),
                "method": "undefined: a seed lacks it"}
    return {**combine(p, draws(run, subject, metric), flights=run.flights()), "points": p}


@dataclass(frozen=True)
class SeededDifference:
    """a - b over the same seeds and flight resamples (``paired_difference``) and what decided it."""

    value: float | None          # the mean over seeds of the per-seed differences
    lo: float | None
    hi: float | None
    per_seed: tuple[float | None, ...]
    seeds: int
    flights: int | None
    method: str = ""
    distinguishable: bool = False


def _paired(pa, da, pb, db, flights: int | None) -> SeededDifference:
    per_seed = tuple(None if a is None or b is None else round(a - b, 6) for a, b in zip(pa, pb))
    if any(d is None for d in per_seed):
        return SeededDifference(None, None, None, per_seed, len(per_seed), flights, "undefined: a seed lacks it")
    if (da is None) != (db is None):
        da = db = None    # draws of only one side: the seeds alone decide
    d = paired_difference(pa, da, pb, db, flights=flights)
    return SeededDifference(_round(d["mean"]), _round(d["low"]), _round(d["high"]), per_seed, len(per_seed),
                            flights, d["method"], bool(d["distinguishable"]))


def paired_components(run: SeededResults, a: str, b: str, metric: str):
    """The seed, flight and interaction variance components of a - b (pipeline.reporting.sample_size), or None
    where they cannot be estimated (a seed lacks a value, no draws, fewer than 2 seeds or flights)."""
    from pipeline.reporting.sample_size import components

    pa, pb = points(run, a, metric), points(run, b, metric)
    da, db = draws(run, a, metric), draws(run, b, metric)
    flights = run.flights()
    if (any(v is None for v in pa + pb) or da is None or db is None or da.shape != db.shape or len(pa) < 2
            or not flights or flights < 2):
        return None
    return components(np.subtract(pa, pb), da - db, flights)


def difference(run: SeededResults, a: str, b: str, metric: str, metric_b: str | None = None) -> SeededDifference:
    """Subject a's ``metric`` less subject b's (``metric_b``, default the same: e.g. male - male_constant)."""
    mb = metric if metric_b is None else metric_b
    return _paired(points(run, a, metric), draws(run, a, metric), points(run, b, mb), draws(run, b, mb),
                   run.flights())


# ---------------------------------------------------------------- one variant's seeds as one metrics dict

def _mean_of(values_: list) -> Any:
    """The seeds' common value, or their mean (None if a seed lacks a number); dicts and lists leaf by leaf."""
    first = values_[0]
    if all(isinstance(v, dict) for v in values_):
        keys = list(first) + [k for v in values_[1:] for k in v if k not in first]
        return {k: _mean_of([v.get(k) for v in values_]) for k in dict.fromkeys(keys)}
    if all(isinstance(v, list) for v in values_) and len({len(v) for v in values_}) == 1:
        return [_mean_of(list(col)) for col in zip(*values_)]
    if all(v == first for v in values_):
        return first
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values_):
        return round(float(np.mean(values_)), 6)
    return None   # a number in some seeds only, or differing text: no single value


def _round(v: float | None) -> float | None:
    return None if v is None else round(float(v), 6)


def _clip(key: str, v: float | None, bound: str) -> float | None:
    """A t interval may reach past the metric's range (a MALE below 0 m, an mAP below 0 %); the metric cannot, so
    the shown bound stops at the range (coverage is unchanged: the truth lies inside it)."""
    if v is None:
        return None
    low, high = (0.0, None) if key.startswith("male") else (0.0, 1.0)
    return max(v, low) if bound == "low" else (v if high is None else min(v, high))


def _with_interval(out: dict, key: str, s: dict) -> None:
    out[key] = _round(s["mean"])
    out[f"{key}_lo"], out[f"{key}_hi"] = _round(_clip(key, s["low"], "low")), _round(_clip(key, s["high"], "high"))


def aggregate(run: SeededResults, variant: str) -> dict:
    """The variant's seeds folded into one metrics dict: every number the mean over seeds; Fitness, mAP, MALE
    (and the interpolations' MALE, the per-bin MALE and recall) with the seeds x flights interval."""
    per_seed = [run.metrics[variant][s] for s in run.seeds]
    out = _mean_of([{k: v for k, v in m.items() if k not in PER_SEED_KEYS} for m in per_seed])
    out["seeds"] = list(run.seeds)
    for key in INTERVAL_METRICS:
        _with_interval(out, key, summary(run, variant, key))
    for name, r in (out.get("interpolation") or {}).items():
        _with_interval(r, "male", summary(run, f"{variant}@{name}", "male"))
    for label, r in (out.get("per_bin") or {}).items():
        for key, boot_key in PER_BIN:
            p = [((m.get("per_bin") or {}).get(label) or {}).get(key) for m in per_seed]
            if any(v is None for v in p):
                r[key], r[f"{key}_lo"], r[f"{key}_hi"] = None, None, None
                continue
            s = combine(p, _bin_draws(run, variant, boot_key, label), flights=run.flights())
            _with_interval(r, key, s)
    return out


def aggregate_all(run: SeededResults) -> dict[str, dict]:
    return {v: aggregate(run, v) for v in run.variants}
