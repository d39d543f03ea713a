"""Table 02 (runtime) and results/RUNTIME.md, the ``runtime`` stage's: its rows from params.yaml
``runtime.models`` (``runtime_rows``), in their order, labelled as the paper does where it has the (variant,
interpolation); the runtime JSONs checked against those rows (a JSON missing for a row, or one no row declares, is
an error naming the file); where each row was measured; and the paper's runtime claims (claims.yaml kind
``runtime``).

Measured milliseconds differ between runs and machines, so none of this is in REPORT.md (stage ``tables``): that
report stays byte-reproducible and links RUNTIME.md (``RUNTIME_REPORT``, beside it).

Bold: the best inference and post-processing among the depth models (the paper does not bold the 2D-only
reference), by ``pipeline.reporting.table.bold_best``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pipeline.core.atomic import write_text_atomic
from pipeline.core import markdown
from pipeline.core.errors import AOTFormatError
from pipeline.interpolation import DISPLAY_NAMES, INTERPOLATIONS
from pipeline.core.params import ParamsError
from pipeline.reporting.claims import MEASURED_KINDS, HOLDS, RunResults, Verdict, check_claims, load_claims
from pipeline.reporting.tables_config import TablesConfig
from pipeline.reporting.render import latex_escape, plain_text, to_markdown
from pipeline.reporting.result_blocks import claims_table, sources_line
from pipeline.reporting.table import Cell, Row, Table, bold_best
from pipeline.core.variants import is_2d_only

# The paper's labels of table 02's rows by (trained variant, bin interpolation); a row params.yaml
# ``runtime.models`` declares outside these is labelled by ``runtime_label``'s fallback.
RUNTIME_LABELS = {
    ("2d_only", "none"): "2D Only",
    ("sigmoid_sl1", "none"): r"Sigmoid \& Smooth L1",
    ("cls_sa_sl1", "none"): "SA/SL1",
    ("cls_sa_sl1", "sinfit"): r"SA/SL1 \& SinFit",
    ("ordinal", "none"): "Ordinal Regression",
}
RUNTIME_ROW_KEYS = ("variant", "interpolation")
# Where table 02's rows live in params.yaml (dotted: a bare module-like name string would read as an import of
# the models package to tests/test_layering.py).
RUNTIME_ROWS_PARAM = "runtime.models"
# What a runtime JSON records about where it was measured (RUNTIME.md's "Where each row was measured").
MEASUREMENT_KEYS = ("variant", "device", "precision", "input_size", "machine", "threads", "torch", "rounds")
SPREAD_KEYS = ("inference_ms", "postprocess_ms")   # shown with the range of their round medians
# The runtime report's file name, beside REPORT.md: REPORT.md links it so (dvc.yaml's runtime --report-out).
RUNTIME_REPORT = "RUNTIME.md"


@dataclass(frozen=True)
class RuntimeRow:
    """One row of table 02: params.yaml ``runtime.models`` ``name: {variant, interpolation}``."""

    name: str               # results/runtime/<name>.json
    variant: str            # the trained variant timed
    interpolation: str      # pipeline.interpolation name ("none": the bin centre)
    two_d: bool             # the registry's 2D-only rule (pipeline.core.variants.is_2d_only)


def runtime_label(variant: str, interpolation: str) -> str:
    """The row's LaTeX label: the paper's where it has the (variant, interpolation), else the variant's name and
    the interpolation's display name (e.g. ``direct\\_sl1 \\& SinFit``)."""
    known = RUNTIME_LABELS.get((variant, interpolation))
    if known is not None:
        return known
    text = latex_escape(variant)
    return text if interpolation == "none" else rf"{text} \& {DISPLAY_NAMES[interpolation]}"


def runtime_rows(section: Any, variants: dict[str, Any], file: str = "params.yaml") -> tuple[RuntimeRow, ...]:
    """Table 02's rows from the params ``runtime`` section (only its ``models`` is read here; the other keys belong
    to the runtime stage), in their order, each checked: a mapping with exactly ``variant`` (registered) and
    ``interpolation`` (a pipeline.interpolation name)."""
    if section is not None and not isinstance(section, dict):
        raise ParamsError(f"{file}: runtime: expected a mapping, got {section!r}")
    models = (section or {}).get(RUNTIME_ROWS_PARAM.split(".")[1])
    if not isinstance(models, dict) or not models:
        raise ParamsError(f"{file}: runtime.models: expected a mapping of table 02's rows "
                          f"(name: {{variant, interpolation}}), got {models!r}")
    rows = []
    for name, spec in models.items():
        where = f"runtime.models.{name}"
        if not isinstance(spec, dict):
            raise ParamsError(f"{file}: {where}: expected {{variant, interpolation}}, got {spec!r}")
        unknown = sorted(set(spec) - set(RUNTIME_ROW_KEYS))
        missing = [k for k in RUNTIME_ROW_KEYS if k not in spec]
        if unknown or missing:
            raise ParamsError(f"{file}: {where}: unknown key(s) {unknown}, missing key(s) {missing} "
                              f"(known: {list(RUNTIME_ROW_KEYS)})")
        variant, interpolation = spec["variant"], spec["interpolation"]
        if not isinstance(variant, str) or variant not in (variants or {}):
            raise ParamsError(f"{file}: {where}.variant: {variant!r} is not a variant of params 'variants' "
                              f"(registered: {', '.join(variants or {})})")
        if interpolation not in INTERPOLATIONS:
            raise ParamsError(f"{file}: {where}.interpolation: expected one of {list(INTERPOLATIONS)}, "
                              f"got {interpolation!r}")
        rows.append(RuntimeRow(str(name), variant, interpolation, is_2d_only(variants, variant, file=file)))
    return tuple(rows)


def check_sinfit_row(rows: tuple[RuntimeRow, ...], sinfit_runtime: str) -> None:
    """params.yaml ``tables.sinfit_runtime`` must name a row of ``runtime.models`` timed with SinFit (the paper's
    "SA/SL1 & SinFit" row): the two sections must agree, or the name points at a file that is not that row."""
    sinfit = [r.name for r in rows if r.interpolation == "sinfit"]
    if sinfit_runtime not in sinfit:
        raise AOTFormatError(f"tables.sinfit_runtime {sinfit_runtime!r} is not a row of runtime.models with "
                             f"interpolation sinfit ({', '.join(sinfit) or 'none'})", file="params.yaml")


def read_runtime_dir(runtime_dir: str | Path) -> dict[str, dict[str, Any]]:
    """Every ``<name>.json`` of the folder by name (sorted); a missing folder is empty (``check_runtime_files`` then
    names the first row without its file); a file that is not a JSON object is an error naming it."""
    folder = Path(runtime_dir)
    if not folder.is_dir():
        return {}
    out: dict[str, dict[str, Any]] = {}
    for path in sorted(folder.glob("*.json")):
        try:
            record = json.loads(path.read_text(encoding="utf-8"))
        except json.JSONDecodeError as exc:
            raise AOTFormatError(f"not JSON ({exc}); rerun the runtime stage", file=str(path)) from None
        if not isinstance(record, dict):
            raise AOTFormatError(f"expected a JSON object, got {type(record).__name__}", file=str(path))
        out[path.stem] = record
    return out


def check_runtime_files(rows: tuple[RuntimeRow, ...], runtime: dict[str, dict],
                        runtime_dir: str = "results/runtime") -> None:
    """Every declared row has its JSON and every JSON is a declared row (a renamed row must fail, not print --
    or vanish); a JSON's own ``name``/``variant`` must be its row's."""
    declared = {r.name: r for r in rows}
    for name in declared:
        if name not in runtime:
            raise AOTFormatError(f"no runtime measurement for table 02's row {name!r} (params.yaml runtime.models; "
                                 f"run the runtime stage)", file=f"{runtime_dir}/{name}.json")
    for name, r in runtime.items():
        if name not in declared:
            raise AOTFormatError(f"not a row of table 02: params.yaml runtime.models declares "
                                 f"{', '.join(declared)} (a renamed or removed row? delete the file)",
                                 file=f"{runtime_dir}/{name}.json")
        for key, want in (("name", name), ("variant", declared[name].variant)):
            if r.get(key) is not None and r[key] != want:
                raise AOTFormatError(f"{key} {r[key]!r}, but params.yaml runtime.models.{name} says {want!r} "
                                     f"(stale measurement: rerun the runtime stage)", file=f"{runtime_dir}/{name}.json")


def measurement_conditions(runtime: dict[str, dict]) -> str:
    """The caption's sentence: input size, precision, device and GFLOPs convention as recorded by the benchmark
    (all runs agree or are listed)."""
    def values(key: str, fmt=str) -> str:
        found = sorted({fmt(r[key]) for r in runtime.values() if r.get(key) is not None})
        return "; ".join(found) or "unknown"

    def size(v) -> str:
        h, w = (v, v) if isinstance(v, (int, float)) else (list(v) * 2)[:2]
        return rf"${int(h)} \times {int(w)}$ px"

    esc = lambda key: latex_escape(values(key))  # noqa: E731
    return (rf"Results measured with {values('input_size', size)} image resolution, batch size 1 and "
            rf"{esc('precision')} using PyTorch on {esc('device')}. GFLOPs: {esc('gflops_convention')}.")


def where_measured(runtime: dict[str, dict], runtime_dir: str = "results/runtime") -> list[str]:
    """RUNTIME.md's Markdown table of where each runtime row was timed, from its own JSON (older files may lack the
    newer keys: shown as --)."""
    if not runtime:
        return [f"(no {runtime_dir}/*.json)"]
    rows = []
    for name, r in runtime.items():
        spread = [_with_spread(r, k) for k in SPREAD_KEYS]
        cells = ["--" if r.get(k) is None else str(r.get(k)).replace("|", "/") for k in MEASUREMENT_KEYS]
        rows.append([name, *spread, *cells, f"`{runtime_dir}/{name}.json`"])
    return markdown.table(["name", *(f"{k} [rounds]" for k in SPREAD_KEYS), *MEASUREMENT_KEYS, "source"], rows)


def _with_spread(r: dict[str, Any], key: str) -> str:
    """``12.345 [12.1, 12.9]``: the median of the round medians and their range (-- where not measured)."""
    if r.get(key) is None:
        return "--"
    lo, hi = r.get(f"{key}_spread") or (None, None)
    return f"{r[key]:.3f}" + ("" if lo is None else f" [{lo:.3f}, {hi:.3f}]")


def _gflops_decimals(runtime: dict[str, dict]) -> int:
    vals = [r["gflops"] for r in runtime.values() if r.get("gflops") is not None]
    return 1 if vals and min(vals) >= 10 else 2


def runtime_table(runtime: dict[str, dict], rows: tuple[RuntimeRow, ...],
                  runtime_dir: str = "results/runtime") -> Table:
    """``rows``: params.yaml ``runtime.models`` (``runtime_rows``), in their order; consecutive 2D-only rows and
    consecutive depth rows form the sections (the paper: 2D Only, then the depth models)."""
    if not rows:
        raise AOTFormatError("table 02 has no rows: params.yaml runtime.models declares none", file="params.yaml")
    dec = _gflops_decimals(runtime)
    sections: list[tuple[tuple[Row, ...], ...]] = []
    current: list[Row] = []
    for i, spec in enumerate(rows):
        if current and spec.two_d != rows[i - 1].two_d:
            sections.append((tuple(current),))
            current = []
        r = runtime.get(spec.name, {})
        label = runtime_label(spec.variant, spec.interpolation)
        cells = (Cell(r.get("parameters"), "int"), Cell(r.get("gflops"), "num", dec),
                 Cell(r.get("inference_ms"), "ms"), Cell(r.get("postprocess_ms"), "ms"))
        current.append(Row((label,), (plain_text(label),), cells, f"{runtime_dir}/{spec.name}.json", spec.name,
                           two_d=spec.two_d))
    sections.append((tuple(current),))
    table = Table(
        name="02_performance",
        caption=("Inference benchmark results on representative models for regression, classification, "
                 "classification with bin interpolation, and ordinal regression. " + measurement_conditions(runtime)),
        label="tab:performance",
        header=("Method", "Parameters", "GFLOPs", "Inference", "Postprocessing"),
        csv_header=("method", "variant", "parameters", "gflops", "inference_ms", "postprocess_ms"),
        align="l c c c c",
        sections=tuple(sections),
        keys="parameters, gflops, inference_ms, postprocess_ms",
    )
    depth_model = lambda row: not row.two_d  # noqa: E731  (the registry's rule, through the row's variant)
    table = bold_best(table, 2, "min", depth_model)
    return bold_best(table, 3, "min", depth_model)


# ---------------------------------------------------------------- results/RUNTIME.md

@dataclass(frozen=True)
class RuntimeInputs:
    """Everything the ``runtime`` stage reads: table 02's rows, their JSONs (checked against the rows) and
    the runtime claims' verdicts on them."""

    rows: tuple[RuntimeRow, ...]
    runtime: dict[str, dict]                      # results/runtime/<name>.json by name
    runtime_dir: str = "results/runtime"
    claims: list[Verdict] = field(default_factory=list)


def read_runtime_inputs(params: dict[str, Any], cfg: TablesConfig, runtime_dir: str | Path,
                        file: str = "params.yaml") -> RuntimeInputs:
    """params ``runtime.models`` (the rows), ``variants`` (their 2D-only rule) and ``tables.sinfit_runtime``
    (checked against the rows); every JSON of ``runtime_dir``, which must be exactly the declared rows; the
    claims of ``MEASURED_KINDS`` checked on them."""
    variants = params.get("variants") or {}
    rows = runtime_rows(params.get("runtime"), variants, file=file)
    check_sinfit_row(rows, cfg.sinfit_runtime)
    runtime = read_runtime_dir(runtime_dir)
    check_runtime_files(rows, runtime, str(runtime_dir))
    claims = load_claims(variants=set(variants), kinds=MEASURED_KINDS)
    return RuntimeInputs(rows, runtime, str(runtime_dir), check_claims(claims, RunResults(runtime=runtime)))


def render_runtime_report(table: Table, inputs: RuntimeInputs, tables_dir: str = "results/runtime_table") -> str:
    """RUNTIME.md: table 02 with the files it was read from, where each row was measured, and the runtime claims.
    Its numbers are measurements, so (unlike REPORT.md) its bytes change from run to run."""
    sources = sources_line(table, latex=False) + f" LaTeX: `{tables_dir}/{table.name}.tex`."
    lines = [
        "# aotdepth runtime",
        "",
        "Regenerated by `dvc repro` (stage `runtime`): every row timed in one process, round by round, the order "
        "rotating, so that a drift of the machine falls on every row alike; each figure is the median of the row's "
        "round medians, and their range is its spread. These are measurements of the machine that ran them, so "
        "they differ between runs and between machines; that is why they are here and not in "
        "[REPORT.md](REPORT.md), whose bytes a fresh `dvc repro` reproduces.",
        "",
        "## Table 3: runtime (paper table 02_performance)",
        "",
        to_markdown(table),
        sources,
        "",
        "## Where each row was measured",
        "",
        "From each row's own JSON:",
        "",
        *where_measured(inputs.runtime, inputs.runtime_dir),
        "",
        "## The paper's runtime claims, checked",
        "",
        "Claims and the paper's numbers: `pipeline/reporting/claims.yaml` (kind `runtime`: decided only when timed "
        "under the paper's conditions, the same device kind, precision and input size, and only where the rounds' "
        "spread leaves no doubt).",
        "",
        *claims_table(inputs.claims),
    ]
    return "\n".join(lines).rstrip() + "\n"


def runtime_summary(inputs: RuntimeInputs) -> str:
    """The stage's closing line: rows and claims that hold."""
    held = sum(v.verdict == HOLDS for v in inputs.claims)
    return f"{len(inputs.rows)} rows; {held} of {len(inputs.claims)} runtime claims hold"


def write_runtime_report(params: dict[str, Any], runtime_dir: str | Path, tables_out: str | Path,
                         report_out: str | Path, file: str = "params.yaml") -> str:
    """Table 02 (``tables_out``: .tex, .md, .csv) and RUNTIME.md (``report_out``) from the runtime JSONs of
    ``runtime_dir``, checked against params ``runtime.models`` before anything is written; returns the closing
    line (``runtime_summary``)."""
    from pipeline.reporting.render import write_table
    from pipeline.reporting.tables_config import tables_config

    inputs = read_runtime_inputs(params, tables_config(params.get("tables"), file=file), runtime_dir, file=file)
    table = runtime_table(inputs.runtime, inputs.rows, inputs.runtime_dir)
    write_table(table, tables_out)
    write_text_atomic(report_out, render_runtime_report(table, inputs, str(tables_out)))
    return f"{table.name} -> {tables_out}; report -> {report_out} ({runtime_summary(inputs)})"
