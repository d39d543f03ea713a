"""The feature cache of a frozen detector (features@<seed>) and the head-only fine-tunes trained from it
(models.engine.feature_cache, models.engine.frozen), on a tiny shard tree (tests/shard_tree.py)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
import torch
import yaml

from pipeline.shards.writer import ShardOptions, shard_dataset
from tests.model_fixtures import one_torch_thread  # noqa: F401
from tests.shard_tree import make_tree

TINY = {"input_size": 64, "crop": 32, "val_every": 1, "epochs": 1, "batch": 4, "warmup_epochs": 0.5, "no_aug_epochs": 0, "workers": 0,
        "device": "cpu"}
FINETUNE = {"epochs": 2, "warmup_epochs": 0.1, "no_aug_epochs": 0, "trainable": "depth_head"}
CKPT = "results/checkpoints/2d_only/seed0"


def _params(tmp: Path, seeds: tuple[int, ...] = (0,), **variant_train) -> Path:
    params = yaml.safe_load(Path(__file__).resolve().parents[1].joinpath("params.yaml").read_text())
    params["train"] = {**params["train"], **TINY}
    params["predict"] = {**params["predict"], "splits": ["test"], "batch": 4, "conf_threshold": 0.0,
                         "max_detections": 3}
    keep = ("2d_only", "sigmoid_sl1", "cls_ce")
    params["variants"] = {k: v for k, v in params["variants"].items() if k in keep}
    for name in keep[1:]:
        params["variants"][name]["init"] = f"{CKPT.replace('seed0', 'seed{seed}')}/last.pt"
        params["variants"][name]["train"] = {**FINETUNE, **variant_train}
    params.pop("depth_variants", None)
    params["seeds"] = list(seeds)
    path = tmp / "params.yaml"
    path.write_text(yaml.safe_dump(params, sort_keys=False))
    return path


@pytest.fixture(scope="module")
def detector(tmp_path_factory):
    """Shards, curated labels and a tiny trained 2d_only checkpoint of seed 0 (made once)."""
    root = tmp_path_factory.mktemp("frozen")
    tree = make_tree(root)
    shard_dataset(tree["curated"], tree["raw"], root / "data" / "shards",
                  ShardOptions(samples_per_shard=4, bytes_per_shard=10**9, parquet_row_group_size=3))
    shutil.copytree(tree["curated"], root / "data" / "curated")
    params = _params(root)
    from models.train import train_variant
    from pipeline.core.variants import get_variant

    torch.set_num_threads(1)
    train_variant(get_variant("2d_only", params, seed=0), root / "data/shards/train", root / CKPT, progress=False,
                  seed=0)
    return root


@pytest.fixture
def project(tmp_path, detector, monkeypatch):
    for sub in ("data", "results"):
        shutil.copytree(detector / sub, tmp_path / sub)
    _params(tmp_path)
    monkeypatch.chdir(tmp_path)
    import models.device
    import models.train

    monkeypatch.setattr(models.train, "set_threads", lambda world=None: 1)
    monkeypatch.setattr(models.device, "set_cpu_threads", lambda local_world_size=1: 1)
    return tmp_path


def _features(seed: int = 0, extra: tuple = ()) -> int:
    from stages import features

    return features.main(["--seed", str(seed), "--checkpoints", CKPT, "--shards", "data/shards",
                          "--out", f"data/features/seed{seed}", "--predictions-out",
                          "results/predictions/2d_only/seed0", *extra])


def _train(variant: str, *extra: str) -> int:
    """train@<variant> over params seeds, from the feature caches, as dvc.yaml runs it."""
    from stages import train

    return train.main(["--variant", variant, "--shards", "data/shards/train", "--curated", "data/curated",
                       "--checkpoints", f"results/checkpoints/{variant}", "--curves", f"results/curves/{variant}",
                       "--predictions-out", f"results/predictions/{variant}", "--features", "data/features", *extra])


def _rows(path: Path) -> list[dict]:
    from pipeline.predictions import read_predictions

    return read_predictions(path).to_pylist()


def _predict_split(ckpt: Path, variant: str, split: str = "test") -> list[dict]:
    from models.predict import PredictConfig, load_for_inference, predict_samples
    from models.build import build_codec
    from pipeline.core.variants import get_variant
    from pipeline.predictions import to_table
    from pipeline.shards.reader import iter_samples

    cfg = PredictConfig(input_size=64, conf_threshold=0.0, max_detections=3, batch=4, device="cpu")
    model = load_for_inference(ckpt, "cpu")
    rows = predict_samples(model, iter_samples(Path("data/shards") / split), cfg,
                           codec=build_codec(get_variant(variant, "params.yaml")), progress=False)
    return to_table(list(rows)).to_pylist()


def test_cached_head_training_equals_the_frozen_fit_and_predicts_its_rows(project, capsys):
    from models.checkpoint import load_checkpoint
    from models.train import train_variant
    from pipeline.core.variants import get_variant

    assert _features() == 0
    manifest = json.loads(Path("data/features/seed0/manifest.json").read_text())
    assert manifest["train"]["seed"] == 0 and manifest["variants"] == ["cls_ce", "sigmoid_sl1"]
    assert manifest["train_cache"]["images"] == 2 * 15 and manifest["train_cache"]["batches"] == 2 * 4
    # (b) 2d_only's own rows, as predict_split writes them from its checkpoint
    assert _rows(Path("results/predictions/2d_only/seed0/test.parquet")) == _predict_split(
        Path(CKPT) / "last.pt", "2d_only")

    assert _train("sigmoid_sl1") == 0
    cached = load_checkpoint("results/checkpoints/sigmoid_sl1/seed0/last.pt")
    # (a) the same head as today's in-process fit with the whole frozen detector running
    reference = train_variant(get_variant("sigmoid_sl1", "params.yaml", seed=0), "data/shards/train",
                              "ref", progress=False, curated="data/curated", seed=0)
    ref = load_checkpoint("ref/last.pt")
    detector = load_checkpoint(Path(CKPT) / "last.pt")["ema"]
    from models.train import seeded_model

    start = seeded_model(get_variant("sigmoid_sl1", "params.yaml", seed=0), 0, verbose=False)[1].state_dict()
    assert not torch.equal(start["head.depth_convs.0.conv.weight"], cached["ema"]["head.depth_convs.0.conv.weight"])
    for key in ("model", "ema"):
        for name, tensor in ref[key].items():
            if name.startswith("head.depth_"):
                assert torch.allclose(cached[key][name].float(), tensor.float(), rtol=1e-4, atol=1e-6), name
            else:   # the detector: the 2d_only weights, bit for bit
                assert torch.equal(cached[key][name], detector[name]), name
    for mine, theirs in zip(cached["history"], reference["history"]):
        for k in ("total", "iou", "obj", "cls", "de", "lr"):
            assert mine[k] == pytest.approx(theirs[k], rel=1e-4, abs=1e-6), k
        assert mine["val"].keys() == theirs["val"].keys()
        for k, v in theirs["val"].items():
            assert (mine["val"][k] is None) == (v is None) and (v is None or mine["val"][k] == pytest.approx(v, abs=1e-3))
    assert json.loads(Path("results/curves/sigmoid_sl1/seed0/metrics.json").read_text())["step"] == 2
    # (b) the variant's cached rows == predict_split on its full checkpoint
    assert _rows(Path("results/predictions/sigmoid_sl1/seed0/test.parquet")) == _predict_split(
        Path("results/checkpoints/sigmoid_sl1/seed0/last.pt"), "sigmoid_sl1")


def test_a_changed_cache_is_not_resumed(project, capsys):
    from models.train import train_from_features
    from pipeline.core.variants import get_variant

    assert _features() == 0
    variant = get_variant("cls_ce", "params.yaml", seed=0)
    out = Path("results/checkpoints/cls_ce/seed0")
    kw = dict(seed=0, shards="data/shards", progress=False)
    train_from_features(variant, "data/features/seed0", out, stop_after_epochs=1, **kw)
    capsys.readouterr()
    train_from_features(variant, "data/features/seed0", out, stop_after_epochs=0, **kw)
    assert capsys.readouterr().out.startswith("resuming")
    manifest = Path("data/features/seed0/manifest.json")
    manifest.write_text(json.dumps(json.loads(manifest.read_text()), indent=2))   # another cache identity
    summary = train_from_features(variant, "data/features/seed0", out, stop_after_epochs=1, **kw)
    notice = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("not resuming")]
    assert len(notice) == 1 and "features_sha256" in notice[0] and [h["epoch"] for h in summary["history"]] == [1]


def test_clear_errors_for_a_missing_or_mismatched_cache(project, capsys):
    assert _train("sigmoid_sl1") == 2
    assert "data/features/seed0/manifest.json: no feature cache" in capsys.readouterr().err
    assert _features() == 0
    shutil.copytree("data/features/seed0", "data/features/seed1")
    _params(Path("."), seeds=(1,))
    assert _train("sigmoid_sl1") == 2
    err = capsys.readouterr().err
    assert "data/features/seed1: a feature cache of seed 0, but sigmoid_sl1 trains with seed 1" in err
    _params(Path("."), batch=2)   # the variants now train on other batches than the cache was made for
    assert _train("sigmoid_sl1") == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "batch: cache 4, sigmoid_sl1 2" in err
    params = yaml.safe_load(Path("params.yaml").read_text())
    params["variants"]["cls_ce"]["train"]["batch"] = 4    # the frozen variants disagree: no shared cache
    Path("params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    assert _features() == 2
    err = capsys.readouterr().err
    assert "cls_ce and sigmoid_sl1 train on different batches (batch: cls_ce=4, sigmoid_sl1=2" in err


def test_train_keeps_a_seed_whose_record_is_current_and_trains_a_changed_or_a_new_one(project, capsys):
    from models.engine.run_record import RECORD

    assert _features() == 0
    assert _train("cls_ce") == 0
    ckpt = Path("results/checkpoints/cls_ce/seed0")
    first = {p.name: p.read_bytes() for p in ckpt.iterdir()}
    assert RECORD in first
    capsys.readouterr()
    assert _train("cls_ce") == 0                       # nothing changed: kept, not trained again
    out = capsys.readouterr().out
    assert "seed 0 kept" in out and "epoch(s)" not in out
    assert {p.name: p.read_bytes() for p in ckpt.iterdir()} == first
    # an output that no longer hashes as recorded: trained again, to the same bytes
    pred = Path("results/predictions/cls_ce/seed0/test.parquet")
    pred.write_bytes(pred.read_bytes()[:-1])
    assert _train("cls_ce") == 0
    assert "seed 0 kept" not in capsys.readouterr().out
    assert {p.name: p.read_bytes() for p in ckpt.iterdir()} == first
    # another input (w_de): trained again, to other weights
    params = yaml.safe_load(Path("params.yaml").read_text())
    params["variants"]["cls_ce"]["w_de"] = 2 * params["variants"]["cls_ce"]["w_de"]
    Path("params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    assert _train("cls_ce") == 0
    assert "seed 0 kept" not in capsys.readouterr().out
    assert (ckpt / "last.pt").read_bytes() != first["last.pt"]
    # a new seed: trained alone, the kept seed untouched
    shutil.copytree(CKPT, CKPT.replace("seed0", "seed1"))    # stands for seed 1's own detector
    _params(Path("."), seeds=(0, 1))
    params = yaml.safe_load(Path("params.yaml").read_text())
    params["variants"]["cls_ce"]["w_de"] = 2 * params["variants"]["cls_ce"]["w_de"]
    Path("params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    assert _features(1) == 0
    capsys.readouterr()
    seed0 = (ckpt / "last.pt").read_bytes()
    assert _train("cls_ce") == 0
    out = capsys.readouterr().out
    assert "seed 0 kept" in out and "seed 1: 2 epoch(s)" in out
    assert (ckpt / "last.pt").read_bytes() == seed0 and Path("results/checkpoints/cls_ce/seed1/last.pt").exists()


def test_train_removes_the_folders_of_seeds_outside_params_seeds(project, capsys):
    assert _features() == 0
    stale = [Path(f"results/{kind}/cls_ce/seed7") for kind in ("checkpoints", "curves", "predictions")]
    for folder in stale:
        folder.mkdir(parents=True)
        (folder / "x").write_text("old")
    assert _train("cls_ce") == 0
    assert not any(f.exists() for f in stale)
    assert Path("results/checkpoints/cls_ce/seed0/last.pt").exists()
    assert capsys.readouterr().out.count("not a seed of params seeds") == 3
