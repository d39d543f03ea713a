"""``results/REPORT.md``: the three tables (Markdown), the figures and the datasheet, with where they came from.

Every number in it is read from a file it names (results/metrics/<variant>.json, results/bootstrap/<variant>.json,
results/runtime/<name>.json, results/datasheet.md, the seed record bench/records/seeds.json). No wall-clock time, no
absolute path and nothing about the machine that runs ``tables``: the same inputs give the same bytes. The machine of
each runtime measurement is the one its runtime JSON records (of the seed record, the one it records).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from pipeline.claims import Verdict
from pipeline.comparisons import paired, values
from pipeline.seeds import seed_section
from pipeline.tables import Table, to_markdown


def describe_source(params: dict[str, Any]) -> str:
    dl = params.get("download") or {}
    source = dl.get("source", "unknown")
    if source == "synthetic":
        s = dl.get("synthetic") or {}
        return (f"synthetic AOT-format tree (seed {s.get('seed')}, {s.get('flights')} flights over "
                f"{', '.join(s.get('parts') or [])}, {s.get('seconds')} s each at 10 Hz)")
    if source == "s3":
        s = dl.get("s3") or {}
        parts = s.get("parts") or []
        signing = f"requests signed with AWS profile {s['profile']!r}" if s.get("profile") else "anonymous requests"
        where = f", endpoint {s['endpoint_url']}" if s.get("endpoint_url") else ""
        return (f"the public AOT S3 bucket {s.get('bucket', '')} ({signing}{where})"
                f"{': ' + ', '.join(parts) if parts else ''}")
    if source == "local":
        s = dl.get("local") or {}
        root = s.get("root")
        parts = s.get("parts") or []
        place = f"root {Path(str(root)).name}" if root else f"at download.out ({dl.get('out', 'data/raw')})"
        return f"a local AOT copy ({place}){': ' + ', '.join(parts) if parts else ''}"
    return str(source)


RUNTIME_KEYS = ("variant", "device", "precision", "input_size", "machine", "threads", "torch")


def describe_runtime(runtime: dict[str, dict]) -> list[str]:
    """Where each runtime row was timed, from its own JSON (older files may lack the newer keys: shown as --)."""
    if not runtime:
        return ["(no results/runtime/*.json)"]
    lines = ["| name | " + " | ".join(RUNTIME_KEYS) + " | source |",
             "| :--- | " + " | ".join(":---" for _ in RUNTIME_KEYS) + " | :--- |"]
    for name, r in runtime.items():
        cells = ["--" if r.get(k) is None else str(r.get(k)).replace("|", "/") for k in RUNTIME_KEYS]
        lines.append(f"| {name} | " + " | ".join(cells) + f" | `results/runtime/{name}.json` |")
    return lines


def _sources(table: Table, latex: bool = True) -> str:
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


def _operating_points(metrics: dict[str, dict], variants: list[str]) -> list[str]:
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


def _against_constant(metrics: dict[str, dict], variants: list[str]) -> list[str]:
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


def _by_class(metrics: dict[str, dict], variants: list[str]) -> list[str]:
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


def _class_confusion(metrics: dict[str, dict], variant: str) -> list[str]:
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


def _paired_comparisons(metrics: dict[str, dict], bootstrap: dict[str, dict], variants: list[str]) -> list[str]:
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


def _matchings(metrics: dict[str, dict], variants: list[str]) -> list[str]:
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


def _claims(verdicts: list[Verdict]) -> list[str]:
    if not verdicts:
        return ["(no claims checked)"]
    lines = ["| claim | verdict | this run | the paper |", "| :--- | :--- | :--- | :--- |"]
    for c in verdicts:
        lines.append(f"| {c.text} | **{c.verdict}** | {c.numbers} | {c.paper} |")
    return lines


def _bootstrap_line(metrics: dict[str, dict], bootstrap: dict[str, dict]) -> str:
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


def _training_curves(curves: dict[str, dict], variants: list[str]) -> list[str]:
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


def _demote(markdown: str) -> str:
    """Datasheet headings two levels down, so that its title nests under the report's "## Datasheet"."""
    return "\n".join("##" + ln if ln.startswith("#") else ln for ln in markdown.splitlines())


def _entropy(interp: Table) -> list[str]:
    """The bin models' mean entropy beside table 01: interpolation can only move a depth the probabilities
    leave room for (one-hot: nothing)."""
    c = interp.companion
    if c is None:
        return []
    return ["Mean entropy of the bin probabilities (`depth_probs`) on the detections MALE is computed on (matched, "
            "with a range, at the Fitness operating point); ln K = ln 8 = 2.079 nats is uniform, 0 one-hot "
            f"(`results/tables/{c.name}.csv`):", "", to_markdown(c), _sources(c, latex=False), ""]


def render_report(
    tables: list[Table],
    metrics: dict[str, dict],
    runtime: dict[str, dict],
    params: dict[str, Any],
    figures: list[str],
    datasheet: str | None,
    *,
    bootstrap: dict[str, dict] | None = None,
    claims: list[Verdict] | None = None,
    per_range: str | None = None,
    curves: dict[str, dict] | None = None,
    seeds: dict | None = None,
    seeds_source: str | None = None,
) -> str:
    """``figures``: paths relative to results/ (e.g. ``figures/02_depth_histograms.png``); ``per_range``: the
    per-range figure, relative to results/; ``curves``: pipeline.curves.read_curves of results/curves; ``seeds``: the
    seed record of bench.bench_seeds read from ``seeds_source`` (None: params.yaml names none)."""
    bootstrap = bootstrap or {}
    results, interp, perf = tables
    variants = [r.variant for r in results.rows]
    splits = sorted({metrics[v].get("split") for v in variants if v in metrics and metrics[v].get("split")})
    frames = sorted({metrics[v].get("frames_evaluated") for v in variants
                     if v in metrics and metrics[v].get("frames_evaluated") is not None})
    quarantined = sorted({metrics[v].get("frames_quarantined") for v in variants
                          if v in metrics and metrics[v].get("frames_quarantined") is not None})
    matching = sorted({metrics[v].get("matching") for v in variants if v in metrics and metrics[v].get("matching")})
    out = [
        "# aotdepth results",
        "",
        "Regenerated by `dvc repro` (stage `tables`); every number below is read from the file named beside it.",
        "",
        "## Where these numbers come from",
        "",
        f"- Data source: {describe_source(params)} (params.yaml `download`)",
        f"- Profile: {params.get('profile') or 'embedded default (params.yaml)'} (params.yaml `profile`, written by "
        "`python -m pipeline.profiles`)",
        f"- Evaluation split: {', '.join(splits) or '--'} (params.yaml `evaluate.split`), "
        f"{', '.join(map(str, frames)) or '--'} frames evaluated (the predicted ones; "
        f"{', '.join(map(str, quarantined)) or '--'} quarantined left out)",
        f"- Matching of detections to truths: {', '.join(matching) or '--'} (params.yaml `evaluate.matching`)",
        f"- Variants evaluated: {sum(1 for v in variants if v in metrics)} of {len(variants)}"
        " (a row without metrics prints --)",
        f"- {_bootstrap_line(metrics, bootstrap)}",
        "",
        "## Table 1: results (paper table 00_results)",
        "",
        to_markdown(results),
        _sources(results),
        "",
        _bootstrap_line(metrics, bootstrap) + " Bold: the best, where distinguishable from the runner-up "
        "(their paired difference's interval excludes 0).",
        "",
        "Operating points of the Fitness score (the arg-max over t_c and t_IoU):",
        "",
        *_operating_points(metrics, variants),
        "",
        "Depth error against a constant predictor that answers the median training range for every object, on the",
        "same matched objects (MALE at each model's Fitness operating point; ratio < 1: the model beats it):",
        "",
        *_against_constant(metrics, variants),
        "",
        "## 2D detection by class",
        "",
        "mAP is the mean over the classes with a truth in the split (COCO's rule), so a class that the detector "
        "never names right scores 0 however well its boxes sit; the class-agnostic mAP scores every truth and "
        "detection as one class. AP@[.5:.95] / AP@.5 in %, truths in brackets:",
        "",
        *_by_class(metrics, variants),
        "",
        *_class_confusion(metrics, variants[0] if variants else ""),
        "## Seed variance",
        "",
        *seed_section(seeds, seeds_source, metrics, params),
        "",
        "## Paired comparisons",
        "",
        "Differences on the same flight resamples (a - b, 95 % interval in brackets); **bold**: distinguishable "
        "from zero (the interval excludes 0). Fitness - constant: against the same detections with the constant "
        "range as depth (its own operating point); MALE - constant: on the same objects.",
        "",
        *_paired_comparisons(metrics, bootstrap, variants),
        "",
        "## The paper's claims, checked",
        "",
        "Claims and the paper's numbers: `pipeline/claims.yaml` (its header gives the rule of each verdict). "
        "Undecided: this run's intervals cannot tell at this sample size, or the run cannot test the claim.",
        "",
        *_claims(claims or []),
        "",
        "## IoU and centre-distance matching",
        "",
        "Most far AOT objects carry fixed 6 x 6 or 16 x 16 px placeholder boxes, against which IoU punishes a "
        "correct detection; centre matching takes a truth whose centre lies within max(radius_px, radius_factor x "
        "its larger side) of the detection's (params.yaml `evaluate.centre`). AP with the centre criterion in "
        "place of IoU.",
        "",
        *_matchings(metrics, variants),
        "",
        "## Table 2: bin interpolation (paper table 01_results_interpolation)",
        "",
        to_markdown(interp),
        _sources(interp),
        "",
        _bootstrap_line(metrics, bootstrap),
        "",
        *_entropy(interp),
        "## Table 3: runtime (paper table 02_performance)",
        "",
        to_markdown(perf),
        _sources(perf),
        "",
        "Where each runtime row was measured (its own JSON):",
        "",
        *describe_runtime(runtime),
        "",
        "## Per range",
        "",
        "MALE and detection recall per 100 m bin of the true range, every variant, with 95 % intervals "
        "(`results/per_range/per_range.csv`):",
        "",
        f"![per_range]({per_range})" if per_range else "(no per-range figure)",
        "",
        "## Training curves",
        "",
        "Logged by `train@<variant>` with dvclive (`results/curves/<variant>/`; `dvc plots show` draws them): the "
        "mean training loss of each epoch, the learning rate at its end, and the EMA weights scored on params.yaml "
        "`train.val_split` after it (the paper's post-processing, IoU matching).",
        "",
        *_training_curves(curves or {}, variants),
        "",
        "## Figures",
        "",
    ]
    if figures:
        out += [f"![{Path(f).stem}]({f})" for f in figures]
    else:
        out.append("(no figure found under results/figures)")
    out += ["", "## Datasheet", "", "From `results/datasheet.md`:", ""]
    out.append(_demote(datasheet).rstrip() if datasheet else "(results/datasheet.md not found)")
    return "\n".join(out).rstrip() + "\n"
