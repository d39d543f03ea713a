"""``results/REPORT.md``: the three tables (Markdown), the figures and the datasheet, with where they came from.

Every number in it is read from a file it names (results/metrics/<variant>.json, results/runtime/<name>.json,
results/datasheet.md). No wall-clock time and no absolute path: the same inputs on the same machine give the same
bytes (the hardware line names the machine, which is part of where the numbers came from).
"""

from __future__ import annotations

import os
import platform
import sys
from pathlib import Path
from typing import Any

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
        parts = s.get("parts") or dl.get("parts") or []
        return f"the public AOT S3 bucket (anonymous){' ' + ', '.join(parts) if parts else ''}"
    if source == "local":
        path = (dl.get("local") or {}).get("path") or dl.get("path") or ""
        return f"a local AOT copy{' (' + Path(str(path)).name + ')' if path else ''}"
    return str(source)


def describe_hardware(runtime: dict[str, dict]) -> list[str]:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            names = [ln.split(":", 1)[1].strip() for ln in fh if ln.startswith("model name")]
        cpu = names[0] if names else cpu
    except OSError:
        pass
    lines = [f"- Machine: {platform.system()} {platform.machine()}, {cpu}, {os.cpu_count()} logical CPUs; "
             f"Python {sys.version.split()[0]}"]
    for key, label in (("device", "Runtime device"), ("precision", "Runtime precision"),
                       ("input_size", "Runtime input size")):
        found = sorted({str(r.get(key)) for r in runtime.values() if r.get(key) is not None})
        if found:
            lines.append(f"- {label}: {', '.join(found)} (from results/runtime/*.json)")
    return lines


def _sources(table: Table) -> str:
    """The files the printed numbers were read from; rows without a file print -- and are named as such."""
    files, missing = [], []
    for row in table.rows:
        has_value = any(c.value is not None for c in row.cells)
        target = files if has_value else missing
        if row.source not in files + missing:
            target.append(row.source)
    text = f"Numbers read from ({table.keys}): " + (", ".join(f"`{f}`" for f in files) or "no file") + "."
    if missing:
        text += " Not found (rows print --): " + ", ".join(f"`{f}`" for f in missing) + "."
    return text + f" The CSV's `variant` column names each row's file. LaTeX: `results/tables/{table.name}.tex`."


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


def _demote(markdown: str) -> str:
    """Datasheet headings two levels down, so that its title nests under the report's "## Datasheet"."""
    return "\n".join("##" + ln if ln.startswith("#") else ln for ln in markdown.splitlines())


def render_report(
    tables: list[Table],
    metrics: dict[str, dict],
    runtime: dict[str, dict],
    params: dict[str, Any],
    figures: list[str],
    datasheet: str | None,
) -> str:
    """``figures``: paths relative to results/ (e.g. ``figures/02_depth_histograms.png``)."""
    results, interp, perf = tables
    variants = [r.variant for r in results.rows]
    splits = sorted({metrics[v].get("split") for v in variants if v in metrics and metrics[v].get("split")})
    out = [
        "# aotdepth results",
        "",
        "Regenerated by `dvc repro` (stage `tables`); every number below is read from the file named beside it.",
        "",
        "## Where these numbers come from",
        "",
        f"- Data source: {describe_source(params)}",
        f"- Profile: {params.get('profile') or 'embedded default (params.yaml)'}",
        f"- Evaluation split: {', '.join(splits) or '--'} (params.yaml `evaluate.split`)",
        *describe_hardware(runtime),
        f"- Variants evaluated: {sum(1 for v in variants if v in metrics)} of {len(variants)}"
        " (a row without metrics prints --)",
        "",
        "## Table 1: results (paper table 00_results)",
        "",
        to_markdown(results),
        _sources(results),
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
        "## Table 2: bin interpolation (paper table 01_results_interpolation)",
        "",
        to_markdown(interp),
        _sources(interp),
        "",
        "## Table 3: runtime (paper table 02_performance)",
        "",
        to_markdown(perf),
        _sources(perf),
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
