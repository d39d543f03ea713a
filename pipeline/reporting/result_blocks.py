"""The Markdown blocks REPORT.md's sections are made of, beside the paper's tables: where each table's numbers
came from, the Fitness operating points, the constant predictor, AP by class, the paired comparisons, the matching
criteria, the claims, the bootstrap's draws, the training curves and the datasheet nested under its heading.

Each takes the run's JSONs (``results/metrics``, ``results/bootstrap``, ``results/curves``; per variant the mean
over its training seeds, ``pipeline.reporting.over_seeds``) and returns lines (or one line) of Markdown; a block with
nothing to show says so in one line.
"""

from __future__ import annotations

import json

from pipeline.core import markdown
from pipeline.reporting.claims import Verdict, fmt_diff
from pipeline.reporting.paper_tables import source_of
from pipeline.reporting.render import to_markdown
from pipeline.reporting.over_seeds import SeededResults, difference
from pipeline.reporting.table import Table


def sources_line(table: Table, latex: bool = True) -> str:
    """The files the printed numbers were read from; rows without a file print -- and are named as such.
    ``latex``: whether the table is also written as LaTeX (the paper's tables are; their companions are not)."""
    files, missing = [], []
    for row in table.rows:
        has_value = any(c.value is not None for c in row.cells)
        target = files if has_value else missing
        if row.source not in files + missing:
            target.append(row.source)
    text = f"Numbers read from ({table.keys}): " + (", ".join(f"`{f}`" for f in files) or "no file") + "."
    if missing:
        text += " Not found (rows print --): " + ", ".join(f"`{f}`" for f in missing) + "."
    text += " The CSV's `variant` column names each row's file."
    return text + (f" LaTeX: `results/tables/{table.name}.tex`." if latex else "")


def operating_points(metrics: dict[str, dict], variants: list[str]) -> list[str]:
    def pct(v):
        return "--" if v is None else f"{100 * v:.1f} %"

    rows = []
    for v in variants:
        m = metrics.get(v)
        if m is None:
            continue
        male = "--" if m.get("male") is None else f"{m['male']:.1f} m"
        tc = "--" if m.get("t_c") is None else f"{m['t_c']:.2f}"
        ti = "--" if m.get("t_iou") is None else f"{m['t_iou']:.2f}"
        rows.append([v, pct(m.get("fitness")), tc, ti, pct(m.get("mf1_od")), pct(m.get("mf1_de")),
                     pct(m.get("map50")), male, f"`{source_of('results/metrics', v)}`"])
    return markdown.table(["variant", "Fitness", "t_c", "t_IoU", "mF1_OD", "mF1_DE", "mAP@.5", "MALE", "source"],
                          rows, "lcccccccl")


def against_constant(metrics: dict[str, dict], variants: list[str]) -> list[str]:
    """Each depth model's MALE beside the constant predictor's (the median training range) on the same objects."""
    rows = []
    for v in variants:
        m = metrics.get(v) or {}
        if m.get("male") is None or m.get("male_constant") is None:
            continue
        ratio = m["male"] / m["male_constant"] if m["male_constant"] else float("nan")
        rows.append([v, f"{m['male']:.1f} m", f"{m['male_constant']:.1f} m ({m['constant_range_m']:.0f} m)",
                     f"{ratio:.2f}", _num(m["male_pairs"]), f"`{source_of('results/metrics', v)}`"])
    if not rows:
        return ["(no depth model evaluated)"]
    return markdown.table(["variant", "MALE", "constant predictor", "ratio", "objects", "source"], rows, "lccccl")


def by_class(metrics: dict[str, dict], variants: list[str]) -> list[str]:
    """AP@[.5:.95] / AP@.5 of each class (mAP is their mean) beside the class-agnostic mAP; variants with the same
    per-class APs (a frozen detector gives every depth variant 2d_only's boxes) share one row."""
    groups: dict[str, list[str]] = {}   # same per-class APs -> the variants, in table order
    for v in variants:
        m = metrics.get(v) or {}
        if m.get("map_by_class") is not None:
            groups.setdefault(json.dumps([m["map_by_class"], m.get("map_class_agnostic")], sort_keys=True),
                              []).append(v)
    if not groups:
        return ["(no variant evaluated with per-class AP)"]
    top = metrics[next(iter(groups.values()))[0]]
    classes = list(top["map_by_class"])

    def pct(v):
        return "--" if v is None else f"{100 * v:.1f}"

    rows = []
    for names in groups.values():
        m = metrics[names[0]]
        label = names[0] if len(names) == 1 else f"{names[0]} and {len(names) - 1} more"
        cells = [f"{pct(m['map_by_class'].get(c, {}).get('ap'))} / {pct(m['map_by_class'].get(c, {}).get('ap50'))}"
                 for c in classes]
        rows.append([label, f"{pct(m.get('map'))} / {pct(m.get('map50'))}",
                     f"{pct(m.get('map_class_agnostic'))} / {pct(m.get('map50_class_agnostic'))}", *cells])
    header = ["variants", "mAP / mAP@.5", "class-agnostic",
              *(f"{c} ({top['map_by_class'][c]['truths']})" for c in classes)]
    return markdown.table(header, rows, "l" + "c" * (len(header) - 1))


def class_confusion(metrics: dict[str, dict], variant: str) -> list[str]:
    """One variant's truths by true class (rows) and the class of the detection that took each (columns)."""
    c = (metrics.get(variant) or {}).get("class_confusion")
    if not c or not c.get("by_true_class"):
        return []
    columns = list(next(iter(c["by_true_class"].values())))
    lines = [f"What `{variant}` detected each truth as (every detection down to predict's threshold, matched to "
             f"the truths of any class at IoU >= {c['iou']:.1f} by COCO's greedy rule):", "",
             *markdown.table(["true class", *columns],
                             [[name, *(_num(row[k]) for k in columns)] for name, row in c["by_true_class"].items()],
                             "l" + "c" * len(columns))]
    return lines + [""]


def _num(v) -> str:
    """A count: as is when every seed agrees (an int), else the mean over seeds to one decimal."""
    return "--" if v is None else str(v) if isinstance(v, int) else f"{v:.1f}"


def _pct_or_m(metric: str, v: float | None, signed: bool = False) -> str:
    if v is None:
        return "--"
    scale, unit = (100, " pp" if signed else " %") if metric != "male" else (1, " m")
    return f"{scale * v:+.1f}{unit}" if signed else f"{scale * v:.1f}{unit}"


def _diff_cell(run: SeededResults, metric: str, a: str, b: str, metric_b: str | None = None) -> str:
    """a - b over the same seeds and flights (bold: distinguishable from 0), its interval and each seed's value;
    "--" without a b (no variant has the metric: no best)."""
    if b is None:
        return "--"
    d = difference(run, a, b, metric, metric_b)
    if d.value is None:
        return "--"
    text = fmt_diff(metric, d).split(" (")[0]
    each = ", ".join("--" if v is None else f"{(1 if metric == 'male' else 100) * v:+.1f}" for v in d.per_seed)
    return (f"**{text}**" if d.distinguishable else text) + f" ({each})"


def _best_of(metrics: dict[str, dict], variants: list[str], metric: str, mode: str) -> str | None:
    have = [(metrics[v][metric], v) for v in variants if (metrics.get(v) or {}).get(metric) is not None]
    if not have:
        return None
    return (max if mode == "max" else min)(have, key=lambda t: t[0])[1]


def paired_comparisons(metrics: dict[str, dict], run: SeededResults | None, variants: list[str]) -> list[str]:
    """Each depth variant against the best of the table (Fitness, MALE; by the mean over seeds) and against the
    constant predictor, each difference over seeds x flights, then each seed's own difference in brackets."""
    if run is None:
        return ["(no per-seed results: no paired comparison)"]
    best_fit = _best_of(metrics, variants, "fitness", "max")
    best_male = _best_of(metrics, variants, "male", "min")
    rows = []
    for v in variants:
        if (metrics.get(v) or {}).get("fitness") is None or v not in run.metrics:
            continue
        rows.append([v, _diff_cell(run, "fitness", v, best_fit), _diff_cell(run, "male", v, best_male),
                     _diff_cell(run, "fitness", v, v, "fitness_constant"), _diff_cell(run, "male", v, v, "male_constant")])
    if not rows:
        return ["(no depth model evaluated)"]
    return markdown.table(["variant", f"Fitness - best ({best_fit})", f"MALE - best ({best_male})",
                           "Fitness - constant", "MALE - constant"], rows, "lcccc")


def matchings(metrics: dict[str, dict], variants: list[str]) -> list[str]:
    rows = []
    for v in variants:
        by = (metrics.get(v) or {}).get("by_matching")
        if not by:
            continue
        iou, cen = by.get("iou") or {}, by.get("centre") or {}
        rows.append([v, _pct_or_m("fitness", iou.get("fitness")), _pct_or_m("male", iou.get("male")),
                     _pct_or_m("map", iou.get("map")), _pct_or_m("fitness", cen.get("fitness")),
                     _pct_or_m("male", cen.get("male")), _pct_or_m("map", cen.get("ap_centre"))])
    lines = markdown.table(["variant", "IoU: Fitness", "IoU: MALE", "IoU: mAP", "centre: Fitness", "centre: MALE",
                            "centre: AP"], rows, "lcccccc")
    return lines if len(lines) > 2 else ["(no variant evaluated)"]


def claims_table(verdicts: list[Verdict]) -> list[str]:
    if not verdicts:
        return ["(no claims checked)"]
    return markdown.table(["claim", "verdict", "this run", "to decide it (80 % power)", "the paper"],
                          [[c.text, f"**{c.verdict}**", c.numbers, c.needs or "--", c.paper] for c in verdicts])


def bootstrap_line(metrics: dict[str, dict], run: SeededResults | None) -> str:
    """What the intervals cover: the training seeds and the flight resamples (named by the split they resample,
    params ``evaluate.split``), and how they are combined."""
    boots = [] if run is None else [(v, b) for v, per_seed in run.bootstrap.items() for b in per_seed.values()]

    def split_of(name: str, b: dict) -> str:
        return str(b.get("split") or (metrics.get(name) or {}).get("split") or "evaluation")

    draws = sorted({(b.get("samples"), len(b.get("flights") or []), split_of(n, b), b.get("seed"))
                    for n, b in boots})
    if not draws:
        return "Intervals: none (no results/bootstrap/<variant>/seed<S>.json)."
    splits = ", ".join(sorted({d[2] for d in draws}))
    text = "; ".join(f"{n} resamples of {f} {split} flights (seed {s})" for n, f, split, s in draws)
    seeds = ", ".join(map(str, run.seeds))
    return (f"Every value is the mean over the training seeds {seeds} (params `seeds`); intervals in brackets: 95 %, "
            f"over the seeds and a bootstrap over {splits} flights, {text} "
            "(`results/bootstrap/<variant>/seed<S>.json`, "
            "params `evaluate.bootstrap`), combined by `pipeline/metrics/hierarchical.py`.")


def _value(curve: dict, name: str, epoch: int, kind: str) -> str:
    v = dict(curve.get(name, [])).get(epoch)
    if v is None:
        return "--"
    return {"pct": f"{100 * v:.1f} %", "m": f"{v:.1f} m", "lr": f"{v:.2e}"}.get(kind, f"{v:.3f}")


def training_curves(curves: dict[str, dict[int, dict]], variants: list[str], seeds: list[int]) -> list[str]:
    """Per epoch, per seed, for a variant trained several epochs (the detector's learning curve); the last epoch
    of every variant and seed."""
    if not curves:
        return ["(no training curves found under results/curves)"]
    out = []
    for v in variants:
        for s in seeds:
            c = (curves.get(v) or {}).get(s) or {}
            epochs = sorted({e for curve in c.values() for e, _ in curve})
            if len(epochs) < 2:
                continue
            out += [f"`{v}`, seed {s}, per epoch:", ""]
            out += markdown.table(["epoch", "train loss", "lr (end)", "val mAP", "val mAP@.5", "val Fitness",
                                   "val MALE"],
                                  [[e, _value(c, "train/loss/total", e, ""), _value(c, "train/lr", e, "lr"),
                                    _value(c, "val/map", e, "pct"), _value(c, "val/map50", e, "pct"),
                                    _value(c, "val/fitness", e, "pct"), _value(c, "val/male", e, "m")] for e in epochs],
                                  "r")
            out.append("")
    rows = []
    for v in variants:
        for s in seeds:
            c = (curves.get(v) or {}).get(s)
            if not c or not any(c.values()):
                rows.append([v, s, "--", "--", "--", "--", "--"])
                continue
            e = max(e for curve in c.values() for e, _ in curve)
            rows.append([v, s, e, _value(c, "train/loss/total", e, ""), _value(c, "val/map", e, "pct"),
                         _value(c, "val/fitness", e, "pct"), _value(c, "val/male", e, "m")])
    out += ["Last epoch of every variant and seed:", "",
            *markdown.table(["variant", "seed", "epochs", "train loss", "val mAP", "val Fitness", "val MALE"], rows,
                            "lrrrrrr")]
    return out


def demote(text: str) -> str:
    """Datasheet headings two levels down, so that its title nests under the report's "## Datasheet"."""
    return "\n".join("##" + ln if ln.startswith("#") else ln for ln in text.splitlines())


def entropy_block(interp: Table) -> list[str]:
    """The bin models' mean entropy beside table 01: interpolation can only move a depth the probabilities
    leave room for (one-hot: nothing)."""
    c = interp.companion
    if c is None:
        return []
    return ["Mean entropy of the bin probabilities (`depth_probs`) on the detections MALE is computed on (matched, "
            "with a range, at the Fitness operating point); ln K = ln 8 = 2.079 nats is uniform, 0 one-hot "
            f"(`results/tables/{c.name}.csv`):", "", to_markdown(c), sources_line(c, latex=False), ""]
