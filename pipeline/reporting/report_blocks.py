"""The Markdown blocks REPORT.md's sections are made of, beside the paper's tables: where each table's numbers
came from, the Fitness operating points, the constant predictor, AP by class, the paired comparisons, the matching
criteria, the claims, the bootstrap's draws, the training curves and the datasheet nested under its heading.

Each takes the run's JSONs (``results/metrics``, ``results/bootstrap``, ``results/curves``) and returns lines (or
one line) of Markdown; a block with nothing to show says so in one line.
"""

from __future__ import annotations

import json

from pipeline.reporting.claims import Verdict
from pipeline.reporting.comparisons import paired, values
from pipeline.reporting.render import to_markdown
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

    lines = ["| variant | Fitness | t_c | t_IoU | mF1_OD | mF1_DE | mAP@.5 | MALE | source |",
             "| :--- | :---: | :---: | :---: | :---: | :---: | :---: | :---: | :--- |"]
    for v in variants:
        m = metrics.get(v)
        if m is None:
            continue
        male = "--" if m.get("male") is None else f"{m['male']:.1f} m"
        tc = "--" if m.get("t_c") is None else f"{m['t_c']:.2f}"
        ti = "--" if m.get("t_iou") is None else f"{m['t_iou']:.2f}"
        lines.append(f"| {v} | {pct(m.get('fitness'))} | {tc} | {ti} | {pct(m.get('mf1_od'))} | "
                     f"{pct(m.get('mf1_de'))} | {pct(m.get('map50'))} | {male} | `results/metrics/{v}.json` |")
    return lines


def against_constant(metrics: dict[str, dict], variants: list[str]) -> list[str]:
    """Each depth model's MALE beside the constant predictor's (the median training range) on the same objects."""
    lines = ["| variant | MALE | constant predictor | ratio | objects | source |",
             "| :--- | :---: | :---: | :---: | :---: | :--- |"]
    for v in variants:
        m = metrics.get(v) or {}
        if m.get("male") is None or m.get("male_constant") is None:
            continue
        ratio = m["male"] / m["male_constant"] if m["male_constant"] else float("nan")
        lines.append(f"| {v} | {m['male']:.1f} m | {m['male_constant']:.1f} m ({m['constant_range_m']:.0f} m) | "
                     f"{ratio:.2f} | {m['male_pairs']} | `results/metrics/{v}.json` |")
    return lines if len(lines) > 2 else ["(no depth model evaluated)"]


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

    lines = ["| variants | mAP / mAP@.5 | class-agnostic | "
             + " | ".join(f"{c} ({top['map_by_class'][c]['truths']})" for c in classes) + " |",
             "| :--- | :---: | :---: | " + " | ".join(":---:" for _ in classes) + " |"]
    for names in groups.values():
        m = metrics[names[0]]
        label = names[0] if len(names) == 1 else f"{names[0]} and {len(names) - 1} more"
        cells = [f"{pct(m['map_by_class'].get(c, {}).get('ap'))} / {pct(m['map_by_class'].get(c, {}).get('ap50'))}"
                 for c in classes]
        lines.append(f"| {label} | {pct(m.get('map'))} / {pct(m.get('map50'))} | "
                     f"{pct(m.get('map_class_agnostic'))} / {pct(m.get('map50_class_agnostic'))} | "
                     + " | ".join(cells) + " |")
    return lines


def class_confusion(metrics: dict[str, dict], variant: str) -> list[str]:
    """One variant's truths by true class (rows) and the class of the detection that took each (columns)."""
    c = (metrics.get(variant) or {}).get("class_confusion")
    if not c or not c.get("by_true_class"):
        return []
    columns = list(next(iter(c["by_true_class"].values())))
    lines = [f"What `{variant}` detected each truth as (every detection down to predict's threshold, matched to "
             f"the truths of any class at IoU >= {c['iou']:.1f} by COCO's greedy rule):", "",
             "| true class | " + " | ".join(columns) + " |",
             "| :--- | " + " | ".join(":---:" for _ in columns) + " |"]
    lines += [f"| {name} | " + " | ".join(str(row[k]) for k in columns) + " |"
              for name, row in c["by_true_class"].items()]
    return lines + [""]


def _pct_or_m(metric: str, v: float | None, signed: bool = False) -> str:
    if v is None:
        return "--"
    scale, unit = (100, " pp" if signed else " %") if metric != "male" else (1, " m")
    return f"{scale * v:+.1f}{unit}" if signed else f"{scale * v:.1f}{unit}"


def _diff_cell(metric: str, a, b, pa, pb) -> str:
    d = paired(a, b, pa, pb)
    if d.value is None:
        return "--"
    scale = 1 if metric == "male" else 100
    text = _pct_or_m(metric, d.value, signed=True)
    if d.lo is not None:
        text += f" [{scale * d.lo:+.1f}, {scale * d.hi:+.1f}]"
    return f"**{text}**" if d.distinguishable else text


def _best_of(metrics: dict[str, dict], variants: list[str], metric: str, mode: str) -> str | None:
    have = [(metrics[v][metric], v) for v in variants if (metrics.get(v) or {}).get(metric) is not None]
    if not have:
        return None
    return (max if mode == "max" else min)(have, key=lambda t: t[0])[1]


def paired_comparisons(metrics: dict[str, dict], bootstrap: dict[str, dict], variants: list[str]) -> list[str]:
    """Each depth variant against the best of the table (Fitness, MALE) and against the constant predictor."""
    best_fit = _best_of(metrics, variants, "fitness", "max")
    best_male = _best_of(metrics, variants, "male", "min")
    lines = [f"| variant | Fitness - best ({best_fit}) | MALE - best ({best_male}) | Fitness - constant | "
             "MALE - constant |", "| :--- | :---: | :---: | :---: | :---: |"]
    for v in variants:
        m, b = metrics.get(v) or {}, bootstrap.get(v)
        if m.get("fitness") is None:
            continue
        bf, bm = metrics.get(best_fit) or {}, metrics.get(best_male) or {}
        cells = [
            _diff_cell("fitness", values(b, "fitness"), values(bootstrap.get(best_fit), "fitness"),
                       m.get("fitness"), bf.get("fitness")),
            _diff_cell("male", values(b, "male"), values(bootstrap.get(best_male), "male"), m.get("male"),
                       bm.get("male")),
            _diff_cell("fitness", values(b, "fitness"), values(b, "fitness_constant"), m.get("fitness"),
                       m.get("fitness_constant")),
            _diff_cell("male", values(b, "male"), values(b, "male_constant"), m.get("male"), m.get("male_constant")),
        ]
        lines.append(f"| {v} | " + " | ".join(cells) + " |")
    return lines if len(lines) > 2 else ["(no depth model evaluated)"]


def matchings(metrics: dict[str, dict], variants: list[str]) -> list[str]:
    lines = ["| variant | IoU: Fitness | IoU: MALE | IoU: mAP | centre: Fitness | centre: MALE | centre: AP |",
             "| :--- | :---: | :---: | :---: | :---: | :---: | :---: |"]
    for v in variants:
        by = (metrics.get(v) or {}).get("by_matching")
        if not by:
            continue
        iou, cen = by.get("iou") or {}, by.get("centre") or {}
        lines.append(f"| {v} | {_pct_or_m('fitness', iou.get('fitness'))} | {_pct_or_m('male', iou.get('male'))} | "
                     f"{_pct_or_m('map', iou.get('map'))} | {_pct_or_m('fitness', cen.get('fitness'))} | "
                     f"{_pct_or_m('male', cen.get('male'))} | {_pct_or_m('map', cen.get('ap_centre'))} |")
    return lines if len(lines) > 2 else ["(no variant evaluated)"]


def claims_table(verdicts: list[Verdict]) -> list[str]:
    if not verdicts:
        return ["(no claims checked)"]
    lines = ["| claim | verdict | this run | the paper |", "| :--- | :--- | :--- | :--- |"]
    for c in verdicts:
        lines.append(f"| {c.text} | **{c.verdict}** | {c.numbers} | {c.paper} |")
    return lines


def bootstrap_line(metrics: dict[str, dict], bootstrap: dict[str, dict]) -> str:
    """The draws behind the intervals, named by the split they resample (params ``evaluate.split``)."""
    def split_of(name: str, b: dict) -> str:
        return str(b.get("split") or (metrics.get(name) or {}).get("split") or "evaluation")

    draws = sorted({(b.get("samples"), len(b.get("flights") or []), split_of(n, b), b.get("seed"))
                    for n, b in bootstrap.items()})
    if not draws:
        return "Intervals: none (no results/bootstrap/*.json)."
    splits = ", ".join(sorted({d[2] for d in draws}))
    text = "; ".join(f"{n} resamples of {f} {split} flights (seed {s})" for n, f, split, s in draws)
    return (f"Intervals in brackets: 95 % percentile intervals of a bootstrap over {splits} flights, {text} "
            "(`results/bootstrap/<variant>.json`, params `evaluate.bootstrap`).")


def _value(curve: dict, name: str, epoch: int, kind: str) -> str:
    v = dict(curve.get(name, [])).get(epoch)
    if v is None:
        return "--"
    return {"pct": f"{100 * v:.1f} %", "m": f"{v:.1f} m", "lr": f"{v:.2e}"}.get(kind, f"{v:.3f}")


def training_curves(curves: dict[str, dict], variants: list[str]) -> list[str]:
    """Per epoch for a variant trained several epochs (the detector's learning curve); the last epoch of each."""
    if not curves:
        return ["(no training curves found under results/curves)"]
    out = []
    for v in variants:
        epochs = sorted({e for c in curves.get(v, {}).values() for e, _ in c})
        if len(epochs) > 1:
            c = curves[v]
            out += [f"`{v}`, per epoch:", "", "| epoch | train loss | lr (end) | val mAP | val mAP@.5 | val Fitness "
                    "| val MALE |", "|---:|---:|---:|---:|---:|---:|---:|"]
            out += [f"| {e} | {_value(c, 'train/loss/total', e, '')} | {_value(c, 'train/lr', e, 'lr')} | "
                    f"{_value(c, 'val/map', e, 'pct')} | {_value(c, 'val/map50', e, 'pct')} | "
                    f"{_value(c, 'val/fitness', e, 'pct')} | {_value(c, 'val/male', e, 'm')} |" for e in epochs]
            out.append("")
    out += ["Last epoch of every variant:", "", "| variant | epochs | train loss | val mAP | val Fitness | val MALE |",
            "|---|---:|---:|---:|---:|---:|"]
    for v in variants:
        c = curves.get(v)
        if not c:
            out.append(f"| {v} | -- | -- | -- | -- | -- |")
            continue
        e = max(e for curve in c.values() for e, _ in curve)
        out.append(f"| {v} | {e} | {_value(c, 'train/loss/total', e, '')} | {_value(c, 'val/map', e, 'pct')} | "
                   f"{_value(c, 'val/fitness', e, 'pct')} | {_value(c, 'val/male', e, 'm')} |")
    return out


def demote(markdown: str) -> str:
    """Datasheet headings two levels down, so that its title nests under the report's "## Datasheet"."""
    return "\n".join("##" + ln if ln.startswith("#") else ln for ln in markdown.splitlines())


def entropy_block(interp: Table) -> list[str]:
    """The bin models' mean entropy beside table 01: interpolation can only move a depth the probabilities
    leave room for (one-hot: nothing)."""
    c = interp.companion
    if c is None:
        return []
    return ["Mean entropy of the bin probabilities (`depth_probs`) on the detections MALE is computed on (matched, "
            "with a range, at the Fitness operating point); ln K = ln 8 = 2.079 nats is uniform, 0 one-hot "
            f"(`results/tables/{c.name}.csv`):", "", to_markdown(c), sources_line(c, latex=False), ""]
