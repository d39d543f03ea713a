"""The paper's claims: crafted metrics that satisfy / violate / cannot decide each kind get the right verdict;
claims.yaml names only registered variants; the tables stage main writes tables, the per-range figure and
REPORT.md with the claims, and refuses a layout naming an unknown variant."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pipeline.reporting.claims import FAILS, HOLDS, UNDECIDED, RunResults, check_claims, load_claims
from pipeline.core.errors import AOTFormatError
from pipeline.metrics.config import evaluate_config
from pipeline.core.params import ParamsError, project_section
from pipeline.reporting.config import TablesConfig, tables_config
from pipeline.reporting.paper_tables import TableInputs, build_tables
from pipeline.reporting.render import to_markdown
from tests.metrics_helpers import project_runtime_rows, runtime_jsons

R = 200


def _boot(values: dict[str, np.ndarray]) -> dict:
    return {"seed": 0, "samples": R, "flights": ["a", "b"], "split": "test",
            "values": {k: [float(x) for x in v] for k, v in values.items()}}


def _run(points: dict[str, float], spread: float, metric: str = "fitness", shared: float = 0.05,
         frozen=frozenset()) -> RunResults:
    """Each variant's resamples: its point + a flight effect every variant shares + its own noise (``spread``)."""
    rng = np.random.default_rng(0)
    common = rng.normal(0, shared, R)
    metrics, boots = {}, {}
    for v, p in points.items():
        metrics[v] = {metric: p}
        boots[v] = _boot({metric: p + common + rng.normal(0, spread, R)})
    return RunResults(metrics, boots, {}, frozen)


def _claim(kind: str, **kw) -> dict:
    return {"id": "c", "text": "t", "kind": kind, "paper": {}, **kw}


@pytest.mark.parametrize("points,spread,verdict", [
    ({"x": 0.60, "y": 0.50, "z": 0.40}, 0.005, HOLDS),
    ({"x": 0.40, "y": 0.50, "z": 0.30}, 0.005, FAILS),
    ({"x": 0.51, "y": 0.50, "z": 0.30}, 0.05, UNDECIDED),
])
def test_best(points, spread, verdict):
    claim = _claim("best", metric="fitness", better="higher", candidates=["x"], rivals=["y", "z"])
    assert check_claims([claim], _run(points, spread))[0].verdict == verdict


def test_best_lower_is_better_and_paired_removes_the_shared_flight_effect():
    claim = _claim("best", metric="male", better="lower", candidates=["x"], rivals=["y"])
    # a large shared flight effect (what flights are drawn) with a small, consistent gap: paired, it holds
    run = _run({"x": 30.0, "y": 32.0}, 0.2, metric="male", shared=20.0)
    v = check_claims([claim], run)[0]
    assert v.verdict == HOLDS and "best candidate x 30.0 m, best rival y 32.0 m" in v.numbers


@pytest.mark.parametrize("points,verdict", [
    ({"a1": 0.6, "a2": 0.6, "b": 0.5}, HOLDS),
    ({"a1": 0.6, "a2": 0.4, "b": 0.5}, FAILS),
    ({"a1": 0.6, "a2": 0.5, "b": 0.5}, UNDECIDED),
])
def test_beats(points, verdict):
    claim = _claim("beats", metric="fitness", better="higher", a=["a1", "a2"], b=["b"])
    assert check_claims([claim], _run(points, 0.005))[0].verdict == verdict


def test_beats_reads_interpolations_and_missing_data_is_undecided():
    boots = {"v": {**_boot({"male": np.full(R, 40.0)}), "interpolation": {"sinfit": {"male": [30.0] * R}}}}
    metrics = {"v": {"male": 40.0, "interpolation": {"sinfit": {"male": 30.0}}}}
    claim = _claim("beats", metric="male", better="lower", a=["v@sinfit"], b=["v"])
    assert check_claims([claim], RunResults(metrics, boots))[0].verdict == HOLDS
    missing = _claim("beats", metric="male", better="lower", a=["v@maxfit"], b=["v"])
    assert check_claims([missing], RunResults(metrics, boots))[0].verdict == UNDECIDED


@pytest.mark.parametrize("points,frozen,verdict", [
    ({"d": 0.280, "base": 0.277}, frozenset(), HOLDS),
    ({"d": 0.200, "base": 0.277}, frozenset(), FAILS),
    ({"d": 0.280, "base": 0.277}, frozenset({"d"}), UNDECIDED),
])
def test_unchanged_and_a_frozen_detector_is_undecidable(points, frozen, verdict):
    claim = _claim("unchanged", metric="map", tolerance=0.01, a=["d"], b="base")
    v = check_claims([claim], _run(points, 0.001, metric="map", shared=0.002, frozen=frozen))[0]
    assert v.verdict == verdict
    if frozen:
        assert "detector frozen" in v.numbers


def test_runtime_is_decided_only_under_the_papers_conditions():
    claim = _claim("runtime", a=["s"], b="base", paper_ms=4.0, tolerance_ms=1.5,
                   paper_conditions={"device": "RTX 3090", "precision": "fp16", "input_size": 2464})
    gpu = {"device": "NVIDIA GeForce RTX 3090", "precision": "fp16", "input_size": 2464, "machine": "m"}
    ok = RunResults(runtime={"base": {"inference_ms": 21.5, **gpu}, "s": {"inference_ms": 25.4, **gpu}})
    far = RunResults(runtime={"base": {"inference_ms": 21.5, **gpu}, "s": {"inference_ms": 35.0, **gpu}})
    cpu = {**gpu, "device": "cpu", "precision": "fp32"}
    other = RunResults(runtime={"base": {"inference_ms": 100.0, **cpu}, "s": {"inference_ms": 104.0, **cpu}})
    verdicts = [check_claims([claim], run)[0] for run in (ok, far, other, RunResults())]
    assert [v.verdict for v in verdicts] == [HOLDS, FAILS, UNDECIDED, UNDECIDED]
    assert "milliseconds do not transfer" in verdicts[2].numbers


def test_claims_file_names_registered_variants_and_is_checked():
    variants = set(project_section("variants"))
    claims = load_claims(variants=variants)
    assert {c["kind"] for c in claims} == {"best", "beats", "unchanged", "runtime"} and len(claims) == 8
    with pytest.raises(AOTFormatError, match=r"unknown variant\(s\) \['sigmoid_sl1'\]"):
        load_claims(variants=variants - {"sigmoid_sl1"})


def test_code_defaults_equal_params_yaml():
    assert evaluate_config(project_section("evaluate")) == evaluate_config({})
    assert tables_config(project_section("tables")) == TablesConfig()
    with pytest.raises(ParamsError, match=r"tables: unknown key\(s\) \['latex_interval'\]"):
        tables_config({"latex_interval": True})
    with pytest.raises(ParamsError, match=r"evaluate.iou_thresholds: need 0 < start <= stop"):
        evaluate_config({"iou_thresholds": {"start": 0.9, "stop": 0.5, "num": 3}})
    with pytest.raises(ParamsError, match=r"evaluate.t_c_step"):
        evaluate_config({"t_c_step": 0.3})
    with pytest.raises(ParamsError, match=r"evaluate.interpolate_variants: unknown name\(s\) \['nope'\]"):
        evaluate_config({"interpolate_variants": ["nope"]}, variants={"cls_ce"})
    with pytest.raises(ParamsError, match=r"evaluate.bootstrap.samples: expected int, got 1.5"):
        evaluate_config({"bootstrap": {"samples": 1.5}})
    with pytest.raises(ParamsError, match=r"evaluate.matching"):
        evaluate_config({"matching": "giou"})


def _tables(**kw):
    rows = project_runtime_rows()
    return build_tables(TableInputs(runtime=runtime_jsons(rows), runtime_rows=rows, **kw))


def test_bold_only_where_distinguishable_and_unknown_layout_variants_fail():
    variants = project_section("variants")
    metrics = {"cls_sa_sl1": {"fitness": 0.536, "fitness_lo": 0.50, "fitness_hi": 0.57},
               "cls_sa_mse": {"fitness": 0.528}, "direct_sl1": {"fitness": 0.40}}
    close = {v: _boot({"fitness": np.full(R, m["fitness"]) + np.linspace(-0.05, 0.05, R)[::(1 if i else -1)]})
             for i, (v, m) in enumerate(metrics.items())}
    apart = {v: _boot({"fitness": np.full(R, m["fitness"])}) for v, m in metrics.items()}
    table = _tables(metrics=metrics, variants=variants, bootstrap=close)[0]
    md = to_markdown(table)
    assert "**53.6 %**" not in md and "53.6 % [50.0, 57.0]" in md
    table = _tables(metrics=metrics, variants=variants, bootstrap=apart)[0]
    assert "**53.6 %** [50.0, 57.0]" in to_markdown(table)
    renamed = {k: v for k, v in variants.items() if k != "cls_ce"} | {"cls_cross_entropy": variants["cls_ce"]}
    with pytest.raises(AOTFormatError, match=r"names variant\(s\) \['cls_ce'\]"):
        _tables(metrics=metrics, variants=renamed)
    extra = _tables(metrics=metrics, variants={**variants, "new_one": {"depth": None}})[0]
    assert [r.variant for r in extra.rows][-1] == "new_one"


def test_tables_stage_main(tmp_path, capsys):
    from stages import tables as stage

    results = tmp_path / "results"
    for sub in ("metrics", "bootstrap", "runtime"):
        (results / sub).mkdir(parents=True)
    per_bin = {"male": 20.0, "male_lo": 15.0, "male_hi": 25.0, "pairs": 4, "recall": 0.5, "recall_lo": 0.25,
               "recall_hi": 0.75, "truths": 8}
    for v, fit in (("cls_sa_sl1", 0.5), ("cls_ce", 0.4), ("2d_only", None)):
        m = {"variant": v, "split": "test", "fitness": fit, "map": 0.3, "male": None if fit is None else 30.0,
             "frames_evaluated": 9, "frames_quarantined": 1, "matching": "iou",
             "by_matching": {"iou": {"fitness": fit}, "centre": {"fitness": fit, "ap_centre": 0.4}},
             "per_bin": {"[100,200)": per_bin}}
        (results / "metrics" / f"{v}.json").write_text(json.dumps(m))
        vals = {"map": [0.3] * R} | ({} if fit is None else {"fitness": [fit] * R, "male": [30.0] * R})
        (results / "bootstrap" / f"{v}.json").write_text(json.dumps(_boot(vals)))
    for name, r in runtime_jsons(project_runtime_rows(), device="cpu", machine="x86_64 test-cpu", threads=2).items():
        (results / "runtime" / f"{name}.json").write_text(json.dumps(r))
    params = tmp_path / "params.yaml"
    text = (ROOT_PARAMS.read_text().replace("latex_intervals: false", "latex_intervals: true"))
    params.write_text(text)
    argv = ["--params", str(params)] + [f"--{option}={results / name}" for option, name in (   # as dvc.yaml's cmd
        ("metrics", "metrics"), ("bootstrap", "bootstrap"), ("runtime", "runtime"), ("curves", "curves"),
        ("figures", "figures"), ("datasheet", "datasheet.md"), ("tables-out", "tables"),
        ("per-range-out", "per_range"), ("report-out", "REPORT.md"))]
    assert stage.main(argv) == 0
    assert "of the paper's claims hold" in capsys.readouterr().out
    report = (results / "REPORT.md").read_text()
    assert "## The paper's claims, checked" in report and "| Ordinal regression beats" in report
    assert "| cls_ce | **-10.0 pp [-10.0, -10.0]** |" in report     # cls_ce - best, distinguishable
    assert "| cls_sa_sl1 | 50.0 % |" in report and "centre: AP" in report
    assert "x86_64 test-cpu" in report and "9 frames evaluated" in report
    assert "![per_range](per_range/per_range.png)" in report
    assert (results / "tables" / "00_results_pm.tex").exists()
    csv_lines = (results / "per_range" / "per_range.csv").read_text().splitlines()
    assert csv_lines[0].startswith("variant,bin,bin_m,male_m") and len(csv_lines) == 4
    first = (results / "REPORT.md").read_bytes()
    assert stage.main(argv) == 0 and (results / "REPORT.md").read_bytes() == first
    params.write_text(text.replace("latex_intervals: true", "latex_interval: true"))
    assert stage.main(argv) == 2
    assert "tables: unknown key(s) ['latex_interval']" in capsys.readouterr().err
    # table 02's rows are runtime.models: a JSON of an undeclared row, or a declared row without one, fails
    params.write_text(text)
    (results / "runtime" / "old_row.json").write_text(json.dumps({"inference_ms": 1.0}))
    assert stage.main(argv) == 2
    err = capsys.readouterr().err
    assert "runtime/old_row.json" in err and "not a row of table 02" in err
    (results / "runtime" / "old_row.json").unlink()
    (results / "runtime" / "ordinal.json").unlink()
    assert stage.main(argv) == 2
    err = capsys.readouterr().err
    assert "runtime/ordinal.json" in err and "no runtime measurement for table 02's row 'ordinal'" in err


ROOT_PARAMS = __import__("pipeline.core.params", fromlist=["PROJECT_PARAMS"]).PROJECT_PARAMS
