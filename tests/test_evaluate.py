"""End to end on files: curated labels + a predictions Parquet -> `aotdepth evaluate`, the evaluate stage's
outputs of one variant x training seed (metrics JSON, plots, bootstrap under <variant>/seed<S>), interpolation, and
clear errors."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from pipeline.cli import main as cli_main
from pipeline.depthbins import NUM_CLASSES
from pipeline.metrics.groundtruth import load_groundtruth
from pipeline.core.errors import AOTFormatError
from pipeline.metrics.evaluate_config import BootstrapConfig, EvaluateConfig
from pipeline.core.variants import is_2d_only
from pipeline.metrics.stage import evaluate_variant, write_outputs
from pipeline.metrics.plots import PLOT_FILES
from pipeline.predictions import read_predictions, to_table, write_predictions
from pipeline.shards.manifest import build_manifest, write_manifest
from tests.stage_cmds import dvc_argv

FLIGHT_A, FLIGHT_B = "a" * 32, "b" * 32


def _curated(tmp_path):
    cur = tmp_path / "curated"
    cur.mkdir()
    frames = [("part1", FLIGHT_A, f) for f in (0, 5, 10)] + [("part1", FLIGHT_B, 0)]
    pq.write_table(pa.table({
        "part": [f[0] for f in frames], "flight_id": [f[1] for f in frames],
        "frame": pa.array([f[2] for f in frames], pa.int64()), "time_ns": pa.array([0] * 4, pa.int64()),
        "img_name": ["x.png"] * 4, "width": pa.array([640] * 4, pa.int32()), "height": pa.array([512] * 4, pa.int32()),
        "n_objects": pa.array([1, 1, 0, 1], pa.int32()),
    }), cur / "frames.parquet")
    objs = [("part1", FLIGHT_A, 0, "Airplane1", "Airplane", 10.0, 10.0, 20.0, 20.0, 150.0),
            ("part1", FLIGHT_A, 5, "Bird1", "Bird", 100.0, 100.0, 10.0, 10.0, None),
            ("part1", FLIGHT_B, 0, "Helicopter1", "Helicopter", 50.0, 50.0, 30.0, 30.0, 420.0)]
    cols = ["part", "flight_id", "frame", "object_id", "class", "x", "y", "w", "h", "range_m"]
    table = {c: [o[i] for o in objs] for i, c in enumerate(cols)}
    table["frame"] = pa.array(table["frame"], pa.int64())
    table["range_m"] = pa.array(table["range_m"], pa.float64())
    pq.write_table(pa.table(table), cur / "objects.parquet")
    (cur / "splits.csv").write_text(f"part,flight_id,split\npart1,{FLIGHT_A},test\npart1,{FLIGHT_B},train\n")
    return cur


def _probs(peak: int, right: float) -> list[float]:
    p = np.full(NUM_CLASSES, 0.01)
    p[peak] = 0.8
    p[peak + 1] = right
    return list(p / p.sum())


def _predictions(path, depth=True):
    key0, key5 = f"part1_{FLIGHT_A}_000000", f"part1_{FLIGHT_A}_000005"
    rows = [
        {"key": key0, "class": "Airplane", "x": 10.0, "y": 10.0, "w": 20.0, "h": 20.0, "score": 0.9,
         "depth_m": 150.0 if depth else None, "depth_probs": _probs(1, 0.05) if depth else None},
        {"key": key5, "class": "Bird", "x": 100.0, "y": 100.0, "w": 10.0, "h": 10.0, "score": 0.7,
         "depth_m": 350.0 if depth else None, "depth_probs": _probs(3, 0.3) if depth else None},
        {"key": f"part1_{FLIGHT_A}_000010", "class": "Drone", "x": 1.0, "y": 1.0, "w": 5.0, "h": 5.0, "score": 0.2,
         "depth_m": 50.0 if depth else None, "depth_probs": _probs(0, 0.01) if depth else None},
    ]
    write_predictions(path, to_table(rows))
    return path


def test_groundtruth_takes_the_split_with_empty_frames(tmp_path):
    gt = load_groundtruth(_curated(tmp_path), "test")
    assert gt.keys == tuple(f"part1_{FLIGHT_A}_{f:06d}" for f in (0, 5, 10))
    assert gt.labels.tolist() == [1, 2] and gt.obj_frame.tolist() == [0, 1]
    assert gt.range_m[0] == 150.0 and np.isnan(gt.range_m[1])


PARAMS = ("variants:\n  2d_only: {depth: null}\n  cls_sa_sl1: {depth: {head: classification}}\n"
          "evaluate: {interpolations: [equiangular, sinfit], interpolate_variants: [cls_sa_sl1], "
          "bootstrap: {samples: 20, seed: 0}%s}\n")


def _params(tmp_path, extra: str = "", name: str = "params.yaml"):
    path = tmp_path / name
    path.write_text(PARAMS % extra)
    return path


def _cli(pred, cur, params, *more):
    """The CLI on a predictions file and curated tables without shards (the explicit --all-frames path)."""
    return cli_main(["evaluate", "--variant", "cls_sa_sl1", "--predictions", str(pred), "--curated", str(cur),
                     "--params", str(params), "--all-frames", *more])


def test_cli_json_and_human_readable(tmp_path, capsys):
    cur = _curated(tmp_path)
    pred = _predictions(tmp_path / "p.parquet")
    params = _params(tmp_path)
    assert _cli(pred, cur, params, "--split", "test", "--json") == 0
    res = json.loads(capsys.readouterr().out)
    assert res["variant"] == "cls_sa_sl1" and res["matching"] == "iou"
    assert res["fitness"] == 1.0 and (res["t_c"], res["t_iou"]) == (0.21, 0.5)
    assert res["male"] == 0.0 and res["map"] == pytest.approx(1.0, abs=1e-9)
    assert res["counts"] == {"frames": 3, "objects": 2, "objects_with_range": 1, "detections": 3}
    assert res["bootstrap"]["samples"] == 20 and res["bootstrap"]["intervals"]["fitness"]["lo"] == 1.0
    assert _cli(pred, cur, params) == 0
    text = capsys.readouterr().out
    assert "Fitness       100.0 % at t_c 0.21, t_IoU 0.50" in text and "MALE          0.0 m" in text
    assert "3 frames (every curated frame: --all-frames)" in text
    assert "intervals     95 % over 20 resamples of 1 flights (seed 0)" in text
    assert _cli(pred, cur, tmp_path / "none.yaml", "--matching", "centre") == 2
    assert "none.yaml" in capsys.readouterr().err
    centre = _params(tmp_path, ", centre: {radius_px: 4.0, radius_factor: 0.0}", "centre.yaml")
    assert _cli(pred, cur, centre, "--matching", "centre") == 0
    assert "Fitness       100.0 % at t_c 0.21, centre matching" in capsys.readouterr().out


def test_cli_interpolation_moves_depth(tmp_path, capsys):
    cur = _curated(tmp_path)
    pred = _predictions(tmp_path / "p.parquet")
    assert _cli(pred, cur, _params(tmp_path), "--interpolation", "sinfit", "--json") == 0
    res = json.loads(capsys.readouterr().out)
    # The Airplane's probabilities lean to the next bin: the refined depth moves above the 150 m centre.
    assert res["interpolation"] == "sinfit" and res["male"] > 0.0


def test_cli_errors_are_one_line_exit_2(tmp_path, capsys):
    cur = _curated(tmp_path)
    params = _params(tmp_path)
    bad = tmp_path / "bad.parquet"
    write_predictions(bad, to_table([{"key": f"part1_{FLIGHT_B}_000000", "class": "Bird", "x": 1.0, "y": 1.0,
                                      "w": 2.0, "h": 2.0, "score": 0.5, "depth_m": None, "depth_probs": None}]))
    assert _cli(bad, cur, params) == 2
    err = capsys.readouterr().err
    assert "is not a frame of split 'test'" in err and "bad.parquet" in err and err.count("\n") == 1
    assert _cli(bad, cur, params, "--split", "nope") == 2
    assert "no flight in split 'nope'" in capsys.readouterr().err
    two_d = _predictions(tmp_path / "2d.parquet", depth=False)
    assert _cli(two_d, cur, params, "--interpolation", "sinfit") == 2
    assert "needs depth_probs" in capsys.readouterr().err
    # without --all-frames the predicted frames come from the shard manifest, which must exist
    assert cli_main(["evaluate", "--variant", "cls_sa_sl1", "--predictions", str(two_d), "--curated", str(cur),
                     "--params", str(params), "--shards", str(tmp_path / "noshards")]) == 2
    err = capsys.readouterr().err
    assert "no shard manifest" in err and "noshards/test/manifest.json" in err


def _manifest(tmp_path, samples: int, quarantined=()) -> None:
    """The test split's shard manifest: ``samples`` predicted frames, ``quarantined`` keys left out."""
    shard = {"tar": {"name": "t.tar", "bytes": 1, "sha256": "0"}, "parquet": {"name": "t.parquet", "bytes": 1,
             "sha256": "0"}, "samples": samples, "objects": 0, "first_key": "", "last_key": ""}
    q = [{"key": k, "part": "part1", "flight_id": FLIGHT_A, "frame": 0, "img_name": "x.png", "reason": "missing",
          "detail": ""} for k in quarantined]
    (tmp_path / "shards" / "test").mkdir(parents=True, exist_ok=True)
    write_manifest(tmp_path / "shards" / "test", build_manifest("test", [shard], q, {}))


CFG = EvaluateConfig(interpolations=("equiangular", "sinfit"), interpolate_variants=("cls_sa_sl1",),
                     bootstrap=BootstrapConfig(samples=50, seed=0))


def _evaluate(tmp_path, variant, cfg=CFG, has_depth=None, seed=None):
    has_depth = variant != "2d_only" if has_depth is None else has_depth
    return evaluate_variant(variant, cfg, curated=tmp_path / "curated", predictions_dir=tmp_path / "pred",
                            shards_dir=tmp_path / "shards", has_depth=has_depth, seed=seed)


def test_stage_outputs_are_deterministic_per_seed(tmp_path):
    _curated(tmp_path)
    _manifest(tmp_path, 3)
    _predictions(tmp_path / "pred" / "cls_sa_sl1" / "seed1" / "test.parquet")
    _predictions(tmp_path / "pred" / "2d_only" / "seed1" / "test.parquet", depth=False)
    outputs = {}
    for run in ("a", "b"):
        for variant in ("cls_sa_sl1", "2d_only"):
            res = _evaluate(tmp_path, variant, seed=1)
            metrics_path, paths = write_outputs(res, tmp_path / run / "metrics", tmp_path / run / "plots",
                                                tmp_path / run / "bootstrap")
            assert metrics_path == tmp_path / run / "metrics" / variant / "seed1.json"
            outputs[(run, variant)] = [metrics_path.read_bytes()] + [p.read_bytes() for p in paths]
    assert outputs[("a", "cls_sa_sl1")] == outputs[("b", "cls_sa_sl1")]
    assert outputs[("a", "2d_only")] == outputs[("b", "2d_only")]
    m = json.loads((tmp_path / "a" / "metrics" / "cls_sa_sl1" / "seed1.json").read_text())
    assert m["training_seed"] == 1 and m["variant"] == "cls_sa_sl1"
    assert set(m["interpolation"]) == {"equiangular", "sinfit"} and m["fitness"] == 1.0
    nested = ("interpolation", "by_matching", "per_bin", "map_by_class", "class_confusion")
    assert all(not isinstance(v, (list, dict)) for k, v in m.items() if k not in nested)
    # one test flight: every resample is the whole split, the interval is the point
    assert (m["fitness_lo"], m["fitness_hi"], m["bootstrap_flights"]) == (1.0, 1.0, 1)
    assert m["frames_evaluated"] == 3 and m["frames_quarantined"] == 0
    assert set(m["by_matching"]) == {"iou", "centre"} and m["by_matching"]["centre"]["fitness"] == 1.0
    assert m["per_bin"]["[100,200)"] == {"male": 0.0, "male_lo": 0.0, "male_hi": 0.0, "pairs": 1, "recall": 1.0,
                                         "recall_lo": 1.0, "recall_hi": 1.0, "truths": 1}
    two_d = json.loads((tmp_path / "a" / "metrics" / "2d_only" / "seed1.json").read_text())
    assert two_d["fitness"] is None and two_d["male"] is None and two_d["map"] > 0.99
    assert two_d["map_lo"] == two_d["map_hi"] == pytest.approx(two_d["map"], abs=1e-6)
    assert two_d["map_class_agnostic"] >= two_d["map"]
    assert list(two_d["map_by_class"]) == list(two_d["class_confusion"]["by_true_class"])   # classes with truths
    plots = tmp_path / "a" / "plots" / "cls_sa_sl1" / "seed1"
    assert sorted(p.name for p in plots.iterdir()) == sorted([*PLOT_FILES, "evaluation.json"])
    grid = (plots / "f1_comb.csv").read_text().splitlines()
    assert grid[0] == "t_c,t_iou,f1_comb,mf1_od,mf1_de" and len(grid) == 1 + 101 * 10
    confusion = (plots / "depth_confusion.csv").read_text().splitlines()
    assert confusion == ["actual,predicted", '"[100,200)","[100,200)"']
    boot = json.loads((tmp_path / "a" / "bootstrap" / "cls_sa_sl1" / "seed1.json").read_text())
    assert boot["training_seed"] == 1 and boot["samples"] == 50 and boot["flights"] == [FLIGHT_A]
    assert len(boot["values"]["fitness"]) == 50
    assert set(boot["interpolation"]) == {"equiangular", "sinfit"}


def test_depth_models_are_set_against_the_median_training_range(tmp_path):
    _curated(tmp_path)   # train: one Helicopter at 420 m; test: the Airplane at 150 m has a range
    _manifest(tmp_path, 3)
    _predictions(tmp_path / "pred" / "cls_sa_sl1" / "test.parquet")
    _predictions(tmp_path / "pred" / "2d_only" / "test.parquet", depth=False)
    res = _evaluate(tmp_path, "cls_sa_sl1")
    assert res.metrics["constant_range_m"] == 420.0
    assert res.metrics["male_constant"] == 270.0 and res.metrics["male"] == 0.0
    assert set(res.bootstrap["values"]["male_constant"]) == {270.0}
    two_d = _evaluate(tmp_path, "2d_only")
    assert "male_constant" not in two_d.metrics


def test_a_2d_only_model_without_detections_has_no_fitness(tmp_path):
    _curated(tmp_path)
    _manifest(tmp_path, 3)
    write_predictions(tmp_path / "pred" / "2d_only" / "test.parquet", to_table([]))
    two_d = _evaluate(tmp_path, "2d_only")
    assert two_d.metrics["fitness"] is None and two_d.metrics["male"] is None
    # the same table from a depth model scores 0: the registry decides, as the CLI's --variant does
    depth = _evaluate(tmp_path, "2d_only", has_depth=True)
    assert depth.metrics["fitness"] == 0.0
    assert is_2d_only({"2d_only": {"depth": None}, "x": {"depth": {"head": "ordinal"}}}, "2d_only")
    assert not is_2d_only({"x": {"depth": {"head": "ordinal"}}}, "x")
    with pytest.raises(AOTFormatError, match="unknown variant 'y'"):
        is_2d_only({"x": {}}, "y")


def test_cli_reads_2d_only_from_the_registry(tmp_path, capsys):
    cur = _curated(tmp_path)
    empty = tmp_path / "empty.parquet"
    write_predictions(empty, to_table([]))
    params = tmp_path / "params.yaml"
    params.write_text("variants:\n  two: {depth: null}\n  deep: {depth: {head: ordinal}}\n"
                      "evaluate: {interpolate_variants: [], bootstrap: {samples: 5}}\n")
    base = ["evaluate", "--predictions", str(empty), "--curated", str(cur), "--params", str(params), "--json",
            "--all-frames"]
    assert cli_main(base + ["--variant", "nope"]) == 2
    assert "unknown variant 'nope'" in capsys.readouterr().err
    assert cli_main(base + ["--variant", "two"]) == 0
    assert json.loads(capsys.readouterr().out)["fitness"] is None
    assert cli_main(base + ["--variant", "deep"]) == 0
    assert json.loads(capsys.readouterr().out)["fitness"] == 0.0


def _project(tmp_path, monkeypatch, quarantined: str):
    """The project's layout in tmp_path (cwd): params.yaml, data/curated, data/shards, results/predictions."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "data").mkdir()
    _curated(tmp_path / "data")
    _manifest(tmp_path / "data", 2, [quarantined])
    pred = _predictions(tmp_path / "results" / "predictions" / "cls_sa_sl1" / "seed0" / "test.parquet")
    table = read_predictions(pred)
    write_predictions(pred, table.filter(pa.array([k != quarantined for k in table.column("key").to_pylist()])))


@pytest.mark.parametrize("matching", ["iou", "centre"])
def test_cli_json_is_the_stages_evaluation_json(tmp_path, monkeypatch, capsys, matching):
    """One code path: the same frames (quarantined left out), params defaults (split, matching) and JSON."""
    from stages import evaluate as stage

    quarantined = f"part1_{FLIGHT_A}_000005"     # holds the Bird, never predicted
    _project(tmp_path, monkeypatch, quarantined)
    _params(tmp_path, f", matching: {matching}")
    assert stage.main(dvc_argv("evaluate@cls_sa_sl1")) == 0   # params seeds: [0]
    written = (tmp_path / "results" / "plots" / "cls_sa_sl1" / "seed0" / "evaluation.json").read_text()
    capsys.readouterr()
    pred = ["--predictions", "results/predictions/cls_sa_sl1/seed0/test.parquet"]
    assert cli_main(["evaluate", "--variant", "cls_sa_sl1", "--json", *pred]) == 0
    printed = capsys.readouterr().out
    assert printed == written
    res = json.loads(printed)
    assert res["matching"] == matching and res["counts"]["frames"] == 2 and res["counts"]["objects"] == 1
    assert res["bootstrap"]["samples"] == 20 and res["fitness"] == 1.0
    # --all-frames is the explicit other path: the quarantined frame's Bird counts as a miss
    assert cli_main(["evaluate", "--variant", "cls_sa_sl1", "--json", "--all-frames", *pred]) == 0
    every = json.loads(capsys.readouterr().out)
    assert every["counts"]["frames"] == 3 and every["counts"]["objects"] == 2 and every["map"] < res["map"]
    assert cli_main(["evaluate", "--variant", "cls_sa_sl1", *pred]) == 0
    assert "2 frames (1 quarantined left out)" in capsys.readouterr().out


def test_quarantined_frames_are_not_evaluated(tmp_path):
    """A quarantined frame was never predicted: its object must not count as a miss."""
    _curated(tmp_path)
    quarantined = f"part1_{FLIGHT_A}_000005"     # holds the Bird
    _manifest(tmp_path, 2, [quarantined])
    _predictions(tmp_path / "pred" / "cls_sa_sl1" / "test.parquet")
    table = read_predictions(tmp_path / "pred" / "cls_sa_sl1" / "test.parquet")
    keep = [k != quarantined for k in table.column("key").to_pylist()]
    write_predictions(tmp_path / "pred" / "cls_sa_sl1" / "test.parquet", table.filter(pa.array(keep)))
    res = _evaluate(tmp_path, "cls_sa_sl1")
    assert res.metrics["frames_evaluated"] == 2 and res.metrics["frames_quarantined"] == 1
    assert res.metrics["objects"] == 1 and res.metrics["map"] == pytest.approx(1.0, abs=1e-9)
    # shards that disagree with the curated labels are refused, naming the manifest
    _manifest(tmp_path, 3, [quarantined])
    with pytest.raises(AOTFormatError, match=r"manifest.json.*2 curated frames less 1 quarantined"):
        _evaluate(tmp_path, "cls_sa_sl1")


def _stage_folders(inputs, outputs=None) -> list[str]:
    """The stage's folder options: inputs under ``inputs``, its three output folders under ``outputs`` (or there)."""
    outputs = inputs if outputs is None else outputs
    return ([f"--{name}={inputs / folder}" for name, folder in (
                ("curated", "curated"), ("shards", "shards"), ("predictions", "pred"))]
            + [f"--{name}-out={outputs / name}" for name in ("metrics", "plots", "bootstrap")])


def _written_files(root) -> dict[str, bytes]:
    return {str(f.relative_to(root)): f.read_bytes() for f in sorted(root.rglob("*")) if f.is_file()}


def test_stage_main_scores_every_seed_in_one_run_as_one_run_per_seed(tmp_path, capsys):
    """evaluate@<variant> scores every seed of params seeds; its files are byte for byte those of one run per seed
    (--seeds S), and one run's line per seed names it."""
    from stages import evaluate as stage

    _curated(tmp_path)
    _manifest(tmp_path, 3)
    preds = {0: _predictions(tmp_path / "pred" / "cls_sa_sl1" / "seed0" / "test.parquet")}
    preds[2] = tmp_path / "pred" / "cls_sa_sl1" / "seed2" / "test.parquet"
    table = read_predictions(preds[0])           # seed 2: another model (its Drone scored higher)
    write_predictions(preds[2], table.set_column(table.column_names.index("score"), "score",
                                                 pa.array([0.9, 0.7, 0.8])))
    params = _params(tmp_path)
    params.write_text("seeds: [0, 2]\n" + params.read_text())
    folders = _stage_folders(tmp_path)
    assert stage.main(["--variant", "cls_sa_sl1", "--params", str(params), *folders]) == 0
    out = capsys.readouterr().out
    assert out.index("evaluate@cls_sa_sl1-0: ") < out.index("evaluate@cls_sa_sl1-2: ")
    together = {k: v for k, v in _written_files(tmp_path).items() if k.startswith(("metrics", "plots", "bootstrap"))}
    assert {k for k in together if k.endswith(".json") and "/seed" in k} >= {
        "metrics/cls_sa_sl1/seed0.json", "metrics/cls_sa_sl1/seed2.json", "bootstrap/cls_sa_sl1/seed0.json",
        "bootstrap/cls_sa_sl1/seed2.json", "plots/cls_sa_sl1/seed0/evaluation.json",
        "plots/cls_sa_sl1/seed2/evaluation.json"}
    assert together["metrics/cls_sa_sl1/seed0.json"] != together["metrics/cls_sa_sl1/seed2.json"]
    for seed in (0, 2):
        alone = tmp_path / f"alone{seed}"
        assert stage.main(["--variant", "cls_sa_sl1", "--seeds", str(seed), "--params", str(params),
                           *_stage_folders(tmp_path, alone)]) == 0
        mine = {k: v for k, v in together.items() if f"seed{seed}" in k}
        assert _written_files(alone) == mine, f"seed {seed}: one run per seed wrote other bytes"
    assert "evaluate@cls_sa_sl1-2: " in capsys.readouterr().out


def test_stage_main_writes_metrics_and_refuses_bad_params(tmp_path, monkeypatch, capsys):
    from stages import evaluate as stage

    _curated(tmp_path)
    _manifest(tmp_path, 3)
    _predictions(tmp_path / "pred" / "ordinal" / "seed2" / "test.parquet")
    folders = _stage_folders(tmp_path)
    params = tmp_path / "params.yaml"
    params.write_text("seeds: [0, 2]\nvariants:\n  ordinal: {depth: {head: ordinal}}\n"
                      "evaluate: {interpolate_variants: [], bootstrap: {samples: 20, seed: 3}}\n")
    assert stage.main(["--variant", "ordinal", "--seeds", "2", "--params", str(params), *folders]) == 0
    m = json.loads((tmp_path / "metrics" / "ordinal" / "seed2.json").read_text())
    assert m["fitness"] == 1.0 and m["bootstrap_samples"] == 20 and m["training_seed"] == 2
    assert (tmp_path / "bootstrap" / "ordinal" / "seed2.json").is_file()
    assert (tmp_path / "plots" / "ordinal" / "seed2" / "evaluation.json").is_file()
    assert "evaluate@ordinal-2:" in (out := capsys.readouterr().out) and "95 % over 20 resamples of 1 flights" in out
    # a seed params.yaml does not list (the tables stage would never read it), or named twice
    assert stage.main(["--variant", "ordinal", "--seeds", "2", "1", "--params", str(params), *folders]) == 2
    err = capsys.readouterr().err
    assert err.startswith("evaluate@ordinal: error: ") and "--seeds 1 not in params seeds [0, 2]" in err
    assert stage.main(["--variant", "ordinal", "--seeds", "2", "2", "--params", str(params), *folders]) == 2
    assert "--seeds 2 2: a seed is named twice" in capsys.readouterr().err
    # every seed by default: seed 0's predictions are missing, so the run fails before it scores seed 2
    shutil.rmtree(tmp_path / "metrics")
    assert stage.main(["--variant", "ordinal", "--params", str(params), *folders]) == 2
    err = capsys.readouterr().err
    assert err.startswith("evaluate@ordinal: error: ") and "no predictions of variant 'ordinal', training seed 0" in err
    assert "ordinal/seed0/test.parquet" in err and not (tmp_path / "metrics").exists()
    params.write_text("variants:\n  ordinal: {depth: {head: ordinal}}\nevaluate: {bootstrap: {sample: 20}}\n")
    assert stage.main(["--variant", "ordinal", "--params", str(params), *folders]) == 2
    assert "evaluate.bootstrap: unknown key(s) ['sample']" in capsys.readouterr().err
    assert stage.main(["--variant", "nope", "--params", str(params), *folders]) == 2
    assert "unknown variant 'nope'" in capsys.readouterr().err


def test_f1_heat_map_is_labelled_by_the_matching(tmp_path):
    import matplotlib.pyplot as plt

    from pipeline.metrics.evaluate import run_evaluation
    from pipeline.metrics.plots import f1_figure

    gt = load_groundtruth(_curated(tmp_path), "test")
    table = read_predictions(_predictions(tmp_path / "p.parquet"))
    iou = run_evaluation(table, gt, has_depth=True, with_map=False)
    centre = run_evaluation(table, gt, has_depth=True, with_map=False, matching="centre", centre_radius=(8.0, 0.5))
    assert iou.centre_radius is None and "centre_radius" not in centre.summary   # evaluation.json unchanged
    ax = f1_figure(iou, "v").axes[0]
    assert ax.get_ylabel() == "IoU threshold t_IoU" and "t_IoU 0.50" in ax.get_legend().get_texts()[0].get_text()
    plt.close("all")
    ax = f1_figure(centre, "v").axes[0]
    assert ax.get_ylabel() == "centre match (radius max(8 px, 0.5 x truth's larger side))"
    assert list(ax.get_yticks()) == [] and ax.get_legend().get_texts()[0].get_text().endswith(", centre match")
    plt.close("all")
