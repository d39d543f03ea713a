"""Any detector's COCO results JSON evaluated like our own predictions: the predictions table -> results JSON ->
evaluation gives the identical summary, with ids from the curated tables or from an exported COCO file."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pipeline.cli import main as cli_main
from pipeline.depthbins import NUM_CLASSES
from pipeline.core.errors import AOTFormatError
from pipeline.export.coco_results import predictions_to_results, read_results, results_to_predictions, write_results
from pipeline.export.exports import run_exports
from pipeline.export.split_tables import image_id_map, load_split_tables
from pipeline.metrics.evaluate_config import BootstrapConfig, EvaluateConfig
from pipeline.metrics.stage import load_inputs, main_evaluation, predictions_path
from pipeline.predictions import read_predictions, to_table, write_predictions
from tests.shard_tree import make_tree

PARAMS = ("variants:\n  cls_sa_sl1: {depth: {head: classification}}\n  2d_only: {depth: null}\n"
          "evaluate: {split: train, interpolations: [sinfit], interpolate_variants: [cls_sa_sl1], "
          "bootstrap: {samples: 30, seed: 1}}\n")


@pytest.fixture()
def tree(tmp_path):
    return make_tree(tmp_path / "src")


def _predictions(tree, split="train", seed=0):
    """Jittered truths, misclassified and false detections, depths and bin probabilities: a realistic table."""
    rng = np.random.default_rng(seed)
    tables = load_split_tables(tree["curated"], split)
    rows = []
    for f in tables.frames:
        for o in tables.objects.get(f["key"], []):
            for _ in range(rng.integers(1, 3)):
                j = rng.normal(0, 0.4, 4)
                probs = rng.dirichlet(np.ones(NUM_CLASSES))
                rows.append({"key": f["key"], "class": o["class"] if rng.random() < 0.8 else "Bird",
                             "x": o["x"] + j[0], "y": o["y"] + j[1], "w": o["w"] + abs(j[2]),
                             "h": o["h"] + abs(j[3]), "score": float(rng.uniform(0.05, 1)),
                             "depth_m": float(rng.uniform(20, 800)), "depth_probs": [float(p) for p in probs]})
        rows.append({"key": f["key"], "class": "Drone", "x": 20.0, "y": 10.0, "w": 5.0, "h": 4.0,
                     "score": float(rng.uniform(0, 0.5)), "depth_m": 300.0,
                     "depth_probs": [1.0 / NUM_CLASSES] * NUM_CLASSES})
    return to_table(rows)


def test_predictions_round_trip_through_results(tree, tmp_path):
    table = _predictions(tree)
    ids = {k: i for i, k in image_id_map(tree["curated"], "train").items()}
    results = predictions_to_results(table, ids)
    assert set(results[0]) == {"image_id", "category_id", "bbox", "score", "depth_m", "depth_probs"}
    write_results(tmp_path / "r.json", results)
    back = read_results(tmp_path / "r.json", curated=tree["curated"], split="train")
    assert back.equals(table)
    # a 2D detector: no depth field at all, and 'range_m' accepted as the depth field's other name
    flat = [{k: v for k, v in r.items() if k not in ("depth_m", "depth_probs")} for r in results]
    images = image_id_map(tree["curated"], "train")
    assert results_to_predictions(flat, images).column("depth_m").null_count == len(flat)
    renamed = [{**r, "range_m": 123.0} for r in flat]
    assert set(results_to_predictions(renamed, image_id_map(tree["curated"], "train"))
               .column("depth_m").to_pylist()) == {123.0}


def test_evaluation_of_results_json_equals_the_parquet(tree, tmp_path):
    """The full evaluation summary (grid, bins, confusion, bootstrap intervals, by-class) is identical."""
    table = _predictions(tree)
    write_predictions(tmp_path / "p.parquet", table)
    ids = {k: i for i, k in image_id_map(tree["curated"], "train").items()}
    write_results(tmp_path / "p.json", predictions_to_results(read_predictions(tmp_path / "p.parquet"), ids))
    cfg = EvaluateConfig(split="train", bootstrap=BootstrapConfig(samples=30, seed=1))

    def summary(path, **kw):
        inputs = load_inputs(path, cfg, curated=tree["curated"], shards_dir=None, has_depth=True, **kw)
        return main_evaluation(inputs, cfg, has_depth=True).summary

    parquet = summary(tmp_path / "p.parquet")
    assert parquet["map"] is not None and 0 < parquet["map"] < 1 and parquet["male"] is not None
    assert summary(tmp_path / "p.json") == parquet
    run_exports(tmp_path / "exp", formats=["coco"], splits=["train"], curated=tree["curated"], raw=tree["raw"])
    assert summary(tmp_path / "p.json", coco_gt=tmp_path / "exp" / "coco" / "train.json") == parquet


def test_cli_evaluate_prints_the_same_json_for_both(tree, tmp_path, capsys):
    table = _predictions(tree)
    write_predictions(tmp_path / "p.parquet", table)
    ids = {k: i for i, k in image_id_map(tree["curated"], "train").items()}
    write_results(tmp_path / "p.json", predictions_to_results(table, ids))
    (tmp_path / "params.yaml").write_text(PARAMS)

    def run(pred, *more):
        code = cli_main(["evaluate", "--variant", "cls_sa_sl1", "--predictions", str(pred), "--curated",
                         str(tree["curated"]), "--params", str(tmp_path / "params.yaml"), "--all-frames", "--json",
                         *more])
        assert code == 0
        return json.loads(capsys.readouterr().out)

    parquet = run(tmp_path / "p.parquet")
    assert run(tmp_path / "p.json") == parquet
    assert run(tmp_path / "p.json", "--interpolation", "sinfit") == run(tmp_path / "p.parquet", "--interpolation",
                                                                          "sinfit")
    # --coco-gt with a Parquet file is a mistake, said so
    assert cli_main(["evaluate", "--variant", "cls_sa_sl1", "--predictions", str(tmp_path / "p.parquet"),
                     "--coco-gt", str(tmp_path / "p.json"), "--curated", str(tree["curated"]), "--params",
                     str(tmp_path / "params.yaml"), "--all-frames"]) == 2
    assert "--coco-gt applies to COCO results JSON only" in capsys.readouterr().err


def test_stage_path_takes_a_results_json_when_no_parquet(tmp_path):
    (tmp_path / "v").mkdir()
    assert predictions_path(tmp_path, "v", "test") == tmp_path / "v" / "test.parquet"
    (tmp_path / "v" / "test.json").write_text("[]\n")
    assert predictions_path(tmp_path, "v", "test") == tmp_path / "v" / "test.json"
    (tmp_path / "v" / "test.parquet").write_bytes(b"")
    assert predictions_path(tmp_path, "v", "test") == tmp_path / "v" / "test.parquet"   # Parquet wins


GOOD = {"image_id": 1, "category_id": 2, "bbox": [1.0, 2.0, 3.0, 4.0], "score": 0.5}


@pytest.mark.parametrize("record, message", [
    ({**GOOD, "image_id": 99}, "record 1: unknown image_id 99"),
    ({**GOOD, "category_id": 0}, "record 1: unknown category_id 0"),
    ({**GOOD, "category_id": "Bird"}, "record 1: unknown category_id 'Bird'"),
    ({**GOOD, "bbox": [1, 2, 3]}, "record 1: bbox must be [x, y, w, h]"),
    ({**GOOD, "bbox": [1, 2, float("nan"), 3]}, "record 1: bbox must be"),
    ({**GOOD, "score": None}, "record 1: score must be a number in [0, 1]"),
    ({**GOOD, "score": 1.5}, "record 1: score must be a number in [0, 1]"),
    ({**GOOD, "bbox": [1, 2, 0, 3]}, "record 1: bbox width and height must be > 0"),
    ({k: v for k, v in GOOD.items() if k != "score"}, "record 1: missing field(s) score"),
    ({**GOOD, "depth_m": 10.0, "range_m": 10.0}, "record 1: both depth_m and range_m"),
    ({**GOOD, "depth_m": "far"}, "record 1: depth_m must be a finite number or null"),
    ("oops", "record 1: not an object"),
])
def test_bad_records_name_the_file_and_the_record(tree, tmp_path, record, message):
    path = tmp_path / "res.json"
    path.write_text(json.dumps([GOOD, record]))
    with pytest.raises(AOTFormatError) as err:
        read_results(path, curated=tree["curated"], split="test")
    assert str(err.value).startswith(f"{path}: {message}")


def test_bad_files_and_values_error(tree, tmp_path):
    path = tmp_path / "res.json"
    path.write_text('{"annotations": []}')
    with pytest.raises(AOTFormatError, match="must be a JSON list"):
        read_results(path, curated=tree["curated"], split="test")
    path.write_text("[{")
    with pytest.raises(AOTFormatError, match="res.json: not valid JSON"):
        read_results(path, curated=tree["curated"], split="test")
    # ids from a COCO file of another split are refused, not silently mapped
    run_exports(tmp_path / "exp", formats=["coco"], splits=["val"], curated=tree["curated"], raw=tree["raw"])
    path.write_text(json.dumps([GOOD]))
    with pytest.raises(AOTFormatError, match="ground truth of split 'val', but split 'test'"):
        read_results(path, curated=tree["curated"], split="test", coco_gt=tmp_path / "exp" / "coco" / "val.json")
    with pytest.raises(AOTFormatError, match="COCO ground truth"):
        read_results(path, curated=tree["curated"], split="test", coco_gt=tmp_path / "missing.json")


def test_writer_refuses_keys_outside_the_split(tree):
    table = _predictions(tree, "train")
    ids = {k: i for i, k in image_id_map(tree["curated"], "test").items()}
    with pytest.raises(AOTFormatError, match="is not a frame of the split"):
        predictions_to_results(table, ids)
