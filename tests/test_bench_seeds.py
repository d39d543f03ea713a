"""The seed-variance bench's bookkeeping: each seed's folder and params, and the mean +- sd it records."""

from __future__ import annotations

import pytest
import yaml

from bench import bench_seeds


def test_a_seed_folder_links_the_data_and_changes_only_the_seed(tmp_path):
    folder = bench_seeds.prepare_seed(tmp_path, 5)
    assert (folder / "data").is_symlink() and (folder / "data").resolve() == (bench_seeds.REPO / "data").resolve()
    mine = yaml.safe_load((folder / "params.yaml").read_text())
    project = yaml.safe_load((bench_seeds.REPO / "params.yaml").read_text())
    assert mine["train"]["seed"] == 5
    mine["train"]["seed"] = project["train"]["seed"]
    assert mine == project


def test_summary_is_the_mean_and_sample_sd_of_the_known_values():
    s = bench_seeds.summarise([0.10, 0.14, None, 0.12])
    assert s["n"] == 3 and s["mean"] == pytest.approx(0.12) and s["sd"] == pytest.approx(0.02)
    assert bench_seeds.summarise([0.3]) == {"mean": 0.3, "sd": None, "n": 1}
    assert bench_seeds.summarise([None]) == {"mean": None, "sd": None, "n": 0}


def test_markdown_shows_each_seed_beside_the_mean():
    per_seed = {"map": [0.05, 0.07, 0.06], "map50": [0.1, 0.1, 0.1], "fitness": [None] * 3, "male": [None] * 3}
    record = {"seeds": [0, 1, 2], "variants": {"2d_only": {
        "per_seed": per_seed, "summary": {k: bench_seeds.summarise(v) for k, v in per_seed.items()}}}}
    table = bench_seeds.markdown(record)
    assert "| 2d_only | 6.0 +- 1.0 % (5.0, 7.0, 6.0) | -- | -- | -- |" in table
    assert table.splitlines()[0] == ("| variant | mAP (seeds 0, 1, 2) | Fitness (seeds 0, 1, 2) | MALE (seeds 0, 1, 2) "
                                     "| MALE < constant |")


def test_settings_to_study_are_checked_against_params_and_read_as_yaml():
    params = {"train": {"epochs": 4, "channels_last": False, "augment": {"hflip": 0.5}}}
    assert bench_seeds.parse_overrides(["train.epochs=8", "train.channels_last=true", "train.augment.hflip=0"],
                                       params) == {"train.augment.hflip": 0, "train.channels_last": True,
                                                   "train.epochs": 8}
    with pytest.raises(ValueError, match="train.epoch: params.yaml has no such key"):
        bench_seeds.parse_overrides(["train.epoch=8"], params)
    with pytest.raises(ValueError, match="expected section.key=value"):
        bench_seeds.parse_overrides(["train.epochs"], params)
    changed = bench_seeds.with_overrides(params, {"train.augment.hflip": 0})
    assert changed["train"]["augment"]["hflip"] == 0 and params["train"]["augment"]["hflip"] == 0.5
    assert bench_seeds.study_folder({"train.channels_last": True, "train.epochs": 8}) == \
        "train.channels_last=True,train.epochs=8"


def test_a_seed_folder_keeps_its_results_only_while_its_inputs_are_the_same(tmp_path, capsys):
    folder = bench_seeds.prepare_seed(tmp_path, 1)
    metrics = folder / "results" / "metrics" / "2d_only.json"
    metrics.parent.mkdir(parents=True)
    metrics.write_text("{}")
    assert bench_seeds.prepare_seed(tmp_path, 1) == folder and metrics.is_file()   # same inputs: reused
    bench_seeds.prepare_seed(tmp_path, 1, {"train.epochs": 8})                       # other params: cleared
    assert not metrics.exists() and "clearing" in capsys.readouterr().out
    assert yaml.safe_load((folder / "params.yaml").read_text())["train"]["epochs"] == 8


def test_a_study_of_other_settings_needs_its_own_record(capsys):
    with pytest.raises(SystemExit):
        bench_seeds.main(["--set", "train.epochs=8"])
    assert "--set changes the settings: name the study's record with --out" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        bench_seeds.main(["--set", "train.epoch=8", "--out", "x.json"])
    assert "train.epoch: params.yaml has no such key" in capsys.readouterr().err


def test_the_learning_curve_of_each_seed_is_read_from_dvclive_and_tabled(tmp_path):
    tsv = tmp_path / "results" / "curves" / "2d_only" / "plots" / "metrics" / "val" / "map.tsv"
    tsv.parent.mkdir(parents=True)
    tsv.write_text("step\tmap\n1\t0.01\n2\t0.055\n")
    assert bench_seeds.val_curve(tmp_path, "2d_only") == [0.01, 0.055]
    assert bench_seeds.val_curve(tmp_path, "cls_ce") is None
    per_seed = {"map": [0.05, 0.07], "map50": [0.1, 0.1], "fitness": [None] * 2, "male": [None] * 2}
    record = {"seeds": [0, 1], "overrides": {"train.epochs": 2},
              "variants": {"2d_only": {"per_seed": per_seed}},
              "val_map_per_epoch": {"0": [0.01, 0.055], "1": [0.02]}}
    md = bench_seeds.markdown(record).splitlines()
    assert md[0] == "Settings: the default's with train.epochs=2."
    assert "| seed | val mAP, epoch 1 | val mAP, epoch 2 | test mAP |" in md
    assert "| 0 | 1.0 % | 5.5 % | 5.0 % |" in md and "| 1 | 2.0 % | -- | 7.0 % |" in md
    assert bench_seeds.curve_table({**record, "val_map_per_epoch": {"0": None}}) == []


def test_a_seed_folder_depends_on_its_stages_deps_and_not_on_the_rest_of_the_project():
    inputs = {f.relative_to(bench_seeds.REPO).as_posix() for f in bench_seeds.stage_inputs()}
    assert {"stages/train.py", "models/engine/loop.py", "pipeline/shards/reader.py", "pipeline/metrics/male.py",
            "stages/evaluate.py"} <= inputs
    assert "pipeline/reporting/seeds.py" not in inputs and "pipeline/reporting/report.py" not in inputs   # the report's code only
