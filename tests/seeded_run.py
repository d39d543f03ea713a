"""Synthetic per-seed results for the reporting tests: metrics and bootstrap JSONs of variants x training seeds, as
``evaluate@<variant>`` writes them (one file per seed), in memory (``seeded``) or on disk (``write_seeded``)."""

from __future__ import annotations

import copy
import json
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from pipeline.reporting.over_seeds import SeededResults

R = 200                              # flight resamples per file
FLIGHTS = ["f1", "f2", "f3", "f4"]


def boot_json(variant: str, seed: int, values: Mapping[str, Sequence[float]], **extra) -> dict:
    """A results/bootstrap/<variant>/seed<S>.json: the same draws (seed, samples, flights) for every file."""
    return {"variant": variant, "training_seed": seed, "seed": 0, "samples": R, "flights": FLIGHTS, "split": "test",
            "values": {k: [None if not np.isfinite(x) else float(x) for x in v] for k, v in values.items()}, **extra}


def seeded(points: Mapping[str, Sequence[float] | float], metric: str = "fitness", *, spread: float = 0.005,
           shared: float = 0.05, seeds: Sequence[int] = (0, 1, 2), extra: Mapping[str, Mapping] | None = None,
           ) -> SeededResults:
    """Each variant's ``metric`` per seed (a number: the same in every seed) and its resamples: the seed's point +
    a flight effect every variant and seed shares (draw b: the same flights) + the variant's own noise."""
    rng = np.random.default_rng(0)
    common = rng.normal(0, shared, R)
    metrics, boots = {}, {}
    for v, p in points.items():
        per_seed = [p] * len(seeds) if isinstance(p, (int, float)) else list(p)
        metrics[v], boots[v] = {}, {}
        for s, x in zip(seeds, per_seed):
            metrics[v][s] = {"variant": v, "training_seed": s, metric: x, **copy.deepcopy((extra or {}).get(v) or {})}
            boots[v][s] = boot_json(v, s, {metric: x + common + rng.normal(0, spread, R)})
    return SeededResults(tuple(seeds), metrics, boots)


def write_seeded(root: Path, run: SeededResults) -> tuple[Path, Path]:
    """``run`` as the evaluate stage's files: (<root>/metrics, <root>/bootstrap)."""
    for kind, data in (("metrics", run.metrics), ("bootstrap", run.bootstrap)):
        for v, per_seed in data.items():
            for s, d in per_seed.items():
                path = root / kind / v / f"seed{s}.json"
                path.parent.mkdir(parents=True, exist_ok=True)
                path.write_text(json.dumps(d), encoding="utf-8")
    return root / "metrics", root / "bootstrap"


def project_run(variants: Sequence[str], depth: Sequence[str], seeds: Sequence[int] = (0, 1, 2)) -> SeededResults:
    """Every registered variant x seed as the evaluate stage writes them: the depth variants' MALE rising in
    registry order (so every seed ranks them alike), each 0.2 of the constant predictor's or more, the first best;
    the 2D detector's class-agnostic mAP 30 % +- 1 point over seeds, its Bird AP 0 in every seed."""
    rng = np.random.default_rng(1)
    common = rng.normal(0, 1.0, R)
    metrics: dict[str, dict[int, dict]] = {}
    boots: dict[str, dict[int, dict]] = {}
    for i, v in enumerate(variants):
        metrics[v], boots[v] = {}, {}
        for j, s in enumerate(seeds):
            jitter = 0.3 * (j - 1)
            has_depth = v in depth
            male = 20.0 + 5.0 * depth.index(v) + jitter if has_depth else None
            fit = 0.5 - 0.01 * i + 0.001 * j if has_depth else None
            agnostic = 0.30 + 0.01 * (j - 1)
            m = {"variant": v, "training_seed": s, "split": "test", "matching": "iou", "frames_evaluated": 9,
                 "frames_quarantined": 1, "fitness": fit, "map": 0.2, "map50": 0.4, "male": male, "male_pairs": 40,
                 "map_class_agnostic": agnostic, "map50_class_agnostic": 0.5,
                 "map_by_class": {"Airplane": {"ap": 0.4, "ap50": 0.6, "truths": 10, "detections": 12},
                                  "Bird": {"ap": 0.0, "ap50": 0.0, "truths": 5, "detections": 3}},
                 "by_matching": {"iou": {"fitness": fit}, "centre": {"fitness": fit, "ap_centre": 0.4}},
                 "per_bin": {"[100,200)": {"male": male, "male_lo": None, "male_hi": None, "pairs": 4,
                                           "recall": 0.5, "recall_lo": 0.25, "recall_hi": 0.75, "truths": 8}}}
            values = {"map": 0.2 + 0.01 * common}
            if has_depth:
                m.update(male_constant=100.0, constant_range_m=300.0, fitness_constant=0.1)
                values.update(fitness=fit + 0.01 * common, male=male + common, male_constant=100.0 + 3 * common,
                              fitness_constant=0.1 + 0.01 * common)
            metrics[v][s] = m
            boots[v][s] = boot_json(v, s, values)
            boots[v][s]["values"]["male_per_bin"] = {"[100,200)": boots[v][s]["values"].get("male", [None] * R)}
            boots[v][s]["values"]["recall_per_bin"] = {"[100,200)": [0.5] * R}
    return SeededResults(tuple(seeds), metrics, boots)
