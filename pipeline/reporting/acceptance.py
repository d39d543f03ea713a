"""REPORT.md's "Acceptance" section: whether this run is a benchmark that can rank the depth variants, target by
target, over every training seed, each stated PASS or FAIL with the numbers that decide it.

(a) every depth variant beats the constant predictor (the median training range for every object, on the same
    matched objects: metrics ``male_constant``) in EVERY seed (the best variant's MALE ratio to it beside);
(b) the depth variants' MALE ranking agrees between seeds as far as the run's own spread allows: the mean Kendall's
    tau of every pair of seeds lies inside the range that runs simulated with this run's variance components give
    (pipeline.reporting.agreement), and the agreement grows when each side averages two seeds instead of one;
(c) the 2D detector: class-agnostic test mAP@[.5:.95], mean over seeds at the target within its own noise (the
    target inside or below the mean's 95 % interval over seeds), its sample sd, COCO's mAP and AP per class beside
    (a class at 0 drags COCO's class mean down whatever the boxes);
(d) each of the paper's claims, its verdict over seeds x flights and the numbers behind it;
(e) the learning curves of every seed.
"""

from __future__ import annotations

import statistics
from dataclasses import dataclass
from itertools import combinations

import numpy as np

from pipeline.core import markdown
from pipeline.metrics.hierarchical import kendall_tau, t_quantile
from pipeline.reporting.agreement import expected_tau, mean_tau, ranking_agreement, simulated_tau
from pipeline.reporting.claims import Verdict
from pipeline.reporting.training_curves import Curve
from pipeline.reporting.learning_figure import DEPTH_METRIC, DETECTOR_METRIC
from pipeline.reporting.over_seeds import SeededResults, points


@dataclass(frozen=True)
class Targets:
    """The acceptance targets of the default benchmark."""

    kendall_tau: float = 0.6         # the agreement a ranking of the variants would want: what it would take
    detector_map: float = 0.25       # the 2D detector's class-agnostic mAP@[.5:.95], mean over seeds, within noise
    detector_map_sd: float = 0.02    # ... its sample sd over seeds, at most (2 points)


TARGETS = Targets()


def verdict(ok: bool | None) -> str:
    return "**PASS**" if ok else "**FAIL**" if ok is False else "**not measurable**"


def _pct(v: float | None) -> str:
    return "--" if v is None else f"{100 * v:.1f} %"


def ratios(run: SeededResults, variant: str) -> list[float | None]:
    """MALE / the constant predictor's MALE on the same objects, per seed (None: a seed lacks either)."""
    return [None if m is None or c is None or not c else m / c
            for m, c in zip(points(run, variant, "male"), points(run, variant, "male_constant"))]


def _mean(values: list[float | None]) -> float | None:
    return None if not values or any(v is None for v in values) else statistics.fmean(values)


def constant_block(run: SeededResults, depth_variants: list[str], t: Targets = TARGETS) -> list[str]:
    """(a): the variant x seed table of ratios, whether every one is below 1, and the best variant's ratio."""
    seeds = list(run.seeds)
    every, means, rows = True, {}, []
    for v in depth_variants:
        r = ratios(run, v)
        beats = all(x is not None and x < 1 for x in r)
        every &= beats
        means[v] = _mean(r)
        rows.append([v, *("--" if x is None else f"{x:.2f}" for x in r),
                     "--" if means[v] is None else f"{means[v]:.2f}", "yes" if beats else "no"])
    lines = markdown.table(["variant", *(f"seed {s}" for s in seeds), "mean", "beats it in every seed"], rows,
                           "l" + "c" * (len(seeds) + 2))
    known = {v: m for v, m in means.items() if m is not None}
    best = min(known, key=lambda v: (known[v], v)) if known else None
    losers = [v for v in depth_variants if not all(x is not None and x < 1 for x in ratios(run, v))]
    return lines + ["",
                    f"- Every depth variant beats the constant predictor in every seed (ratio < 1): "
                    f"{verdict(every and bool(depth_variants))}"
                    + (f" (not in every seed: {', '.join(losers)})" if losers else ""),
                    "- The best variant's ratio (no target): "
                    + ("--" if best is None else f"{best}, mean ratio {known[best]:.2f} over seeds "
                       f"{', '.join(map(str, seeds))}; per seed {', '.join(f'{x:.2f}' for x in ratios(run, best))}")]


def kendall_block(run: SeededResults, depth_variants: list[str], t: Targets = TARGETS) -> list[str]:
    """(b): Kendall's tau of the variants' MALE between every pair of seeds, against what the run's own spread
    allows (simulated), and with two seeds averaged on each side."""
    seeds = list(run.seeds)
    per_variant = [points(run, v, "male") for v in depth_variants]
    male = {s: [p[i] for p in per_variant] for i, s in enumerate(seeds)}
    taus, rows = [], []
    for a, b in combinations(seeds, 2):
        both = [(x, y) for x, y in zip(male[a], male[b]) if x is not None and y is not None]
        tau = kendall_tau([x for x, _ in both], [y for _, y in both]) if len(both) > 1 else float("nan")
        taus.append(tau)
        rows.append([f"{a} vs {b}", "--" if tau != tau else f"{tau:.2f}", f"{len(both)} of {len(depth_variants)}"])
    lines = markdown.table(["seeds", "Kendall's tau", "variants ranked"], rows, "lcc")
    if not taus:
        return [f"- Kendall's tau between seeds: {verdict(None)} (one seed: no pair to compare; params.yaml `seeds`)"]
    rows = [p for p in per_variant if all(v is not None and v > 0 for v in p)]
    if len(rows) < 2:
        return lines + ["", f"- Kendall's tau against the run's spread: {verdict(None)} (fewer than 2 variants with "
                            "a MALE in every seed)"]
    return lines + [""] + _agreement_lines(rows, len(seeds), t)


def _agreement_lines(rows: list[list[float]], seeds: int, t: Targets) -> list[str]:
    """What the variants' spread against the seeds' allows the rankings to agree on, and what the run measured."""
    a = ranking_agreement(rows, t.kendall_tau)
    if a["rho"] != a["rho"]:
        return [f"- Kendall's tau against the run's spread: {verdict(None)} (no spread to measure)"]
    values = np.asarray(rows, np.float64)
    variants = len(rows)
    tau1 = mean_tau(values, 1)
    sim1 = simulated_tau(a["between_sd"], a["within_sd"], variants, seeds, 1)
    lines = [f"- The spread (log MALE of {variants} variants x {seeds} seeds, `pipeline/reporting/agreement.py`): the "
             f"variants' own sd {a['between_sd']:.3f} against the seeds' {a['within_sd']:.3f}, so two seeds' values "
             f"correlate by rho = {a['rho']:.2f} and their expected tau is (2/pi) asin(rho) = "
             f"{a['expected_tau']:.2f}.",
             f"- The mean tau of the {seeds * (seeds - 1) // 2} pairs of seeds lies inside the 95 % range of runs "
             f"simulated with that spread: {verdict(sim1[1] <= tau1 <= sim1[2])} (measured {tau1:.2f}; simulated "
             f"mean {sim1[0]:.2f}, range [{sim1[1]:.2f}, {sim1[2]:.2f}])"]
    if seeds >= 4:
        tau2 = mean_tau(values, 2)
        lines.append(f"- The agreement grows with the seeds averaged: two seeds a side, tau {tau2:.2f} against "
                     f"{tau1:.2f} for one: {verdict(tau2 > tau1)} (expected {expected_tau(a['between_sd'], a['within_sd'], 2):.2f} "
                     f"against {a['expected_tau']:.2f})")
    else:
        lines.append(f"- The agreement grows with the seeds averaged: {verdict(None)} (two seeds a side need 4 seeds)")
    need = ("the seeds' spread already allows it" if a["sd_factor"] >= 1 else
            "no seed spread would: the variants' own sd is estimated at 0" if a["sd_factor"] == 0 else
            f"about {a['trainings']} trainings averaged per ranked value")
    lines.append(f"- A tau of {t.kendall_tau:.1f} would need rho >= {a['rho_needed']:.2f}: {need}.")
    return lines


def _class_aps(run: SeededResults, detector: str) -> dict[str, list[float | None]]:
    """Per class (the first seed's order, then any other), its AP@[.5:.95] in each seed."""
    by_seed = [(run.metrics[detector].get(s) or {}).get("map_by_class") or {} for s in run.seeds]
    names: list[str] = []
    for classes in by_seed:
        names += [c for c in classes if c not in names]
    return {c: [(classes.get(c) or {}).get("ap") for classes in by_seed] for c in names}


def detector_block(run: SeededResults, detector: str | None, t: Targets = TARGETS) -> list[str]:
    """(c): the detector's class-agnostic mAP over seeds against the targets, COCO mAP and AP per class beside."""
    if detector is None or detector not in run.metrics:
        return [f"- 2D detector: {verdict(None)} (no 2D-only variant in the registry)"]
    agnostic = points(run, detector, "map_class_agnostic")
    coco = points(run, detector, "map")
    seeds = list(run.seeds)
    aps = _class_aps(run, detector)
    rows = [[s, _pct(agnostic[i]), _pct(coco[i]), *(_pct(v[i]) for v in aps.values())] for i, s in enumerate(seeds)]
    mean = _mean(agnostic)
    sd = statistics.stdev(agnostic) if mean is not None and len(agnostic) > 1 else None
    # the mean's 95 % interval over seeds (the seeds' t): the target is met within noise when it lies inside or below
    upper = None if sd is None else mean + t_quantile(0.975, len(agnostic) - 1) * sd / len(agnostic) ** 0.5
    rows.append(["mean", _pct(mean), _pct(_mean(coco)), *(_pct(_mean(v)) for v in aps.values())])
    lines = markdown.table(["seed", "class-agnostic mAP", "COCO mAP", *(f"AP {c}" for c in aps)], rows,
                           "l" + "c" * (len(aps) + 2))
    zero_all = [c for c, v in aps.items() if v and all(x == 0 for x in v)]
    zero_some = [c for c, v in aps.items() if any(x == 0 for x in v) and c not in zero_all]
    ok_mean = None if upper is None else upper >= t.detector_map
    ok_sd = None if sd is None else sd <= t.detector_map_sd
    lines += ["",
              f"- `{detector}` class-agnostic test mAP@[.5:.95], mean over seeds at {_pct(t.detector_map)} within "
              f"its noise (the target inside or below the mean's 95 % interval over seeds): {verdict(ok_mean)} "
              f"({_pct(mean)}" + ("" if upper is None else f", upper bound {_pct(upper)}") + ")",
              f"- ... its sample sd over seeds <= {100 * t.detector_map_sd:.0f} points: {verdict(ok_sd)} "
              f"({'--' if sd is None else f'{100 * sd:.1f} points'}"
              + (", one seed: no sd)" if len(seeds) < 2 else ")"),
              "- Classes at 0 AP (COCO's mAP averages them in): "
              + (", ".join(zero_all) + " in every seed" if zero_all else "none in every seed")
              + (f"; {', '.join(zero_some)} in some seeds" if zero_some else "")]
    return lines


def claims_block(claims: list[Verdict]) -> list[str]:
    """(d): each claim's verdict, the numbers that decided it beside it."""
    if not claims:
        return ["(no claims checked)"]
    return [f"- {c.text}: **{c.verdict}** -- {c.numbers}" + (f"; to decide it: {c.needs}" if c.needs else "")
            for c in claims]


def _last(curve: Curve | None, metric: str) -> str:
    if not curve:
        return "--"
    epoch, v = curve[-1]
    return f"{100 * v:.1f} % (epoch {epoch})" if metric == DETECTOR_METRIC else f"{v:.1f} m (epoch {epoch})"


def curves_block(curves: dict[str, dict[int, dict[str, Curve]]], detectors: list[str], depth_variants: list[str],
                 seeds: list[int], png: str | None) -> list[str]:
    """(e): the figure and each seed's last validation value of every variant (the figure's numbers: its CSV)."""
    rows = [[v, metric, *(_last(((curves.get(v) or {}).get(s) or {}).get(metric), metric) for s in seeds)]
            for v, metric in [(d, DETECTOR_METRIC) for d in detectors] + [(d, DEPTH_METRIC) for d in depth_variants]]
    lines = [f"![learning curves]({png})" if png else "(no learning-curve figure)", "",
             *markdown.table(["variant", "metric", *(f"seed {s}" for s in seeds)], rows, "ll" + "c" * len(seeds))]
    trained = sum(1 for v in detectors + depth_variants for s in seeds if (curves.get(v) or {}).get(s))
    lines += ["", f"- Curves found for {trained} of {len(detectors + depth_variants) * len(seeds)} trainings "
                  "(variant x seed; `results/curves/<variant>/seed<S>/`)"]
    return lines
