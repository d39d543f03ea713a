"""Flights -> train / val / test (60/20/20 by flight, seeded); no flight in two splits.

- ``random``: one seeded permutation of the sorted flights; the first 60 % train, next 20 % val, rest test.
  Split sizes by largest remainder, so each is within one flight of its target.
- ``balanced``: ``candidates`` seeded permutations (the first is ``random``'s); keeps the one whose class and
  depth-bin distributions differ least between the splits. Divergence: for classes and for depth bins
  (:func:`pipeline.depthbins.bin_index` of the known ranges) the mean over splits of the Jensen-Shannon
  divergence (base 2, in [0, 1]) between the split's distribution and the pooled one; the score is their sum.
- ``pinned``: a CSV ``part,flight_id,split`` reused as given (e.g. the paper's own list); every flight of the
  data must be in it, extra rows are ignored (and counted).
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from pipeline.aot import CLASSES
from pipeline.depthbins import NUM_CLASSES, bin_index
from pipeline.errors import AOTFormatError

SPLITS = ("train", "val", "test")
Flight = tuple[str, str]


def split_sizes(n: int, fractions: tuple[float, ...]) -> list[int]:
    """Largest-remainder sizes: they sum to ``n`` and each is within 1 of ``n * fraction``."""
    total = float(sum(fractions))
    exact = [n * f / total for f in fractions]
    sizes = [int(np.floor(e)) for e in exact]
    by_remainder = sorted(range(len(exact)), key=lambda i: (-(exact[i] - sizes[i]), i))
    for i in by_remainder[: n - sum(sizes)]:
        sizes[i] += 1
    return sizes


def flights_of(frames: pa.Table) -> list[Flight]:
    return sorted(set(zip(frames.column("part").to_pylist(), frames.column("flight_id").to_pylist())))


def flight_histograms(flights: list[Flight], objects: pa.Table) -> tuple[np.ndarray, np.ndarray]:
    """Per flight: object counts per class (n, 6) and per depth bin of the known ranges (n, 8)."""
    row = {f: i for i, f in enumerate(flights)}
    idx = np.array([row[f] for f in zip(objects.column("part").to_pylist(), objects.column("flight_id").to_pylist())],
                   dtype=np.int64)
    cls_index = {c: i for i, c in enumerate(CLASSES)}
    cls = np.array([cls_index[c] for c in objects.column("class").to_pylist()], dtype=np.int64)
    classes = np.zeros((len(flights), len(CLASSES)))
    np.add.at(classes, (idx, cls), 1)
    bins = bin_index(objects.column("range_m").to_numpy(zero_copy_only=False).astype(np.float64))
    depth = np.zeros((len(flights), NUM_CLASSES))
    known = bins >= 0
    np.add.at(depth, (idx[known], bins[known]), 1)
    return classes, depth


def _js(p: np.ndarray, q: np.ndarray) -> float:
    """Jensen-Shannon divergence (base 2) of two count vectors; 1 (the maximum) when one of them is empty."""
    if p.sum() == 0 or q.sum() == 0:
        return 1.0 if p.sum() != q.sum() else 0.0
    p, q = p / p.sum(), q / q.sum()
    m = (p + q) / 2
    kl = lambda a: float(np.sum(np.where(a > 0, a * np.log2(np.where(a > 0, a, 1) / np.where(m > 0, m, 1)), 0.0)))
    return max(0.0, (kl(p) + kl(q)) / 2)


def divergence(split_of: np.ndarray, classes: np.ndarray, depth: np.ndarray) -> dict[str, float]:
    """``split_of[i]`` in {0, 1, 2} for flight i -> class, depth and total divergence between the splits."""
    out = {}
    for name, hist in (("class", classes), ("depth", depth)):
        pooled = hist.sum(axis=0)
        out[name] = float(np.mean([_js(hist[split_of == s].sum(axis=0), pooled) for s in range(len(SPLITS))]))
    out["total"] = out["class"] + out["depth"]
    return out


def _from_permutation(perm: np.ndarray, sizes: list[int]) -> np.ndarray:
    split_of = np.empty(len(perm), dtype=np.int64)
    bounds = np.cumsum([0, *sizes])
    for s in range(len(SPLITS)):
        split_of[perm[bounds[s]:bounds[s + 1]]] = s
    return split_of


def read_pinned(path: str | Path) -> dict[Flight, str]:
    path = str(path)
    try:
        fh = open(path, newline="", encoding="utf-8")
    except OSError as exc:
        raise AOTFormatError(f"cannot read the pinned split file ({exc.strerror})", file=path) from None
    with fh:
        reader = csv.DictReader(fh)
        missing = {"part", "flight_id", "split"} - set(reader.fieldnames or ())
        if missing:
            raise AOTFormatError(f"missing column(s) {', '.join(sorted(missing))}", file=path, record="header")
        out: dict[Flight, str] = {}
        for line, rec in enumerate(reader, start=2):
            key = (rec["part"], rec["flight_id"])
            if rec["split"] not in SPLITS:
                raise AOTFormatError(f"split {rec['split']!r} is not one of {', '.join(SPLITS)}", file=path,
                                     record=f"line {line}")
            if key in out and out[key] != rec["split"]:
                raise AOTFormatError(f"flight {key} pinned to both {out[key]} and {rec['split']}", file=path,
                                     record=f"line {line}")
            out[key] = rec["split"]
    return out


def assign_splits(
    frames: pa.Table,
    objects: pa.Table,
    *,
    strategy: str = "random",
    seed: int = 0,
    fractions: tuple[float, float, float] = (0.6, 0.2, 0.2),
    candidates: int = 200,
    pinned: str | Path | None = None,
) -> tuple[dict[Flight, str], dict[str, Any]]:
    """-> ({flight: split}, report with counts and divergences)."""
    flights = flights_of(frames)
    classes, depth = flight_histograms(flights, objects)
    report: dict[str, Any] = {"strategy": strategy, "seed": seed}
    if pinned:
        given = read_pinned(pinned)
        absent = [f for f in flights if f not in given]
        if absent:
            raise AOTFormatError(f"{len(absent)} flight(s) of the data are not pinned, e.g. {absent[0]}",
                                 file=str(pinned))
        split_of = np.array([SPLITS.index(given[f]) for f in flights], dtype=np.int64)
        report.update(strategy="pinned", pinned_rows_unused=len(set(given) - set(flights)))
    elif strategy in ("random", "balanced"):
        sizes = split_sizes(len(flights), fractions)
        rng = np.random.default_rng(seed)
        n_candidates = 1 if strategy == "random" else max(1, int(candidates))
        best, best_score, best_i = None, None, 0
        for i in range(n_candidates):
            cand = _from_permutation(rng.permutation(len(flights)), sizes)
            score = divergence(cand, classes, depth)["total"] if n_candidates > 1 else 0.0
            if best is None or score < best_score:
                best, best_score, best_i = cand, score, i
        split_of = best
        report.update(candidates=n_candidates, chosen_candidate=best_i)
    else:
        raise ValueError(f"split strategy {strategy!r} is not random, balanced or a pinned file")
    report["divergence"] = divergence(split_of, classes, depth)
    report["flights"] = {s: int((split_of == i).sum()) for i, s in enumerate(SPLITS)}
    report["objects"] = {s: int(classes[split_of == i].sum()) for i, s in enumerate(SPLITS)}
    return {f: SPLITS[s] for f, s in zip(flights, split_of.tolist())}, report


def write_splits_csv(path: str | Path, assignment: dict[Flight, str]) -> None:
    """``part,flight_id,split`` sorted by flight, LF line ends: small, stable, diffable."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="", encoding="utf-8") as fh:
        fh.write("part,flight_id,split\n")
        for (part, fid), split in sorted(assignment.items()):
            fh.write(f"{part},{fid},{split}\n")
