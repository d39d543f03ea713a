"""The paper's claims (``pipeline/reporting/claims.yaml``) checked against this run: each gets a verdict -- holds, does not
hold, or undecided at this sample size -- and the numbers behind it. The rules per kind are in claims.yaml.

Every comparison covers the training seeds AND the test flights: a - b per seed and per flight resample, combined
by ``pipeline.metrics.hierarchical.paired_difference`` (``pipeline.reporting.over_seeds.difference``); the numbers
printed beside a verdict are that difference, its 95 % interval, the seeds and flights it covers and each seed's
own difference, so a claim that one seed contradicts is visibly so."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from pipeline.core.errors import AOTFormatError
from pipeline.reporting.over_seeds import SeededDifference, SeededResults
from pipeline.reporting.over_seeds import difference as seeded_difference
from pipeline.reporting.over_seeds import points

CLAIMS_FILE = Path(__file__).with_name("claims.yaml")
HOLDS, FAILS, UNDECIDED = "holds", "does not hold", "undecided"
KINDS = {"best": ("candidates", "rivals", "metric", "better"), "beats": ("a", "b", "metric", "better"),
         "unchanged": ("a", "b", "metric", "tolerance"), "runtime": ("a", "b", "paper_ms", "tolerance_ms")}
COMMON = ("id", "text", "kind", "paper")
OPTIONAL = ("paper_conditions",)
# Kinds whose verdicts rest on measured timings (results/runtime/): checked in results/RUNTIME.md (stage
# runtime), never in REPORT.md, so that REPORT.md's bytes do not change with a machine's milliseconds.
MEASURED_KINDS = frozenset({"runtime"})
COMPUTED_KINDS = frozenset(KINDS) - MEASURED_KINDS


@dataclass(frozen=True)
class RunResults:
    results: SeededResults = field(default_factory=lambda: SeededResults((0,), {}, {}))   # every variant x seed
    runtime: dict[str, dict] = field(default_factory=dict)      # results/runtime/<name>.json
    frozen: frozenset[str] = frozenset()                        # variants trained with the detector frozen


@dataclass(frozen=True)
class Verdict:
    id: str
    text: str
    verdict: str
    numbers: str          # this run's numbers behind the verdict
    paper: str            # the paper's
    needs: str = ""       # an undecided claim: the seeds and flights that would decide it (sample_size)


def load_claims(path: str | Path = CLAIMS_FILE, variants: set[str] | None = None,
                kinds: frozenset[str] | None = None) -> list[dict[str, Any]]:
    """The claims, checked: known kind, its keys and no others, subjects from the variant registry. ``kinds``:
    return only the claims of those kinds, e.g. ``MEASURED_KINDS`` (every claim's layout is still checked, the
    subjects of those kinds only: a stage needs only its own claims' variants registered)."""
    file = str(path)
    claims = (yaml.safe_load(Path(path).read_text(encoding="utf-8")) or {}).get("claims") or []
    for i, c in enumerate(claims):
        where = f"claim {c.get('id', i)!r}"
        kind = c.get("kind")
        if kind not in KINDS:
            raise AOTFormatError(f"{where}: unknown kind {kind!r} (known: {', '.join(KINDS)})", file=file)
        allowed = set(COMMON) | set(KINDS[kind]) | set(OPTIONAL)
        missing = sorted((set(COMMON) | set(KINDS[kind])) - set(c))
        extra = sorted(set(c) - allowed)
        if missing or extra:
            raise AOTFormatError(f"{where}: missing key(s) {missing}, unknown key(s) {extra}", file=file)
        if variants is not None and (kinds is None or kind in kinds):
            named = [s.split("@")[0] for k in ("candidates", "rivals", "a", "b") if k in c
                     for s in (c[k] if isinstance(c[k], list) else [c[k]])]
            unknown = sorted(set(named) - variants)
            if unknown:
                raise AOTFormatError(f"{where}: unknown variant(s) {unknown}", file=file)
    return claims if kinds is None else [c for c in claims if c["kind"] in kinds]


def point(run: RunResults, subject: str, metric: str) -> float | None:
    """The mean over seeds (None when a seed lacks it)."""
    p = points(run.results, subject, metric)
    return None if not p or any(v is None for v in p) else sum(p) / len(p)


def difference(run: RunResults, a: str, b: str, metric: str) -> SeededDifference:
    return seeded_difference(run.results, a, b, metric)


def _fmt(metric: str, v: float | None) -> str:
    if v is None:
        return "--"
    return f"{100 * v:.1f} %" if metric in ("fitness", "map", "map50") else f"{v:.1f} m"


def fmt_diff(metric: str, d: SeededDifference) -> str:
    """``-2.1 m [-3.0, -1.2] (3 seeds x 4 flights; per seed -2.0, -1.5, -2.8)``: the numbers that decide."""
    scale, unit = (100, " pp") if metric in ("fitness", "map", "map50") else (1, " m")
    each = ", ".join("--" if v is None else f"{scale * v:+.1f}" for v in d.per_seed)
    cover = f"{d.seeds} seed{'s' if d.seeds != 1 else ''} x {d.flights or '--'} flights"
    if d.value is None:
        return f"-- ({cover}; per seed {each})"
    ci = "" if d.lo is None else f" [{scale * d.lo:+.1f}, {scale * d.hi:+.1f}]"
    return f"{scale * d.value:+.1f}{unit}{ci} ({cover}; per seed {each})"


def _favours(d: SeededDifference, better: str) -> int:
    """+1: distinguishably better, -1: distinguishably worse, 0: not distinguishable (or no data)."""
    if not d.distinguishable:
        return 0
    up = d.lo > 0
    return 1 if up == (better == "higher") else -1


def _best(c: dict, run: RunResults) -> tuple[str, str]:
    metric, better = c["metric"], c["better"]
    sign = 1 if better == "higher" else -1

    def top(names):   # the best point estimate; a tie keeps the first named
        best = None
        for n in names:
            v = point(run, n, metric)
            if v is not None and (best is None or sign * v > sign * best[0]):
                best = (v, n)
        return None if best is None else best[1]

    cand, rival = top(c["candidates"]), top(c["rivals"])
    if cand is None or rival is None:
        return UNDECIDED, f"no {metric} for {'the candidates' if cand is None else 'the rivals'} in this run"
    d = difference(run, cand, rival, metric)
    verdict = {1: HOLDS, -1: FAILS, 0: UNDECIDED}[_favours(d, better)]
    return verdict, (f"best candidate {cand} {_fmt(metric, point(run, cand, metric))}, best rival {rival} "
                     f"{_fmt(metric, point(run, rival, metric))}: difference {fmt_diff(metric, d)}")


def _beats(c: dict, run: RunResults) -> tuple[str, str]:
    metric, better = c["metric"], c["better"]
    results, parts = [], []
    for a in c["a"]:
        for b in c["b"]:
            d = difference(run, a, b, metric)
            if d.value is None:
                return UNDECIDED, f"no {metric} for {a if point(run, a, metric) is None else b} in this run"
            results.append(_favours(d, better))
            parts.append(f"{a} - {b} {fmt_diff(metric, d)}")
    verdict = FAILS if -1 in results else HOLDS if all(r == 1 for r in results) else UNDECIDED
    return verdict, "; ".join(parts)


def _unchanged(c: dict, run: RunResults) -> tuple[str, str]:
    metric, tol, b = c["metric"], float(c["tolerance"]), c["b"]
    frozen = sorted(set(c["a"]) & run.frozen)
    if frozen:
        return UNDECIDED, (f"undecidable here: {len(frozen)} of the {len(c['a'])} depth variants were trained with "
                           "the detector frozen (trainable: depth_head), so their 2D boxes are 2d_only's by "
                           "construction")
    outcomes, parts = [], []
    for a in c["a"]:
        d = difference(run, a, b, metric)
        if d.value is None or d.lo is None:
            return UNDECIDED, f"no {metric} interval for {a} or {b} in this run"
        inside = -tol <= d.lo and d.hi <= tol
        outside = d.lo > tol or d.hi < -tol
        outcomes.append(1 if inside else -1 if outside else 0)
        parts.append(f"{a} {fmt_diff(metric, d)}")
    verdict = FAILS if -1 in outcomes else HOLDS if all(o == 1 for o in outcomes) else UNDECIDED
    return verdict, f"against {b} (tolerance +-{100 * tol:.1f} pp): " + "; ".join(parts)


def _ms_range(r: dict) -> tuple[float, float]:
    """A row's inference milliseconds as the range of its round medians (the median alone where none is kept)."""
    lo, hi = r.get("inference_ms_spread") or (r["inference_ms"], r["inference_ms"])
    return float(lo), float(hi)


def _runtime(c: dict, run: RunResults) -> tuple[str, str]:
    base = run.runtime.get(c["b"]) or {}
    rows = [run.runtime.get(a) or {} for a in c["a"]]
    if base.get("inference_ms") is None or any(r.get("inference_ms") is None for r in rows):
        return UNDECIDED, "no runtime measurement of every row in this run"
    costs = [r["inference_ms"] - base["inference_ms"] for r in rows]
    mean = sum(costs) / len(costs)
    # the cost as far as the rounds' spread allows: each row's lowest round against the base's highest, and back
    b_lo, b_hi = _ms_range(base)
    lowest = sum(_ms_range(r)[0] - b_hi for r in rows) / len(rows)
    highest = sum(_ms_range(r)[1] - b_lo for r in rows) / len(rows)
    numbers = (f"depth head {mean:+.1f} ms on average [{lowest:+.1f}, {highest:+.1f} over the rounds] "
               f"({', '.join(f'{a} {x:+.1f}' for a, x in zip(c['a'], costs))}) over {c['b']} "
               f"{base['inference_ms']:.1f} ms")
    machines = {(r.get("device"), r.get("precision"), str(r.get("input_size")), r.get("machine"))
                for r in rows + [base]}
    if len(machines) > 1:
        return UNDECIDED, numbers + "; rows timed under different conditions (device, precision, input or machine)"
    want = c.get("paper_conditions") or {}
    device, precision, size = next(iter(machines))[:3]
    same = (str(want.get("device", "")).lower() in str(device or "").lower()
            and str(want.get("precision", "")).lower() == str(precision or "").lower()
            and str(want.get("input_size", "")) in str(size))
    numbers += f"; timed on {device}, {precision}, input {size}"
    if not same:
        return UNDECIDED, numbers + (f"; not the paper's conditions ({want.get('device')}, {want.get('precision')}, "
                                     f"{want.get('input_size')} px): milliseconds do not transfer")
    paper, tol = float(c["paper_ms"]), float(c["tolerance_ms"])
    numbers += f" (paper {c['paper_ms']} +- {c['tolerance_ms']} ms)"
    if paper - tol <= lowest and highest <= paper + tol:
        return HOLDS, numbers
    if highest < paper - tol or lowest > paper + tol:
        return FAILS, numbers
    return UNDECIDED, numbers + "; the rounds' spread reaches across the tolerance"


CHECKS = {"best": _best, "beats": _beats, "unchanged": _unchanged, "runtime": _runtime}


def _paper(c: dict) -> str:
    metric = c.get("metric")
    fmt = (lambda v: f"{v} ms") if c["kind"] == "runtime" else (lambda v: _fmt(metric, v))  # noqa: E731
    return ", ".join(f"{k} {fmt(v)}" for k, v in (c.get("paper") or {}).items())


def _pairs(c: dict, run: RunResults) -> list[tuple[str, str]]:
    """The differences a claim of kind best or beats rests on (best: the best candidate against the best rival)."""
    if c["kind"] == "beats":
        return [(a, b) for a in c["a"] for b in c["b"]]
    if c["kind"] == "best":
        sign = 1 if c["better"] == "higher" else -1

        def top(names):
            found = [(sign * v, n) for n in names if (v := point(run, n, c["metric"])) is not None]
            return max(found, key=lambda x: x[0])[1] if found else None
        cand, rival = top(c["candidates"]), top(c["rivals"])
        return [] if cand is None or rival is None else [(cand, rival)]
    return []


def needs(c: dict, run: RunResults) -> str:
    """What would decide an undecided claim (80 % power, the observed differences taken as true, the run's variance
    components): seeds at its test flights, test flights at its seeds; the most any undecided pair needs."""
    from pipeline.reporting.over_seeds import paired_components
    from pipeline.reporting.sample_size import flights_needed, seeds_needed

    seeds, flights = [], []
    for a, b in _pairs(c, run):
        d = difference(run, a, b, c["metric"])
        if d.distinguishable or d.value is None:
            continue
        comp = paired_components(run.results, a, b, c["metric"])
        if comp is None:
            return "--"
        seeds.append(seeds_needed(d.value, comp))
        flights.append(flights_needed(d.value, comp))
    if not seeds:
        return "--"
    n_seeds = "not with seeds alone" if None in seeds else f"{max(seeds)} seeds"
    n_flights = "not with flights alone" if None in flights else f"{max(flights)} flights"
    return (f"{n_seeds} (at {run.results.flights()} flights) or {n_flights} (at {len(run.results.seeds)} seeds)")


def check_claims(claims: list[dict[str, Any]], run: RunResults) -> list[Verdict]:
    out = []
    for c in claims:
        verdict, numbers = CHECKS[c["kind"]](c, run)
        out.append(Verdict(c["id"], c["text"], verdict, numbers, _paper(c),
                           needs(c, run) if verdict == UNDECIDED else ""))
    return out
