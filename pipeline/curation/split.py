"""Flights -> train / val / test (60/20/20 by flight, seeded); no flight in two splits.

A flight is a flight ID, across parts: AOT's parts are cameras (part3, camera 1, re-records flights of part1 and
part2 under the same ID), so every (part, flight_id) of one flight ID gets the same split -- the same encounter
seen by two cameras never lands in train and test. The fractions count flight IDs; ``splits.csv`` still lists
each (part, flight_id).

- ``random``: one seeded permutation of the sorted flights; the first 60 % train, next 20 % val, rest test.
  Split sizes by largest remainder, so each is within one flight of its target.
- ``balanced``: ``candidates`` seeded permutations (the first is ``random``'s); keeps the one whose class and
  depth-bin distributions differ least between the splits. Divergence: for classes and for depth bins
  (:func:`pipeline.depthbins.bin_index` of the known ranges) the mean over splits of the Jensen-Shannon
  divergence (base 2, in [0, 1]) between the split's distribution and the pooled one; the score is their sum.
- ``pinned``: a CSV ``part,flight_id,split`` reused as given (e.g. the paper's own list); every (part, flight_id)
  of the data must be in it, extra rows are ignored (and counted); a list that puts two parts of one flight ID in
  different splits is refused, naming it.
"""

from __future__ import annotations

import csv
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from pipeline.aot import CLASSES
from pipeline.curation.divergence import js_score
from pipeline.depthbins import NUM_CLASSES, bin_index
from pipeline.core.errors import AOTFormatError
from pipeline.core.params import ParamsError, config_from_section

SPLITS = ("train", "val", "test")
Flight = tuple[str, str]


@dataclass(frozen=True)
class SplitOptions:
    """The ``split`` section of params.yaml (defaults = the file's; a test compares them)."""

    strategy: str = "balanced"
    seed: int = 0
    fractions: tuple[float, float, float] = (0.6, 0.2, 0.2)
    candidates: int = 200
    pinned: str | None = None

    def __post_init__(self):
        if self.strategy not in ("random", "balanced"):
            raise ParamsError(f"split.strategy: {self.strategy!r} is not random or balanced (a pinned file goes "
                              "in split.pinned)")
        if len(self.fractions) != 3 or any(f < 0 for f in self.fractions) or sum(self.fractions) <= 0:
            raise ParamsError(f"split.fractions: need three non-negative numbers (train, val, test), got "
                              f"{list(self.fractions)}")
        if self.candidates < 1:
            raise ParamsError(f"split.candidates: must be at least 1 (got {self.candidates})")


def _fractions(value: Any, file: str) -> tuple[float, float, float]:
    if value is None:
        return SplitOptions.fractions
    if not isinstance(value, (list, tuple)) or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
        raise ParamsError(f"{file}: split.fractions: expected a list of three numbers, got {value!r}")
    return tuple(float(v) for v in value)


def split_options(cfg: Mapping[str, Any] | None, file: str = "params.yaml") -> SplitOptions:
    """The section read strictly (unknown keys refused, numbers checked, never truncated)."""
    return config_from_section(SplitOptions, cfg, "split", file=file,
                               nested={"fractions": lambda v: _fractions(v, file)})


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


def flight_ids_of(flights: list[Flight]) -> list[str]:
    """The units of the split: flight IDs, sorted, each once however many parts (cameras) recorded it."""
    return sorted({fid for _, fid in flights})


def cross_part_ids(flights: list[Flight]) -> list[str]:
    """Flight IDs recorded in more than one part (by more than one camera), sorted."""
    parts: dict[str, int] = {}
    for _, fid in flights:
        parts[fid] = parts.get(fid, 0) + 1
    return sorted(fid for fid, n in parts.items() if n > 1)


def flight_histograms(flight_ids: list[str], objects: pa.Table) -> tuple[np.ndarray, np.ndarray]:
    """Per flight ID (all its parts together): object counts per class (n, 6) and per depth bin of the known
    ranges (n, 8)."""
    row = {f: i for i, f in enumerate(flight_ids)}
    idx = np.array([row[f] for f in objects.column("flight_id").to_pylist()], dtype=np.int64)
    cls_index = {c: i for i, c in enumerate(CLASSES)}
    cls = np.array([cls_index[c] for c in objects.column("class").to_pylist()], dtype=np.int64)
    classes = np.zeros((len(flight_ids), len(CLASSES)))
    np.add.at(classes, (idx, cls), 1)
    bins = bin_index(objects.column("range_m").to_numpy(zero_copy_only=False).astype(np.float64))
    depth = np.zeros((len(flight_ids), NUM_CLASSES))
    known = bins >= 0
    np.add.at(depth, (idx[known], bins[known]), 1)
    return classes, depth


def divergence(split_of: np.ndarray, classes: np.ndarray, depth: np.ndarray) -> dict[str, float]:
    """``split_of[i]`` in {0, 1, 2} for flight ID i -> class, depth and total divergence between the splits."""
    out = {}
    for name, hist in (("class", classes), ("depth", depth)):
        pooled = hist.sum(axis=0)
        out[name] = float(np.mean([js_score(hist[split_of == s].sum(axis=0), pooled) for s in range(len(SPLITS))]))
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
    """-> ({(part, flight_id): split}, report with counts and divergences); one split per flight ID."""
    flights = flights_of(frames)
    ids = flight_ids_of(flights)
    classes, depth = flight_histograms(ids, objects)
    report: dict[str, Any] = {"strategy": strategy, "seed": seed}
    if pinned:
        split_of = _pinned_split_of(pinned, flights, ids)
        report.update(strategy="pinned", pinned_rows_unused=len(set(read_pinned(pinned)) - set(flights)))
    elif strategy in ("random", "balanced"):
        sizes = split_sizes(len(ids), fractions)
        rng = np.random.default_rng(seed)
        n_candidates = 1 if strategy == "random" else max(1, int(candidates))
        best, best_score, best_i = None, None, 0
        for i in range(n_candidates):
            cand = _from_permutation(rng.permutation(len(ids)), sizes)
            score = divergence(cand, classes, depth)["total"] if n_candidates > 1 else 0.0
            if best is None or score < best_score:
                best, best_score, best_i = cand, score, i
        split_of = best
        report.update(candidates=n_candidates, chosen_candidate=best_i)
    else:
        raise ValueError(f"split strategy {strategy!r} is not random, balanced or a pinned file")
    split_of_id = dict(zip(ids, split_of.tolist()))
    cross = cross_part_ids(flights)
    report["divergence"] = divergence(split_of, classes, depth)
    report["flights"] = {s: int((split_of == i).sum()) for i, s in enumerate(SPLITS)}
    report["flight_parts"] = {s: sum(1 for _, fid in flights if split_of_id[fid] == i) for i, s in enumerate(SPLITS)}
    report["cross_part_flights"] = {s: sum(1 for fid in cross if split_of_id[fid] == i) for i, s in enumerate(SPLITS)}
    report["objects"] = {s: int(classes[split_of == i].sum()) for i, s in enumerate(SPLITS)}
    return {f: SPLITS[split_of_id[f[1]]] for f in flights}, report


def _pinned_split_of(pinned: str | Path, flights: list[Flight], ids: list[str]) -> np.ndarray:
    """The pinned file's split per flight ID; every (part, flight_id) must be pinned, all parts of one ID alike."""
    given = read_pinned(pinned)
    absent = [f for f in flights if f not in given]
    if absent:
        raise AOTFormatError(f"{len(absent)} flight(s) of the data are not pinned, e.g. {absent[0]}",
                             file=str(pinned))
    by_id: dict[str, dict[str, str]] = {}
    for (part, fid), split in sorted(given.items()):
        by_id.setdefault(fid, {})[part] = split
    for fid, per_part in sorted(by_id.items()):
        if len(set(per_part.values())) > 1:
            where = ", ".join(f"{p}: {s}" for p, s in sorted(per_part.items()))
            raise AOTFormatError(f"flight {fid} is split across splits ({where}); every part of one flight id "
                                 "must get the same split", file=str(pinned), record=f"flight_id {fid}")
    return np.array([SPLITS.index(next(iter(by_id[fid].values()))) for fid in ids], dtype=np.int64)
