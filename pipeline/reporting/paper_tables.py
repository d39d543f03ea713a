"""The paper's tables 00 (results) and 01 (interpolation, with the bin-entropy table beside it) from the metrics
JSONs, and ``build_tables``: both from one ``TableInputs``. Table 02 (runtime) is measured, not computed: the
``runtime`` stage writes it (``pipeline.reporting.runtime_table``), so nothing here reads a runtime JSON.

Rows come from the variant registry (params.yaml ``variants``): a layout naming a variant the registry lacks is an
error, and a registered variant the paper's layout does not place gets a row of its own in a last section.
Each value is the mean over the training seeds with its 95 % interval over seeds x flights
(``pipeline.reporting.over_seeds.aggregate``: ``<metric>_lo``/``_hi``).

Bold: the best Fitness, mAP and MALE over all rows (interpolation table: best MALE), where distinguishable from
the runner-up (``distinguishable``: their paired difference over the same seeds and flight resamples; see
``pipeline.reporting.table.bold_best``).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

from pipeline.core.errors import AOTFormatError
from pipeline.interpolation import DISPLAY_NAMES
from pipeline.reporting.render import latex_escape
from pipeline.reporting.over_seeds import SeededResults, difference
from pipeline.reporting.table import Cell, Row, Table, bold_best

# The paper's rows of the interpolation table after "None (baseline)", in its order (pipeline.interpolation names).
INTERPOLATION_ROWS = ("equiangular", "parabola", "sinfit", "maxfit", "sinatanfit")

# ---------------------------------------------------------------- table 00: results

RESULTS_LAYOUT = (
    (("2D Only", (("", "", "2d_only"),)),),
    (("Direct", (("SL1", "SL1", "direct_sl1"), ("MSE", "MSE", "direct_mse"),
                 (r"berHu \cite{laina2016deeper}", "berHu", "direct_berhu"))),
     ("Inverse", (("SL1", "SL1", "inverse_sl1"), ("MSE", "MSE", "inverse_mse"))),
     ("Log", (("SL1", "SL1", "log_sl1"), ("MSE", "MSE", "log_mse"))),
     ("Sigmoid", (("SL1 (Ours)", "SL1 (Ours)", "sigmoid_sl1"), ("MSE (Ours)", "MSE (Ours)", "sigmoid_mse"))),
     ("ReLU-like", (("SL1 (Ours)", "SL1 (Ours)", "relu_sl1"), ("MSE (Ours)", "MSE (Ours)", "relu_mse")))),
    (("Classification", (("CE", "CE", "cls_ce"), ("SA/SL1 (Ours)", "SA/SL1 (Ours)", "cls_sa_sl1"),
                         ("SA/MSE (Ours)", "SA/MSE (Ours)", "cls_sa_mse"))),),
    (("Ordinal Regression", (("", "", "ordinal"),)),),
)


def source_of(metrics_dir: str, variant: str) -> str:
    """Where a row's numbers come from: every training seed's metrics JSON of the variant."""
    return f"{metrics_dir}/{variant}/seed*.json"


def _split_of(metrics: dict[str, dict]) -> str:
    splits = sorted({m.get("split") for m in metrics.values() if m.get("split")})
    return ", ".join(splits) or "test"


def check_layout(layout_variants: list[str], variants: dict[str, Any] | None, what: str) -> None:
    """A layout may only name registered variants (a renamed variant must fail, not print --)."""
    if variants is None:
        return
    unknown = [v for v in layout_variants if v not in variants]
    if unknown:
        raise AOTFormatError(f"{what} names variant(s) {unknown} that params.yaml 'variants' does not register "
                             f"(registered: {', '.join(variants)})", file="params.yaml")


def _ci_cell(m: dict, key: str, kind: str) -> Cell:
    return Cell(m.get(key), kind, lo=m.get(f"{key}_lo"), hi=m.get(f"{key}_hi"))


def results_table(metrics: dict[str, dict], metrics_dir: str = "results/metrics",
                  variants: dict[str, Any] | None = None, distinct=None) -> Table:
    """``variants``: the registry (rows for registered variants outside the paper's layout; layout checked);
    ``distinct(metric, a, b)``: whether variant a's and b's values differ distinguishably (None: unknown)."""
    layout_variants = [v for s in RESULTS_LAYOUT for _, rows in s for *_, v in rows]
    check_layout(layout_variants, variants, "the results table's layout (pipeline/reporting/paper_tables.py)")
    extra = [v for v in (variants or {}) if v not in layout_variants]
    layout = RESULTS_LAYOUT + ((("Other", tuple((v, v, v) for v in extra)),),) if extra else RESULTS_LAYOUT
    sections = []
    for section in layout:
        groups = []
        for method, rows in section:
            out = []
            for i, (loss_tex, loss, variant) in enumerate(rows):
                m = metrics.get(variant, {})
                cells = (_ci_cell(m, "fitness", "percent"), _ci_cell(m, "map", "percent"),
                         _ci_cell(m, "male", "meter"))
                out.append(Row((method if i == 0 else "", latex_escape(loss_tex) if method == "Other" else loss_tex),
                               (method, loss), cells, source_of(metrics_dir, variant), variant, variant))
            groups.append(tuple(out))
        sections.append(tuple(groups))
    split = _split_of({v: metrics[v] for v in layout_variants + extra if v in metrics})
    table = Table(
        name="00_results",
        caption=(rf"Experiment results obtained on the \emph{{{split}}} set. Object detection and depth estimation "
                 r"are jointly evaluated on the proposed Fitness score. 2D mAP and mean absolute localization error "
                 r"(MALE) individually evaluate object detection and depth estimation, respectively."),
        label="tab:results",
        header=("Method", "Loss function", "Fitness", "2D mAP", "MALE"),
        # the paper's "2D mAP" is COCO's: the mean over classes (a class never detected counts as 0)
        markdown_header=("Method", "Loss function", "Fitness", "2D mAP (COCO, class mean)", "MALE"),
        csv_header=("method", "loss_function", "variant", "fitness_percent", "map_percent", "male_m"),
        align="l l c c c",
        sections=tuple(sections),
        keys="fitness, map, male (and their _lo, _hi)",
        intervals=True,
    )
    for column, (metric, mode) in enumerate((("fitness", "max"), ("map", "max"), ("male", "min"))):
        decide = None if distinct is None else (lambda a, b, metric=metric: distinct(metric, a.subject, b.subject))
        table = bold_best(table, column, mode, distinct=decide)
    return table


# ---------------------------------------------------------------- table 01: interpolation

def interpolation_table(metrics: dict[str, dict], variant: str = "cls_sa_sl1",
                        metrics_dir: str = "results/metrics", distinct=None) -> Table:
    m = metrics.get(variant, {})
    source = source_of(metrics_dir, variant)
    rows = [Row(("None (baseline)",), ("None (baseline)",), (_ci_cell(m, "male", "meter"),), source, variant,
                variant)]
    for name in INTERPOLATION_ROWS:
        label = DISPLAY_NAMES[name]
        r = (m.get("interpolation") or {}).get(name, {})
        rows.append(Row((label,), (label,), (_ci_cell(r, "male", "meter"),), source, f"{variant}+{name}",
                        f"{variant}@{name}"))
    table = Table(
        name="01_results_interpolation",
        caption=("Results of the different bin interpolation functions evaluated on mean absolute localization "
                 "error (MALE)."),
        label="tab:interpolation",
        header=("Function", "MALE"),
        csv_header=("function", "variant", "male_m"),
        align="l c",
        sections=((tuple(rows),),),
        keys="male (baseline), interpolation.<function>.male (and their _lo, _hi)",
        intervals=True,
    )
    decide = None if distinct is None else (lambda a, b: distinct("male", a.subject, b.subject))
    return replace(bold_best(table, 0, "min", distinct=decide), companion=bin_entropy_table(metrics, metrics_dir))


# The bin models whose probabilities the entropy table reads: the classification rows of table 00, and ordinal.
BIN_MODEL_ROWS = (("CE", "cls_ce"), ("SA/SL1", "cls_sa_sl1"), ("SA/MSE", "cls_sa_mse"), ("Ordinal", "ordinal"))


def bin_entropy_table(metrics: dict[str, dict], metrics_dir: str = "results/metrics") -> Table:
    """Mean entropy of each bin model's depth_probs (metrics ``bin_entropy``, ``bin_entropy_fraction``: on the
    detections MALE is computed on, at the Fitness operating point). Not one of the paper's tables: Markdown and
    CSV only, beside table 01, since a peaked distribution is what leaves interpolation nothing to move."""
    rows = []
    for label, variant in BIN_MODEL_ROWS:
        m = metrics.get(variant, {})
        cells = (Cell(m.get("bin_entropy"), "num", decimals=3), Cell(m.get("bin_entropy_fraction"), "percent"))
        rows.append(Row((label,), (label,), cells, source_of(metrics_dir, variant), variant, variant))
    return Table(
        name="01_bin_entropy",
        caption="Mean entropy of the bin probabilities (nats; and as a share of ln K, K = 8: 100 % is uniform).",
        label="tab:bin_entropy",
        header=("Model", "Mean entropy [nats]", "Share of ln K"),
        csv_header=("model", "variant", "entropy_nats", "entropy_share_of_ln_k_percent"),
        align="l c c",
        sections=((tuple(rows),),),
        keys="bin_entropy, bin_entropy_fraction",
    )


# ---------------------------------------------------------------- both

@dataclass(frozen=True)
class TableInputs:
    metrics: dict[str, dict] = field(default_factory=dict)   # per variant: its seeds' aggregate (or one run)
    metrics_dir: str = "results/metrics"
    interpolation_variant: str = "cls_sa_sl1"
    variants: dict[str, Any] | None = None        # the params.yaml registry (None: the layout is not checked)
    results: SeededResults | None = None          # every variant x seed (None: no paired data, the paper's rule)


def distinguishable(results: SeededResults):
    """``distinct(metric, a, b)`` for the bold rule: the paired difference over seeds x flights; None when a seed
    of either lacks the metric."""

    def distinct(metric: str, a: str, b: str) -> bool | None:
        d = difference(results, a, b, metric)
        return None if d.value is None else d.distinguishable

    return distinct


def build_tables(inputs: TableInputs) -> list[Table]:
    """Tables 00 and 01 (table 02: ``pipeline.reporting.runtime_table``, stage ``runtime``)."""
    if inputs.variants is not None:
        check_layout([inputs.interpolation_variant], inputs.variants, "tables.interpolation_variant")
    distinct = distinguishable(inputs.results) if inputs.results is not None else None
    return [
        results_table(inputs.metrics, inputs.metrics_dir, inputs.variants, distinct),
        interpolation_table(inputs.metrics, inputs.interpolation_variant, inputs.metrics_dir, distinct),
    ]
