"""The paper's three tables: fed the paper's own numbers they reproduce the paper's LaTeX rows (bold included);
compile-free checks (columns per row, row labels); CSV and Markdown agree with the LaTeX; missing rows print --;
REPORT.md's sections over the training seeds (bootstrap line, curves and seed variance per seed). Tables 00 and 01
are ``build_tables``' (stage tables), table 02 ``runtime_table``'s (stage runtime_table)."""

from __future__ import annotations

import csv
import io
import re

import pytest

from pipeline.core.errors import AOTFormatError
from pipeline.core.params import ParamsError, project_section
from pipeline.reporting.paper_tables import TableInputs, build_tables, results_table
from pipeline.reporting.render import to_csv, to_latex, to_markdown
from pipeline.reporting.report import ReportInputs, render_report
from pipeline.reporting.runtime_table import check_runtime_files, check_sinfit_row, runtime_rows, runtime_table
from pipeline.reporting.over_seeds import SeededResults
from tests.metrics_helpers import project_runtime_rows, runtime_jsons

# The body rows of the paper's tables (tables/00_results.tex, 01_results_interpolation.tex, 02_performance.tex).
PAPER_00 = r"""
2D Only & & -- & \SI{27.7}{\percent} & -- \\ \midrule
\multirow{3}{*}{Direct} & SL1 & \SI{42.2}{\percent} & \SI{26.7}{\percent} & \SI{52.7}{\meter} \\
& MSE & \SI{43.0}{\percent} & \SI{26.9}{\percent} & \SI{50.3}{\meter} \\
& berHu \cite{laina2016deeper} & \SI{43.4}{\percent} & \SI{24.7}{\percent} & \SI{49.6}{\meter} \\ [4px]
\multirow{2}{*}{Inverse} & SL1 & \SI{39.9}{\percent} & \SI{26.4}{\percent} & \SI{92.8}{\meter} \\
& MSE & \SI{35.0}{\percent} & \SI{25.5}{\percent} & \SI{94.7}{\meter} \\ [4px]
\multirow{2}{*}{Log} & SL1 & \SI{48.2}{\percent} & \SI{27.0}{\percent} & \SI{35.5}{\meter} \\
& MSE & \SI{46.7}{\percent} & \SI{26.6}{\percent} & \SI{38.0}{\meter} \\ [4px]
\multirow{2}{*}{Sigmoid} & SL1 (Ours) & \SI{51.6}{\percent} & \SI{25.7}{\percent} & \textbf{\SI{28.9}{\meter}} \\
& MSE (Ours) & \SI{50.4}{\percent} & \SI{25.3}{\percent} & \SI{32.4}{\meter} \\ [4px]
\multirow{2}{*}{ReLU-like} & SL1 (Ours) & \SI{48.3}{\percent} & \SI{27.9}{\percent} & \SI{33.3}{\meter} \\
& MSE (Ours) & \SI{47.7}{\percent} & \SI{28.0}{\percent} & \SI{35.5}{\meter} \\ \midrule
\multirow{3}{*}{Classification} & CE & \SI{50.9}{\percent} & \SI{24.9}{\percent} & \SI{37.9}{\meter} \\
& SA/SL1 (Ours) & \textbf{ \SI{53.6}{\percent}} & \textbf{\SI{28.5}{\percent}} & \SI{37.9}{\meter} \\
& SA/MSE (Ours) & \SI{52.8}{\percent} & \SI{26.9}{\percent} & \SI{38.5}{\meter} \\ \midrule
Ordinal Regression & & \SI{52.7}{\percent} & \SI{27.0}{\percent} & \SI{37.9}{\meter} \\ \bottomrule
"""
PAPER_01 = r"""
None (baseline) & \SI{37.9}{\meter} \\
Equiangular & \SI{31.1}{\meter} \\
Parabola & \SI{32.5}{\meter} \\
SinFit & \textbf{\SI{30.1}{\meter} } \\
MaxFit & \textbf{\SI{30.1}{\meter} } \\
SinAtanFit & \SI{34.6}{\meter} \\ \bottomrule
"""
PAPER_02 = r"""
2D Only & \num{5034321} & \num{56.1} & \SI{21.5}{\milli\second} & \SI{1.5}{\milli\second} \\ \midrule
Sigmoid \& Smooth L1 & \num{5200690} & \num{66.5} & \SI{25.9}{\milli\second} & \textbf{\SI{1.7}{\milli\second}} \\
SA/SL1 & \num{5201369} & \num{66.5} & \textbf{\SI{25.4}{\milli\second}} & \SI{2.9}{\milli\second} \\
SA/SL1 \& SinFit & \num{5201369} & \num{66.5} & \SI{25.5}{\milli\second} & \SI{3.0}{\milli\second} \\
Ordinal Regression & \num{5201951} & \num{66.6} & \SI{25.7}{\milli\second} & \SI{3.0}{\milli\second} \\ \bottomrule
"""
PAPER_ROW_LABELS = ["2D Only", "Direct", "Inverse", "Log", "Sigmoid", "ReLU-like", "Classification",
                    "Ordinal Regression", "SL1", "MSE", "berHu", "SL1 (Ours)", "MSE (Ours)", "CE", "SA/SL1 (Ours)",
                    "SA/MSE (Ours)"]


def _paper_inputs() -> TableInputs:
    """The paper's numbers as our metrics JSONs would hold them (fractions for percentages)."""
    rows = {"direct_sl1": (42.2, 26.7, 52.7), "direct_mse": (43.0, 26.9, 50.3), "direct_berhu": (43.4, 24.7, 49.6),
            "inverse_sl1": (39.9, 26.4, 92.8), "inverse_mse": (35.0, 25.5, 94.7), "log_sl1": (48.2, 27.0, 35.5),
            "log_mse": (46.7, 26.6, 38.0), "sigmoid_sl1": (51.6, 25.7, 28.9), "sigmoid_mse": (50.4, 25.3, 32.4),
            "relu_sl1": (48.3, 27.9, 33.3), "relu_mse": (47.7, 28.0, 35.5), "cls_ce": (50.9, 24.9, 37.9),
            "cls_sa_sl1": (53.6, 28.5, 37.9), "cls_sa_mse": (52.8, 26.9, 38.5), "ordinal": (52.7, 27.0, 37.9)}
    metrics = {v: {"split": "test", "fitness": f / 100, "map": m / 100, "male": e} for v, (f, m, e) in rows.items()}
    metrics["2d_only"] = {"split": "test", "fitness": None, "map": 0.277, "male": None}
    metrics["cls_sa_sl1"]["interpolation"] = {n: {"male": v} for n, v in zip(
        ("equiangular", "parabola", "sinfit", "maxfit", "sinatanfit"), (31.1, 32.5, 30.1, 30.1, 34.6))}
    metrics["shard"] = {"frames": 10}   # other stages' metrics in the same folder are ignored
    return TableInputs(metrics=metrics)


def _paper_runtime() -> dict[str, dict]:
    """The paper's table 02 as our runtime JSONs would hold it."""
    rt = {"2d_only": (5034321, 56.1, 21.5, 1.5), "sigmoid_sl1": (5200690, 66.5, 25.9, 1.7),
          "cls_sa_sl1": (5201369, 66.5, 25.4, 2.9), "cls_sa_sl1_sinfit": (5201369, 66.5, 25.5, 3.0),
          "ordinal": (5201951, 66.6, 25.7, 3.0)}
    runtime = {k: {"parameters": p, "gflops": g, "inference_ms": i, "postprocess_ms": q, "input_size": 2464,
                   "device": "NVIDIA GeForce RTX 3090", "precision": "fp16",
                   "gflops_convention": "multiply-adds at 1232 x 1232"} for k, (p, g, i, q) in rt.items()}
    return runtime


def _paper_tables(inputs: TableInputs | None = None) -> list:
    """Tables 00, 01 (stage tables) and 02 (stage runtime_table) of the paper's numbers."""
    return [*build_tables(inputs or _paper_inputs()), runtime_table(_paper_runtime(), project_runtime_rows())]


def _norm(text: str) -> list[str]:
    return [re.sub(r"\s+", " ", ln).replace("{ ", "{").replace(" }", "}").strip()
            for ln in text.strip().splitlines()]


def _body(latex: str) -> str:
    lines = latex.splitlines()
    start = next(i for i, ln in enumerate(lines) if r"\toprule" in ln) + 2   # skip the header row
    end = next(i for i, ln in enumerate(lines) if r"\bottomrule" in ln)
    return "\n".join(lines[start:end + 1])


def _split_cells(row: str) -> list[str]:
    """Cells of one LaTeX row: '&' outside braces separates; the row end (\\\\ ...) is cut off; \\& is text."""
    row = row.split(r" \\", 1)[0] if r" \\" in row else row
    cells, depth, cur, i = [], 0, "", 0
    while i < len(row):
        ch = row[i]
        if ch == "\\" and i + 1 < len(row) and row[i + 1] == "&":
            cur += r"\&"
            i += 2
            continue
        depth += ch == "{"
        depth -= ch == "}"
        if ch == "&" and depth == 0:
            cells.append(cur.strip())
            cur = ""
        else:
            cur += ch
        i += 1
    return cells + [cur.strip()]


@pytest.mark.parametrize("index,paper", [(0, PAPER_00), (1, PAPER_01), (2, PAPER_02)])
def test_paper_numbers_reproduce_the_paper_rows(index, paper):
    table = _paper_tables()[index]
    assert _norm(_body(to_latex(table))) == _norm(paper)


def test_latex_structure_is_the_papers():
    for table, n_cols, spec in zip(_paper_tables(), (5, 2, 5), ("l l c c c", "l c", "l c c c c")):
        latex = to_latex(table)
        assert latex.startswith(r"\begin{table}[t]") and latex.rstrip().endswith(r"\end{table}")
        assert rf"\begin{{tabular}}{{{spec}}}" in latex and r"\toprule" in latex and r"\label{tab:" in latex
        lines = latex.splitlines()
        start = next(i for i, ln in enumerate(lines) if r"\toprule" in ln) + 1
        end = next(i for i, ln in enumerate(lines) if r"\bottomrule" in ln)
        for row in lines[start:end + 1]:
            assert len(_split_cells(row)) == n_cols, row
            assert row.rstrip().endswith((r"\\", r"\\ [4px]", r"\\ \midrule", r"\\ \bottomrule"))
        assert latex.count("{") == latex.count("}")
    results = to_latex(build_tables(_paper_inputs())[0])
    for label in PAPER_ROW_LABELS:
        assert label in results


def _numbers_from_latex(cell: str) -> str:
    m = re.search(r"\\(?:SI|num)\{\s*([0-9.]+)\s*\}", cell)
    return m.group(1) if m else ("" if cell == "--" else None)


@pytest.mark.parametrize("drop", [(), ("sigmoid_mse", "cls_ce", "2d_only")])
def test_csv_and_markdown_agree_with_latex(drop):
    inputs = _paper_inputs()
    inputs = TableInputs({k: v for k, v in inputs.metrics.items() if k not in drop})
    for table in _paper_tables(inputs):
        latex_rows = [_split_cells(r) for r in _body(to_latex(table)).splitlines()]
        csv_rows = list(csv.reader(io.StringIO(to_csv(table))))
        md_rows = [[c.strip() for c in ln.strip("|").split("|")] for ln in to_markdown(table).splitlines()[2:]]
        assert list(csv_rows[0]) == table.csv_columns
        step = 3 if table.intervals else 1     # value, its interval's low and high end
        assert len(latex_rows) == len(csv_rows) - 1 == len(md_rows) == len(table.rows)
        n_labels = len(table.rows[0].labels)
        for lx, cs, md, row in zip(latex_rows, csv_rows[1:], md_rows, table.rows):
            values_latex = [_numbers_from_latex(c) for c in lx[n_labels:]]
            values_csv = cs[n_labels + 1::step]
            assert values_latex == values_csv
            assert cs[n_labels] == row.variant
            for lc, mc, cc in zip(lx[n_labels:], md[n_labels:], values_csv):
                assert (r"\textbf" in lc) == mc.startswith("**")
                assert (mc == "--") == (cc == "") == (lc == "--")
                if cc:
                    assert mc.strip("*").replace(",", "").startswith(cc)
        if drop and table.name == "00_results":
            missing = [r for r in csv_rows[1:] if r[2] in drop]
            assert missing and all(r[3:] == [""] * 9 for r in missing)


def test_ties_are_all_bold_and_missing_tables_print_dashes():
    empty = [*build_tables(TableInputs()), runtime_table({}, project_runtime_rows())]
    for table in empty:
        assert r"\textbf{\SI" not in to_latex(table) and "--" in to_markdown(table)
    interp = to_markdown(build_tables(_paper_inputs())[1])
    assert interp.count("**30.1 m**") == 2


def test_report_gathers_tables_figures_datasheet_without_absolute_paths():
    inputs = _paper_inputs()
    tables = build_tables(inputs)
    params = {"download": {"source": "synthetic", "synthetic": {"seed": 7, "parts": ["part1"], "flights": 4,
                                                                "seconds": 30}}}
    report = render_report(ReportInputs(tables=tables, metrics=inputs.metrics, params=params,
                                        figures=["figures/02_depth_histograms.png"],
                                        datasheet="# Datasheet\n\n| split | frames |\n|---|---|\n| test | 10 |\n"))
    assert "synthetic AOT-format tree (seed 7" in report
    assert "![02_depth_histograms](figures/02_depth_histograms.png)" in report
    assert "## Datasheet\n" in report and "### Datasheet" in report and "| test | 10 |" in report
    assert "`results/metrics/sigmoid_sl1/seed*.json`" in report and "**53.6 %**" in report
    # table 3 is measured: the report links RUNTIME.md beside it and prints no runtime number or machine
    assert "[results/RUNTIME.md](RUNTIME.md)" in report and "02_performance.tex" not in report
    assert "`results/runtime/cls_sa_sl1_sinfit.json`" not in report and " ms" not in report
    assert "/work/" not in report and "/tmp/" not in report


def test_report_sets_each_depth_model_against_the_constant_predictor():
    inputs = _paper_inputs()
    metrics = dict(inputs.metrics)
    metrics["sigmoid_sl1"] = {**metrics["sigmoid_sl1"], "male": 30.0, "male_constant": 120.0,
                              "constant_range_m": 310.0, "male_pairs": 40}
    report = render_report(ReportInputs(tables=build_tables(inputs), metrics=metrics,
                                        params={}))
    assert "| sigmoid_sl1 | 30.0 m | 120.0 m (310 m) | 0.25 | 40 | `results/metrics/sigmoid_sl1/seed*.json` |" in report
    # variants without a constant baseline in their metrics are not listed
    assert "| direct_sl1 | 52.7 m | " not in report


def test_report_breaks_the_2d_map_down_by_class_and_shares_a_frozen_detectors_row():
    inputs = _paper_inputs()
    by_class = {"Airplane": {"ap": 0.0, "ap50": 0.0, "truths": 107, "detections": 184},
                "Helicopter": {"ap": 0.267, "ap50": 0.578, "truths": 291, "detections": 2712}}
    confusion = {"t_c": 0.0, "iou": 0.5, "by_true_class": {
        "Airplane": {"Airplane": 0, "Helicopter": 79, "missed": 28},
        "Helicopter": {"Airplane": 2, "Helicopter": 221, "missed": 68}}}
    metrics = dict(inputs.metrics)
    for v in ("2d_only", "direct_sl1", "direct_mse"):
        metrics[v] = {**metrics[v], "map": 0.133, "map50": 0.289, "map_class_agnostic": 0.2, "map50_class_agnostic":
                      0.448, "map_by_class": by_class, "class_confusion": confusion}
    metrics["ordinal"] = {**metrics["ordinal"], "map": 0.15, "map50": 0.3, "map_class_agnostic": 0.21,
                          "map50_class_agnostic": 0.45, "map_by_class": {**by_class, "Airplane": {
                              "ap": 0.033, "ap50": 0.02, "truths": 107, "detections": 99}}}
    report = render_report(ReportInputs(tables=build_tables(inputs), metrics=metrics,
                                        params={}))
    section = report[report.index("## 2D detection by class"):report.index("## Seed variance")]
    assert "| variants | mAP / mAP@.5 | class-agnostic | Airplane (107) | Helicopter (291) |" in section
    assert "| 2d_only and 2 more | 13.3 / 28.9 | 20.0 / 44.8 | 0.0 / 0.0 | 26.7 / 57.8 |" in section
    assert "| ordinal | 15.0 / 30.0 | 21.0 / 45.0 | 3.3 / 2.0 | 26.7 / 57.8 |" in section
    assert "| true class | Airplane | Helicopter | missed |" in section
    assert "| Airplane | 0 | 79 | 28 |" in section and "IoU >= 0.5" in section
    # without per-class metrics (an older run) the section says so instead of failing
    bare = render_report(ReportInputs(tables=build_tables(inputs), metrics=inputs.metrics,
                                      params={}))
    assert "(no variant evaluated with per-class AP)" in bare


def test_intervals_in_markdown_csv_and_the_optional_pm_latex():
    from pipeline.reporting.table import Cell

    cell = Cell(0.5, "percent", lo=0.45, hi=0.57)
    assert cell.latex() == r"\SI{50.0}{\percent}" and cell.latex(pm=True) == r"\SI{50.0 \pm 6.0}{\percent}"
    assert cell.markdown() == "50.0 % [45.0, 57.0]"
    assert Cell(None, "meter", lo=1.0, hi=2.0).markdown() == "--" and Cell(3.0, "meter").latex(pm=True) == \
        r"\SI{3.0}{\meter}"
    metrics = {"ordinal": {"split": "test", "fitness": 0.5, "fitness_lo": 0.45, "fitness_hi": 0.57, "map": 0.3,
                           "male": 40.0, "male_lo": 35.5, "male_hi": 44.0}}
    table = results_table(metrics)
    rows = list(csv.reader(io.StringIO(to_csv(table))))
    assert rows[0][3:6] == ["fitness_percent", "fitness_percent_lo", "fitness_percent_hi"]
    ordinal = next(r for r in rows if r[2] == "ordinal")
    assert ordinal[3:] == ["50.0", "45.0", "57.0", "30.0", "", "", "40.0", "35.5", "44.0"]
    assert r"\SI{50.0 \pm 6.0}{\percent}" in to_latex(table, pm=True)
    assert r"\pm" not in to_latex(table)            # the default keeps the paper's layout


def test_provenance_from_the_keys_that_exist():
    from pipeline.reporting.report import describe_source
    from pipeline.reporting.runtime_table import where_measured

    s3 = {"download": {"source": "s3", "s3": {"bucket": "b", "parts": ["part1"], "profile": None}}}
    assert "anonymous requests" in describe_source(s3)
    s3["download"]["s3"]["profile"] = "research"
    assert "signed with AWS profile 'research'" in describe_source(s3)
    local = {"download": {"source": "local", "out": "data/raw", "local": {"root": "/mnt/aot", "parts": ["part1"]}}}
    assert describe_source(local) == "a local AOT copy (root aot): part1"
    local["download"]["local"]["root"] = None
    assert "at download.out (data/raw)" in describe_source(local)
    lines = where_measured({"2d_only": {"variant": "2d_only", "device": "cpu", "machine": "box", "threads": 2},
                            "old": {"device": "cuda"}})
    assert "| 2d_only | -- | -- | 2d_only | cpu | -- | -- | box | 2 | -- | -- |" in lines[2]
    assert lines[3].startswith("| old | -- | -- | -- | cuda |")


def _rows(models: dict) -> tuple:
    return runtime_rows({"runs": 30, "models": models}, project_section("variants"))


def test_runtime_rows_come_from_params_in_order_with_the_registrys_2d_only_rule():
    # a row NAMED 2d_only that times a depth model, and a 2D-only row under another name
    rows = _rows({"baseline": {"variant": "2d_only", "interpolation": "none"},
                  "2d_only": {"variant": "sigmoid_sl1", "interpolation": "none"},
                  "odd": {"variant": "direct_sl1", "interpolation": "sinfit"},
                  "cls_sa_sl1_sinfit": {"variant": "cls_sa_sl1", "interpolation": "sinfit"}})
    runtime = runtime_jsons(rows)
    runtime["baseline"]["inference_ms"] = runtime["baseline"]["postprocess_ms"] = 0.5   # fastest, yet a reference
    table = runtime_table(runtime, rows)
    assert [[r.variant for g in s for r in g] for s in table.sections] == [
        ["baseline"], ["2d_only", "odd", "cls_sa_sl1_sinfit"]]
    assert [r.labels[0] for r in table.rows] == ["2D Only", r"Sigmoid \& Smooth L1", r"direct\_sl1 \& SinFit",
                                                 r"SA/SL1 \& SinFit"]
    assert [r.plain[0] for r in table.rows] == ["2D Only", "Sigmoid & Smooth L1", "direct_sl1 & SinFit",
                                                "SA/SL1 & SinFit"]
    bold = [[c.bold for c in r.cells[2:]] for r in table.rows]
    assert bold == [[False, False], [True, True], [False, True], [False, True]]   # post-processing ties: all bold
    lines = to_csv(table).splitlines()
    assert lines[1] == "2D Only,baseline,5000000,1.50,0.5,0.5" and lines[3].startswith('direct_sl1 & SinFit,odd,')


def test_runtime_files_must_be_the_declared_rows():
    rows = project_runtime_rows()
    runtime = runtime_jsons(rows)
    check_runtime_files(rows, runtime)
    with pytest.raises(AOTFormatError, match=r"results/runtime/ordinal.json.*no runtime measurement"):
        check_runtime_files(rows, {k: v for k, v in runtime.items() if k != "ordinal"})
    with pytest.raises(AOTFormatError, match=r"results/runtime/renamed.json.*not a row of table 02"):
        check_runtime_files(rows, {**runtime, "renamed": {}})
    stale = {**runtime, "ordinal": {**runtime["ordinal"], "variant": "cls_ce"}}
    with pytest.raises(AOTFormatError, match=r"ordinal.json.*variant 'cls_ce'.*says 'ordinal'"):
        check_runtime_files(rows, stale)
    check_sinfit_row(rows, "cls_sa_sl1_sinfit")
    with pytest.raises(AOTFormatError, match=r"tables.sinfit_runtime 'nope'.*cls_sa_sl1_sinfit"):
        check_sinfit_row(rows, "nope")


@pytest.mark.parametrize("models,message", [
    ({}, r"runtime.models: expected a mapping"),
    ({"a": {"variant": "ordinal"}}, r"runtime.models.a: unknown key\(s\) \[\], missing key\(s\) \['interpolation'\]"),
    ({"a": {"variant": "ordinal", "interpolation": "none", "runs": 3}}, r"unknown key\(s\) \['runs'\]"),
    ({"a": {"variant": "nope", "interpolation": "none"}}, r"runtime.models.a.variant: 'nope' is not a variant"),
    ({"a": {"variant": "ordinal", "interpolation": "cubic"}}, r"runtime.models.a.interpolation: expected one of"),
    ({"a": "ordinal"}, r"runtime.models.a: expected \{variant, interpolation\}"),
])
def test_runtime_rows_are_read_strictly(models, message):
    with pytest.raises(ParamsError, match=message):
        _rows(models)


def test_the_project_runtime_rows_give_the_papers_labels():
    rows = project_runtime_rows()
    assert [r.name for r in rows] == list(project_section("runtime")["models"])
    assert [r.two_d for r in rows] == [True, False, False, False, False]
    table = runtime_table(runtime_jsons(rows), rows)
    assert [r.labels[0] for r in table.rows] == ["2D Only", r"Sigmoid \& Smooth L1", "SA/SL1", r"SA/SL1 \& SinFit",
                                                 "Ordinal Regression"]


@pytest.mark.parametrize("split", ["val", "test"])
def test_report_names_the_split_the_bootstrap_resamples(split):
    inputs = _paper_inputs()
    metrics = {k: {**v, "split": split} for k, v in inputs.metrics.items()}
    boot = {v: {s: {"seed": 0, "samples": 5, "flights": ["a", "b"], "split": split, "values": {}} for s in (0, 3)}
            for v in ("sigmoid_sl1", "ordinal")}
    run = SeededResults((0, 3), {v: {s: metrics[v] for s in (0, 3)} for v in boot}, boot)
    report = render_report(ReportInputs(tables=build_tables(inputs), metrics=metrics,
                                        params={}, results=run))
    assert f"a bootstrap over {split} flights, 5 resamples of 2 {split} flights (seed 0)" in report
    assert "Every value is the mean over the training seeds 0, 3 (params `seeds`)" in report
    other = "test" if split == "val" else "val"
    assert f"{other} flights" not in report


def test_report_shows_the_learning_curve_and_every_variants_last_epoch_per_seed(tmp_path):
    from models.engine.dvclive_log import write_curves
    from pipeline.reporting.training_curves import read_seed_curves

    epoch = {"total": 3.0, "iou": 1.0, "obj": 1.0, "cls": 1.0, "l1": 0.0, "de": 0.0, "lr": 1e-3}
    for seed in (0, 1):
        write_curves(tmp_path / "2d_only" / f"seed{seed}", [
            {**epoch, "epoch": e, "val": {"map": 0.01 * e + 0.1 * seed, "map50": 0.02 * e, "fitness": None,
                                          "male": None}} for e in (1, 2)])
    write_curves(tmp_path / "sigmoid_sl1" / "seed1", [{**epoch, "epoch": 1, "val": {"map": 0.05, "map50": 0.1,
                                                                                    "fitness": 0.25, "male": 80.0}}])
    curves = read_seed_curves(tmp_path, ["2d_only", "sigmoid_sl1", "cls_ce"], [0, 1])
    assert set(curves) == {"2d_only", "sigmoid_sl1"} and set(curves["sigmoid_sl1"]) == {1}
    assert curves["2d_only"][1]["val/map"] == [(1, pytest.approx(0.11)), (2, pytest.approx(0.12))]
    inputs = _paper_inputs()
    run = SeededResults((0, 1), {}, {})
    report = render_report(ReportInputs(tables=build_tables(inputs), metrics=inputs.metrics,
                                        params={}, curves=curves, results=run))
    assert "`2d_only`, seed 1, per epoch:" in report
    assert "| 2 | 3.000 | 1.00e-03 | 12.0 % | 4.0 % | -- | -- |" in report    # seed 1's learning curve
    assert "| 1 | 3.000 | 1.00e-03 | 1.0 % | 2.0 % | -- | -- |" in report     # seed 0's
    assert "| sigmoid_sl1 | 1 | 1 | 3.000 | 5.0 % | 25.0 % | 80.0 m |" in report
    assert "| sigmoid_sl1 | 0 | -- | -- | -- | -- | -- |" in report
    assert "| cls_ce | 1 | -- | -- | -- | -- | -- |" in report


def test_a_curve_file_that_is_not_dvclives_is_refused_naming_it(tmp_path):
    from pipeline.reporting.training_curves import read_curve

    bad = tmp_path / "map.tsv"
    bad.write_text("epoch,map\n1,0.1\n")
    with pytest.raises(AOTFormatError, match="map.tsv"):
        read_curve(bad)


def test_seed_variance_is_this_runs_own_seeds():
    """The section renders every variant's seeds of this run (the committed bench record carries no fingerprint of
    its inputs, so it is no longer quoted as this run's)."""
    inputs = _paper_inputs()
    per_seed = {"map": [0.10, 0.14, 0.12], "fitness": [0.30, 0.20, 0.25], "male": [50.0, 150.0, 90.0],
                "male_constant": [100.0, 120.0, 100.0]}
    metrics = {"sigmoid_sl1": {s: {k: v[i] for k, v in per_seed.items()} for i, s in enumerate((0, 1, 2))}}
    run = SeededResults((0, 1, 2), metrics, {})
    report = render_report(ReportInputs(tables=build_tables(inputs), metrics=inputs.metrics,
                                        params={}, results=run))
    section = report.split("## Seed variance")[1].split("\n## ")[0]
    assert "training seed (0, 1, 2; params.yaml `seeds`)" in section and "bench" not in section
    assert ("| sigmoid_sl1 | 12.0 +- 2.0 % (10.0, 14.0, 12.0) | 25.0 +- 5.0 % (30.0, 20.0, 25.0) "
            "| 96.7 +- 50.3 m (50.0, 150.0, 90.0) | 2 of 3 |") in section
    bare = render_report(ReportInputs(tables=build_tables(inputs), metrics=inputs.metrics,
                                      params={}))
    assert "(no per-seed results)" in bare and "(no per-seed results: nothing to accept)" in bare
