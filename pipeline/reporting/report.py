"""``results/REPORT.md``: tables 1 and 2 (Markdown), the figures and the datasheet, with where they came from.

Every number in it is read from a file it names (results/metrics/<variant>/seed<S>.json,
results/bootstrap/<variant>/seed<S>.json, results/curves/<variant>/seed<S>/, results/datasheet.md): per variant the
mean over the training seeds (params ``seeds``), with intervals and verdicts over seeds x flights. No wall-clock
time, no absolute path, no measured runtime and nothing about the machine that runs ``tables``: the same inputs give
the same bytes, so a fresh ``dvc repro`` reproduces them. Table 3 (runtime) is measured: its section only links
``RUNTIME.md`` (stage ``runtime``, ``pipeline.reporting.runtime_table``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pipeline.reporting.acceptance import (TARGETS, claims_block, constant_block, curves_block, detector_block,
                                           kendall_block)
from pipeline.reporting.claims import Verdict
from pipeline.reporting.render import to_markdown
from pipeline.reporting.result_blocks import (against_constant, bootstrap_line, by_class, claims_table,
                                              class_confusion, demote, entropy_block, matchings, operating_points,
                                              paired_comparisons, sources_line, training_curves)
from pipeline.reporting.runtime_table import RUNTIME_REPORT
from pipeline.reporting.over_seeds import SeededResults
from pipeline.reporting.seed_variance import seed_section
from pipeline.reporting.table import Table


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


# ---------------------------------------------------------------- REPORT.md, one function per "## " section

@dataclass(frozen=True)
class ReportInputs:
    """Everything REPORT.md reads. Paths in it (``figures``, ``per_range``) are relative to the report's folder."""

    tables: list[Table]                    # build_tables: 00_results, 01_results_interpolation
    metrics: dict[str, dict]               # per variant: its seeds' aggregate (pipeline.reporting.over_seeds)
    params: dict[str, Any]                 # the params sections it shows (download, profile, seeds)
    figures: list[str] = field(default_factory=list)    # e.g. figures/02_depth_histograms.png
    datasheet: str | None = None           # the text of results/datasheet.md (None: not found)
    results: SeededResults | None = None   # every variant x seed (None: no per-seed section can be shown)
    claims: list[Verdict] = field(default_factory=list)
    per_range: str | None = None           # the per-range figure
    curves: dict[str, dict] = field(default_factory=dict)   # pipeline.reporting.training_curves.read_seed_curves
    learning_curves: str | None = None     # the learning-curve figure (pipeline.reporting.learning_figure)
    detectors: tuple[str, ...] | None = None        # the registry's 2D-only variants (None: from the metrics)
    depth_variants: tuple[str, ...] | None = None   # the registry's depth variants (None: from the metrics)
    runtime_report: str = RUNTIME_REPORT   # table 3's file (stage runtime), relative to the report's folder

    @property
    def variants(self) -> list[str]:
        """The variants in table 00's row order (every section lists them so)."""
        return [r.variant for r in self.tables[0].rows]

    @property
    def seeds(self) -> list[int]:
        return [] if self.results is None else list(self.results.seeds)

    def depth(self) -> list[str]:
        """The depth variants in table order (the registry's; without it, those evaluated with a MALE)."""
        if self.depth_variants is not None:
            return [v for v in self.variants if v in self.depth_variants]
        return [v for v in self.variants if (self.metrics.get(v) or {}).get("male") is not None]

    def detector(self) -> str | None:
        """The 2D detector every depth variant starts from (the first 2D-only variant)."""
        if self.detectors is not None:
            return next((v for v in self.variants if v in self.detectors), None)
        return next((v for v in self.variants if v in self.metrics and self.metrics[v].get("fitness") is None
                     and self.metrics[v].get("male") is None), None)

    def recorded(self, key: str) -> list:
        """The distinct values the evaluated variants' metrics record under ``key``, sorted."""
        return sorted({self.metrics[v].get(key) for v in self.variants
                       if v in self.metrics and self.metrics[v].get(key) is not None})


def _title(r: ReportInputs) -> list[str]:
    return ["# aotdepth results", "",
            "Regenerated by `dvc repro` (stage `tables`); every number below is read from the file named beside it.",
            ""]


def _provenance(r: ReportInputs) -> list[str]:
    splits, matching = [s for s in r.recorded("split") if s], [m for m in r.recorded("matching") if m]
    frames, quarantined = r.recorded("frames_evaluated"), r.recorded("frames_quarantined")
    return [
        "## Where these numbers come from",
        "",
        f"- Data source: {describe_source(r.params)} (params.yaml `download`)",
        f"- Profile: {r.params.get('profile') or 'embedded default (params.yaml)'} (params.yaml `profile`, written by "
        "`python -m pipeline.core.profiles`)",
        f"- Evaluation split: {', '.join(splits) or '--'} (params.yaml `evaluate.split`), "
        f"{', '.join(map(str, frames)) or '--'} frames evaluated (the predicted ones; "
        f"{', '.join(map(str, quarantined)) or '--'} quarantined left out)",
        f"- Matching of detections to truths: {', '.join(matching) or '--'} (params.yaml `evaluate.matching`)",
        f"- Variants evaluated: {sum(1 for v in r.variants if v in r.metrics)} of {len(r.variants)}"
        " (a row without metrics prints --)",
        f"- Training seeds: {', '.join(map(str, r.seeds)) or '--'} (params.yaml `seeds`): every variant trained and "
        "evaluated once per seed",
        f"- {bootstrap_line(r.metrics, r.results)}",
        "",
    ]


def _acceptance(r: ReportInputs) -> list[str]:
    if r.results is None:
        return ["## Acceptance", "", "(no per-seed results: nothing to accept)", ""]
    depth, detector = r.depth(), r.detector()
    detectors = [] if detector is None else [detector]
    return [
        "## Acceptance",
        "",
        "Whether this run can rank the depth variants: each target over every training seed, PASS or FAIL, with the "
        "numbers that decide it.",
        "",
        "### (a) Depth variants against the constant predictor",
        "",
        "MALE of each depth variant / MALE of the constant predictor (the median training range for every object) "
        "on the same matched objects, per seed (< 1: the variant beats it):",
        "",
        *constant_block(r.results, depth, TARGETS),
        "",
        "### (b) The MALE ranking across seeds",
        "",
        *kendall_block(r.results, depth, TARGETS),
        "",
        "### (c) The 2D detector",
        "",
        *detector_block(r.results, detector, TARGETS),
        "",
        "### (d) The paper's claims over seeds x flights",
        "",
        "Each difference: mean over seeds [95 % interval over seeds x flights] (seeds x flights; each seed's own "
        "difference); a claim holds only where the interval excludes 0 the claimed way.",
        "",
        *claims_block(r.claims),
        "",
        "### (e) Learning curves per seed",
        "",
        *curves_block(r.curves, detectors, depth, r.seeds, r.learning_curves),
        "",
    ]


def _results(r: ReportInputs) -> list[str]:
    results = r.tables[0]
    return [
        "## Table 1: results (paper table 00_results)",
        "",
        to_markdown(results),
        sources_line(results),
        "",
        bootstrap_line(r.metrics, r.results) + " Bold: the best, where distinguishable from the runner-up "
        "(their paired difference's interval over seeds x flights excludes 0).",
        "",
        "Operating points of the Fitness score (the arg-max over t_c and t_IoU; means over seeds):",
        "",
        *operating_points(r.metrics, r.variants),
        "",
        "Depth error against a constant predictor that answers the median training range for every object, on the",
        "same matched objects (MALE at each model's Fitness operating point; ratio < 1: the model beats it):",
        "",
        *against_constant(r.metrics, r.variants),
        "",
    ]


def _detection_by_class(r: ReportInputs) -> list[str]:
    return [
        "## 2D detection by class",
        "",
        "mAP is the mean over the classes with a truth in the split (COCO's rule), so a class that the detector "
        "never names right scores 0 however well its boxes sit; the class-agnostic mAP scores every truth and "
        "detection as one class. AP@[.5:.95] / AP@.5 in %, truths in brackets:",
        "",
        *by_class(r.metrics, r.variants),
        "",
        *class_confusion(r.metrics, r.variants[0] if r.variants else ""),
    ]


def _seed_variance(r: ReportInputs) -> list[str]:
    return ["## Seed variance", "", *seed_section(r.results, r.variants), ""]


def _comparisons(r: ReportInputs) -> list[str]:
    return [
        "## Paired comparisons",
        "",
        "Differences on the same seeds and flight resamples (a - b: mean over seeds, 95 % interval over seeds x "
        "flights in brackets, then each seed's difference); **bold**: distinguishable from zero (the interval "
        "excludes 0). Fitness - constant: against the same detections with the constant range as depth (its own "
        "operating point); MALE - constant: on the same objects.",
        "",
        *paired_comparisons(r.metrics, r.results, r.variants),
        "",
    ]


def _paper_claims(r: ReportInputs) -> list[str]:
    return [
        "## The paper's claims, checked",
        "",
        "Claims and the paper's numbers: `pipeline/reporting/claims.yaml` (its header gives the rule of each verdict). "
        "Undecided: this run's intervals cannot tell at this sample size, or the run cannot test the claim. For an "
        "undecided comparison, \"to decide it\" gives the training seeds (at this run's flights) and the evaluated "
        "flights (at its seeds) at which the interval would exclude 0 in 80 % of runs, were the observed "
        "difference the true one (`pipeline/reporting/sample_size.py`, from this run's seed, flight and interaction "
        "variance; checked by simulation). It is as uncertain as the observed difference: a small effect seen in "
        "few seeds may need far more or far fewer. `dvc exp run -S 'seeds=[0,1,2,3,4,5,6]'` runs more seeds.",
        "",
        *claims_table(r.claims),
        "",
    ]


def _matching(r: ReportInputs) -> list[str]:
    return [
        "## IoU and centre-distance matching",
        "",
        "Most far AOT objects carry fixed 6 x 6 or 16 x 16 px placeholder boxes, against which IoU punishes a "
        "correct detection; centre matching takes a truth whose centre lies within max(radius_px, radius_factor x "
        "its larger side) of the detection's (params.yaml `evaluate.centre`). AP with the centre criterion in "
        "place of IoU.",
        "",
        *matchings(r.metrics, r.variants),
        "",
    ]


def _interpolation(r: ReportInputs) -> list[str]:
    interp = r.tables[1]
    return [
        "## Table 2: bin interpolation (paper table 01_results_interpolation)",
        "",
        to_markdown(interp),
        sources_line(interp),
        "",
        bootstrap_line(r.metrics, r.results),
        "",
        *entropy_block(interp),
    ]


def _runtime(r: ReportInputs) -> list[str]:
    return [
        "## Table 3: runtime (paper table 02_performance)",
        "",
        f"Table 02, where each of its rows was measured and the paper's runtime claim are in "
        f"[results/{Path(r.runtime_report).name}]({r.runtime_report}) (stage `runtime`, from "
        "`results/runtime/<row>.json`). They are measurements of the machine that ran the `runtime` stage, so they "
        "differ between runs and machines; kept apart, they leave this report's bytes to the run's results alone, "
        "and a fresh `dvc repro` reproduces them.",
        "",
    ]


def _per_range(r: ReportInputs) -> list[str]:
    return [
        "## Per range",
        "",
        "MALE and detection recall per 100 m bin of the true range, every variant (means over seeds), with 95 % "
        "intervals over seeds x flights (`results/per_range/per_range.csv`):",
        "",
        f"![per_range]({r.per_range})" if r.per_range else "(no per-range figure)",
        "",
    ]


def _curves(r: ReportInputs) -> list[str]:
    return [
        "## Training curves",
        "",
        "Logged by `detector@<seed>` and `train@<variant>` with dvclive (`results/curves/<variant>/seed<S>/`; "
        "`dvc plots show` draws the detectors'): the mean training loss of each epoch, the learning rate at its "
        "end, and the EMA weights scored on params.yaml `train.val_split` after it (the paper's post-processing, IoU "
        "matching).",
        "",
        *training_curves(r.curves, r.variants, r.seeds),
        "",
    ]


def _figures(r: ReportInputs) -> list[str]:
    shown = [f"![{Path(f).stem}]({f})" for f in r.figures] or ["(no figure found under results/figures)"]
    return ["## Figures", "", *shown, ""]


def _datasheet(r: ReportInputs) -> list[str]:
    return ["## Datasheet", "", "From `results/datasheet.md`:", "",
            demote(r.datasheet).rstrip() if r.datasheet else "(results/datasheet.md not found)"]


SECTIONS = (_title, _provenance, _acceptance, _results, _detection_by_class, _seed_variance, _comparisons,
            _paper_claims,
            _matching, _interpolation, _runtime, _per_range, _curves, _figures, _datasheet)


def render_report(inputs: ReportInputs) -> str:
    """REPORT.md: its sections in order, each a list of lines."""
    return "\n".join(line for write in SECTIONS for line in write(inputs)).rstrip() + "\n"
