"""The paper's claims: crafted per-seed metrics that satisfy / violate / cannot decide each kind get the right verdict
over seeds x flights (and one disagreeing seed changes it); claims.yaml names only registered variants; the tables
stage main reads every variant x seed, writes tables, figures and REPORT.md with the claims (every kind but the
measured runtime one: stage runtime_table's) and the acceptance section, and refuses a missing file or a layout
naming an unknown variant."""

from __future__ import annotations

import re
import statistics
from pathlib import Path

import numpy as np
import pytest

from pipeline.reporting.claims import (COMPUTED_KINDS, FAILS, HOLDS, MEASURED_KINDS, UNDECIDED, RunResults,
                                       check_claims, load_claims)
from pipeline.core.errors import AOTFormatError
from pipeline.metrics.evaluate_config import evaluate_config
from pipeline.core.params import ParamsError, project_section
from pipeline.reporting.tables_config import TablesConfig, tables_config
from pipeline.reporting.paper_tables import TableInputs, build_tables
from pipeline.reporting.render import to_markdown
from pipeline.reporting.over_seeds import SeededResults
from tests.seeded_run import R, boot_json, project_run, seeded, write_seeded


def _run(points: dict, spread: float, metric: str = "fitness", shared: float = 0.05, frozen=frozenset(),
         seeds=(0, 1, 2)) -> RunResults:
    """Three seeds (a number: the same in each), each seed's resamples its point + a shared flight effect + noise."""
    return RunResults(seeded(points, metric, spread=spread, shared=shared, seeds=seeds), {}, frozen)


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
    assert "(3 seeds x 4 flights; per seed -2.0, -2.0, -2.0)" in v.numbers


def test_one_disagreeing_seed_turns_a_verdict():
    """Seeds 0 and 1 say x beats y by 10 pp, seed 2 says the opposite: over seeds x flights it no longer holds,
    and the numbers beside the verdict show the seed that disagrees."""
    claim = _claim("beats", metric="fitness", better="higher", a=["x"], b=["y"])
    agree = check_claims([claim], _run({"x": [0.60, 0.61, 0.59], "y": 0.50}, 0.005))[0]
    assert agree.verdict == HOLDS and "per seed +10.0, +11.0, +9.0" in agree.numbers
    split = check_claims([claim], _run({"x": [0.60, 0.61, 0.40], "y": 0.50}, 0.005))[0]
    assert split.verdict == UNDECIDED and "per seed +10.0, +11.0, -10.0" in split.numbers
    # one seed alone decides on the flights only: seed 2 by itself would say the claim fails
    alone = check_claims([claim], _run({"x": [0.40], "y": [0.50]}, 0.005, seeds=(2,)))[0]
    assert alone.verdict == FAILS and "(1 seed x 4 flights; per seed -10.0)" in alone.numbers


@pytest.mark.parametrize("points,verdict", [
    ({"a1": 0.6, "a2": 0.6, "b": 0.5}, HOLDS),
    ({"a1": 0.6, "a2": 0.4, "b": 0.5}, FAILS),
    ({"a1": 0.6, "a2": 0.5, "b": 0.5}, UNDECIDED),
])
def test_beats(points, verdict):
    claim = _claim("beats", metric="fitness", better="higher", a=["a1", "a2"], b=["b"])
    assert check_claims([claim], _run(points, 0.005))[0].verdict == verdict


def test_beats_reads_interpolations_and_missing_data_is_undecided():
    seeds = (0, 1)
    boots = {"v": {s: boot_json("v", s, {"male": np.full(R, 40.0 + s)},
                                interpolation={"sinfit": {"male": [30.0 + s] * R}}) for s in seeds}}
    metrics = {"v": {s: {"male": 40.0 + s, "interpolation": {"sinfit": {"male": 30.0 + s}}} for s in seeds}}
    run = RunResults(SeededResults(seeds, metrics, boots))
    claim = _claim("beats", metric="male", better="lower", a=["v@sinfit"], b=["v"])
    assert check_claims([claim], run)[0].verdict == HOLDS
    missing = _claim("beats", metric="male", better="lower", a=["v@maxfit"], b=["v"])
    assert check_claims([missing], run)[0].verdict == UNDECIDED
    # a seed without the interpolation: undecided, not decided on the other seed alone
    del metrics["v"][1]["interpolation"]
    assert check_claims([claim], run)[0].verdict == UNDECIDED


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
    # REPORT.md checks the computed kinds, RUNTIME.md the measured one: together every claim, once
    measured, computed = load_claims(kinds=MEASURED_KINDS), load_claims(kinds=COMPUTED_KINDS)
    assert [c["id"] for c in measured] == ["depth_head_costs_4ms"] and len(computed) == 7
    assert sorted(c["id"] for c in measured + computed) == sorted(c["id"] for c in claims)
    with pytest.raises(AOTFormatError, match=r"unknown variant\(s\) \['2d_only'\]"):   # checked before filtering
        load_claims(variants=variants - {"2d_only"}, kinds=COMPUTED_KINDS)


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
    return build_tables(TableInputs(**kw))


def test_bold_only_where_distinguishable_over_seeds_and_unknown_layout_variants_fail():
    variants = project_section("variants")
    points = {"cls_sa_sl1": 0.536, "cls_sa_mse": 0.528, "direct_sl1": 0.40}
    metrics = {"cls_sa_sl1": {"fitness": 0.536, "fitness_lo": 0.50, "fitness_hi": 0.57},
               "cls_sa_mse": {"fitness": 0.528}, "direct_sl1": {"fitness": 0.40}}
    close = seeded(points, spread=0.05)            # 0.8 pp apart in noise of 5 pp: not distinguishable
    apart = seeded(points, spread=0.0005)
    md = to_markdown(_tables(metrics=metrics, variants=variants, results=close)[0])
    assert "**53.6 %**" not in md and "53.6 % [50.0, 57.0]" in md
    assert "**53.6 %** [50.0, 57.0]" in to_markdown(_tables(metrics=metrics, variants=variants, results=apart)[0])
    # the flights agree, but one seed of the runner-up beats it: over seeds x flights nothing is bold
    torn = seeded({**points, "cls_sa_mse": [0.528, 0.528, 0.60]}, spread=0.0005)
    assert "**" not in to_markdown(_tables(metrics=metrics, variants=variants, results=torn)[0]).split("Fitness")[1]
    renamed = {k: v for k, v in variants.items() if k != "cls_ce"} | {"cls_cross_entropy": variants["cls_ce"]}
    with pytest.raises(AOTFormatError, match=r"names variant\(s\) \['cls_ce'\]"):
        _tables(metrics=metrics, variants=renamed)
    extra = _tables(metrics=metrics, variants={**variants, "new_one": {"depth": None}})[0]
    assert [r.variant for r in extra.rows][-1] == "new_one"


def _project_params(tmp_path) -> tuple[Path, str]:
    """The project's params.yaml with LaTeX intervals on (and without the retired tables.seeds_record)."""
    text = re.sub(r"\n  seeds_record:.*", "", ROOT_PARAMS.read_text()).replace("latex_intervals: false",
                                                                               "latex_intervals: true")
    params = tmp_path / "params.yaml"
    params.write_text(text)
    return params, text


def _write_curves(root: Path, variants, seeds) -> None:
    from models.engine.dvclive_log import write_curves

    epoch = {"total": 3.0, "iou": 1.0, "obj": 1.0, "cls": 1.0, "l1": 0.0, "de": 0.0, "lr": 1e-3}
    for v in variants:
        for s in seeds:
            epochs = (1, 2) if v == "2d_only" else (1,)
            write_curves(root / v / f"seed{s}", [{**epoch, "epoch": e, "val": {
                "map": 0.01 * e + 0.001 * s, "map50": 0.02, "fitness": None if v == "2d_only" else 0.3,
                "male": None if v == "2d_only" else 50.0 + s}} for e in epochs])


def test_tables_stage_main_reads_every_variant_and_seed(tmp_path, capsys):
    from stages import tables as stage

    registry = project_section("variants")
    depth = project_section("depth_variants")
    seeds = project_section("seeds")
    results = tmp_path / "results"
    run = project_run(list(registry), depth, seeds)
    write_seeded(results, run)
    _write_curves(results / "curves", ["2d_only", "sigmoid_sl1"], seeds)
    params, text = _project_params(tmp_path)
    argv = ["--params", str(params)] + [f"--{option}={results / name}" for option, name in (   # as dvc.yaml's cmd
        ("metrics", "metrics"), ("bootstrap", "bootstrap"), ("curves", "curves"),
        ("figures", "figures"), ("datasheet", "datasheet.md"), ("tables-out", "tables"),
        ("per-range-out", "per_range"), ("curves-out", "learning_curves"), ("report-out", "REPORT.md"))]
    assert stage.main(argv) == 0
    assert f"16 variants x seeds {', '.join(map(str, seeds))}" in capsys.readouterr().out
    report = (results / "REPORT.md").read_text()
    assert report.index("## Acceptance") < report.index("## Table 1")
    assert "## The paper's claims, checked" in report and "| Ordinal regression beats" in report
    assert "Every depth variant beats the constant predictor in every seed (ratio < 1): **PASS**" in report
    assert "The best variant's ratio (no target): direct_sl1, mean ratio 0.20" in report
    assert "| 0 vs 1 | 1.00 | 15 of 15 |" in report
    assert "range of runs simulated with that spread: **PASS** (measured 1.00; simulated mean 0.99" in report
    if len(seeds) >= 4:
        assert "- The agreement grows with the seeds averaged: two seeds a side, tau 1.00 against 1.00" in report
    else:
        assert "two seeds a side need 4 seeds" in report
    agnostic = [100 * (0.30 + 0.01 * (j - 1)) for j in range(len(seeds))]     # project_run's detector, per seed
    assert ("mean over seeds at 25.0 % within its noise" in report
            and f"**PASS** ({statistics.mean(agnostic):.1f} %, upper bound" in report)
    assert f"<= 2 points: **PASS** ({statistics.stdev(agnostic):.1f} points)" in report
    assert "Bird in every seed" in report
    assert "| 2d_only | val/map | " + " | ".join(f"{2 + 0.1 * s:.1f} % (epoch 2)" for s in seeds) + " |" in report
    assert f"Curves found for {2 * len(seeds)} of {16 * len(seeds)} trainings" in report
    assert "![learning curves](learning_curves/learning_curves.png)" in report
    assert "`results/metrics/sigmoid_sl1/seed*.json`" in report
    assert "| sigmoid_sl1 | 20.0 % | " not in report and "9 frames evaluated" in report
    assert "4 ms" not in report and "[results/RUNTIME.md](RUNTIME.md)" in report   # measured: the runtime stage's
    assert sorted(p.name for p in (results / "tables").glob("02_*")) == []
    assert "![per_range](per_range/per_range.png)" in report
    assert (results / "tables" / "00_results_pm.tex").exists()
    lc = (results / "learning_curves" / "learning_curves.csv").read_text().splitlines()
    assert lc[0] == "variant,seed,epoch,metric,value" and "2d_only,1,2,val/map,0.021" in lc and len(lc) == 1 + 2 * len(seeds) + len(seeds)
    assert (results / "learning_curves" / "learning_curves.png").stat().st_size > 0
    csv_lines = (results / "per_range" / "per_range.csv").read_text().splitlines()
    assert csv_lines[0].startswith("variant,bin,bin_m,male_m") and len(csv_lines) == 17
    first = (results / "REPORT.md").read_bytes()
    assert stage.main(argv) == 0 and (results / "REPORT.md").read_bytes() == first
    params.write_text(text.replace("latex_intervals: true", "latex_interval: true"))
    assert stage.main(argv) == 2
    assert "tables: unknown key(s) ['latex_interval']" in capsys.readouterr().err
    params.write_text(text)
    # every variant x seed of params seeds is read: a missing one is named, and so is a stale one
    missing = results / "bootstrap" / "ordinal" / f"seed{seeds[-1]}.json"
    kept = missing.read_text()
    missing.unlink()
    assert stage.main(argv) == 2
    err = capsys.readouterr().err
    assert f"ordinal/seed{seeds[-1]}.json" in err and "run evaluate@ordinal" in err and "evaluate@ordinal-" not in err
    missing.write_text(kept.replace(f'"training_seed": {seeds[-1]}', '"training_seed": 99'))
    assert stage.main(argv) == 2
    assert "a stale file" in capsys.readouterr().err
    missing.write_text(kept)


ROOT_PARAMS = __import__("pipeline.core.params", fromlist=["PROJECT_PARAMS"]).PROJECT_PARAMS
