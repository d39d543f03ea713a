"""The DVC stage mains of training, prediction and runtime, run on a tiny shard tree (tests/shard_tree.py)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
import yaml

from pipeline.shards.writer import ShardOptions, shard_dataset
from tests.model_fixtures import one_torch_thread  # noqa: F401
from tests.shard_tree import make_tree
from tests.stage_cmds import dvc_argv

PREDICT_ARGV = ["predict", "--variant", "2d_only", "--shards", "data/shards", "--checkpoint",
                "results/checkpoints/2d_only/seed0/last.pt", "--out", "results/predictions/2d_only/seed0"]
TINY_TRAIN = {"input_size": 64, "crop": 32, "val_every": 1, "epochs": 2, "batch": 4, "warmup_epochs": 0.5, "no_aug_epochs": 1, "workers": 0,
              "device": "cpu"}


def _params(tmp: Path, **train) -> Path:
    params = yaml.safe_load(Path("params.yaml").read_text())
    params["train"] = {**params["train"], **TINY_TRAIN, **train}
    params["predict"] = {**params["predict"], "splits": ["val", "test"], "batch": 4, "conf_threshold": 0.0,
                         "max_detections": 3}
    # two rows of the one network trained here: table 02's shape (its SinFit row) on a tiny run
    params["runtime"] = {**params["runtime"], "runs": 2, "rounds": 2, "warmup": 1, "device": "cpu",
                         "models": {"row_2d": {"variant": "2d_only", "interpolation": "none"},
                                    "row_2d_sinfit": {"variant": "2d_only", "interpolation": "sinfit"}}}
    params["tables"] = {**params["tables"], "sinfit_runtime": "row_2d_sinfit"}
    keep = {"2d_only", "sigmoid_sl1", "cls_sa_sl1", "ordinal"}   # the runtime claim's subjects
    params["variants"] = {k: v for k, v in params["variants"].items() if k in keep}
    # fp32 wherever this runs: bf16 rounding moves a 2-epoch 64 px detector's top boxes into the letterbox padding,
    # where prediction drops them, and the row counts below are this tiny model's
    params["variants"]["2d_only"]["train"] = {"precision": "fp32"}
    params["depth_variants"] = ["sigmoid_sl1", "cls_sa_sl1", "ordinal"]
    path = tmp / "params.yaml"
    path.write_text(yaml.safe_dump(params, sort_keys=False))
    return path


@pytest.fixture(scope="module")
def shards(tmp_path_factory):
    root = tmp_path_factory.mktemp("tree")
    tree = make_tree(root)
    shard_dataset(tree["curated"], tree["raw"], root / "shards",
                  ShardOptions(samples_per_shard=4, bytes_per_shard=10**9, parquet_row_group_size=3))
    return root / "shards", Path(tree["curated"])


@pytest.fixture
def project(tmp_path, shards, monkeypatch):
    """A project folder: data/shards and data/curated copied in, params.yaml tiny; the stages run in it (their
    paths are relative)."""
    params = _params(tmp_path)
    shutil.copytree(shards[0], tmp_path / "data" / "shards")
    shutil.copytree(shards[1], tmp_path / "data" / "curated")
    monkeypatch.chdir(tmp_path)
    # the stages take every core; tiny tensors on shared cores run far faster on one thread
    import models.device
    import models.train

    monkeypatch.setattr(models.train, "set_threads", lambda world=None: 1)
    monkeypatch.setattr(models.device, "set_cpu_threads", lambda local_world_size=1: 1)
    return params


def test_train_predict_runtime_mains_write_their_outputs(project, capsys):
    from models.cli import run_aotdepth
    from stages import detector, runtime

    assert detector.main(dvc_argv("detector@0")) == 0
    ckpt = Path("results/checkpoints/2d_only/seed0/last.pt")
    summary = json.loads(Path("results/checkpoints/2d_only/seed0/train_summary.json").read_text())
    assert ckpt.exists() and summary["epochs_done"] == 2 and summary["iters_per_epoch"] == 4  # 15 frames / 4
    assert summary["world_size"] == 1 and len(summary["history"]) == 2
    # the dvclive curves: one row per epoch of every loss term, the learning rate and the val metrics
    curves = Path("results/curves/2d_only/seed0")
    last = json.loads((curves / "metrics.json").read_text())
    assert last["step"] == 2 and set(last["train"]["loss"]) == {"total", "iou", "obj", "cls", "l1", "de"}
    assert last["val"]["map"] == summary["history"][-1]["val"]["map"] and "fitness" not in last["val"]
    lr = (curves / "plots/metrics/train/lr.tsv").read_text().splitlines()
    assert lr[0] == "step\tlr" and [r.split("\t")[0] for r in lr[1:]] == ["1", "2"]
    assert (curves / "plots/metrics/val/map50.tsv").read_text().count("\n") == 3

    # by hand (features@ writes 2d_only's predictions in the pipeline)
    assert run_aotdepth(PREDICT_ARGV) == 0
    from pipeline.predictions import read_predictions

    for split in ("val", "test"):
        table = read_predictions(Path(f"results/predictions/2d_only/seed0/{split}.parquet"))
        assert table.num_rows == 5 * 3   # 5 frames a split, max_detections 3 at threshold 0

    # table 02's rows timed in one process, then the table and RUNTIME.md
    assert runtime.main(dvc_argv("runtime")) == 0
    result = json.loads(Path("results/runtime/row_2d.json").read_text())
    assert result["name"] == "row_2d" and result["variant"] == "2d_only" and result["interpolation"] == "none"
    assert result["precision"] == "fp32" and result["runs"] == 2 and result["rounds"] == 2
    assert result["input_size"] == 64 and {"machine", "threads", "torch", "device"} <= set(result)
    assert json.loads(Path("results/runtime/row_2d_sinfit.json").read_text())["interpolation"] == "sinfit"
    assert sorted(p.name for p in Path("results/runtime_table").iterdir()) == [
        "02_performance.csv", "02_performance.md", "02_performance.tex"]
    assert "| row_2d |" in Path("results/RUNTIME.md").read_text()
    out = capsys.readouterr().out
    assert "detector@0: seed 0: 2 epoch(s)" in out and "runtime: row_2d:" in out and "2 rows;" in out


def test_mains_refuse_bad_params_and_missing_inputs_in_one_line(project, capsys, tmp_path):
    from models.cli import run_aotdepth
    from stages import detector, runtime

    bad = _params(tmp_path, no_aug_epochs=1.5)
    assert detector.main(dvc_argv("detector@0", "--params", str(bad))) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "train.no_aug_epochs: expected int, got 1.5" in err

    assert run_aotdepth(PREDICT_ARGV) == 2
    err = capsys.readouterr().err.strip()
    assert "results/checkpoints/2d_only/seed0/last.pt: no checkpoint" in err and err.count("\n") == 0
    assert runtime.main(dvc_argv("runtime")) == 2
    err = capsys.readouterr().err
    assert "results/checkpoints/2d_only/seed0/last.pt: no checkpoint" in err and err.count("\n") == 1

    cuda = _params(tmp_path, device="cuda")
    import torch

    if not torch.cuda.is_available():
        assert detector.main(dvc_argv("detector@0", "--params", str(cuda))) == 2
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0 and "no CUDA device" in err


def test_a_changed_train_manifest_with_the_same_samples_starts_over(project, capsys):
    from models.train import train_variant
    from pipeline.core.variants import get_variant

    variant = get_variant("2d_only", "params.yaml", seed=0)
    shards, out = Path("data/shards/train"), Path("results/checkpoints/2d_only/seed0")
    train_variant(variant, shards, out, progress=False, stop_after_epochs=1)
    train_variant(variant, shards, out, progress=False, stop_after_epochs=0)   # same inputs: resumes
    assert capsys.readouterr().out.startswith("resuming results/checkpoints/2d_only/seed0/last.pt after epoch 1/2")

    manifest = shards / "manifest.json"
    data = json.loads(manifest.read_text())
    manifest.write_text(json.dumps(data, indent=1))     # other bytes, same sample count
    summary = train_variant(variant, shards, out, progress=False, stop_after_epochs=1)
    printed = capsys.readouterr().out
    assert not any(line.startswith("resuming") for line in printed.splitlines())
    notice = [line for line in printed.splitlines() if line.startswith("not resuming")]
    assert len(notice) == 1 and "train_manifest_sha256" in notice[0] and "starting over" in notice[0]
    assert [h["epoch"] for h in summary["history"]] == [1]


def test_a_depth_variant_fingerprints_its_init_checkpoint_and_codec(project):
    from models.engine.identity import input_fingerprint
    from pipeline.core.variants import get_variant

    from stages import detector

    assert detector.main(dvc_argv("detector@0")) == 0
    variant = get_variant("sigmoid_sl1", "params.yaml", seed=0)
    fp = input_fingerprint(variant, "data/shards/train", None)
    assert fp["depth"] == variant.depth and len(fp["init_sha256"]) == 64 and len(fp["train_manifest_sha256"]) == 64
    Path(variant.init).write_bytes(Path(variant.init).read_bytes() + b"\0")
    assert input_fingerprint(variant, "data/shards/train", None)["init_sha256"] != fp["init_sha256"]


def test_dvc_runs_training_through_the_train_launcher():
    from dvc.repo import Repo

    root = Path(__file__).resolve().parents[1]
    params = yaml.safe_load((root / "params.yaml").read_text())
    assert params["train"]["launcher"] == "python"   # one process by default
    stage = Repo(str(root)).stage.collect("detector@1")[0]
    assert stage.cmd == ("python -m stages.detector --seed 1 --shards data/shards/train --curated data/curated "
                         "--checkpoints results/checkpoints/2d_only --curves results/curves/2d_only")
    assert "train" in {p for dep in stage.deps if hasattr(dep, "params") for p in (dep.params or [])}
