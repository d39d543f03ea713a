"""Cross-fitting (models/crossfit.py, stage crossfit): every train frame is scored by a detector trained on the
other folds' flights, every part of one flight id in one fold; 0 folds runs nothing."""

from __future__ import annotations

import json
from pathlib import Path

import polars as pl
import pytest
import yaml

from models.crossfit import SUMMARY, crossfit, fold_of, write_fold_curated
from pipeline.core.errors import AOTFormatError
from pipeline.predictions import read_predictions
from tests.model_fixtures import one_torch_thread  # noqa: F401
from tests.shard_tree import make_tree
from tests.test_stage_mains_training import _params

ROOT = Path(__file__).resolve().parents[1]


def test_folds_are_balanced_deterministic_and_seeded():
    ids = [f"{i:032x}" for i in range(11)]
    folds = fold_of(ids, 3, seed=0)
    assert sorted(folds) == sorted(ids) and sorted(list(folds.values()).count(k) for k in range(3)) == [3, 4, 4]
    assert fold_of(list(reversed(ids)), 3, seed=0) == folds
    assert fold_of(ids, 3, seed=1) != folds


def test_a_fold_trains_on_the_other_folds_and_scores_its_own(tmp_path):
    tree = make_tree(tmp_path / "tree")
    splits = pl.read_csv(tree["curated"] / "splits.csv")
    train_ids = sorted(set(splits.filter(pl.col("split") == "train")["flight_id"]))
    folds = fold_of(train_ids, 2, seed=0)
    counts = write_fold_curated(tree["curated"], tmp_path / "fold0", folds, 0)
    got = pl.read_csv(tmp_path / "fold0" / "splits.csv")
    assert set(got["split"]) <= {"train", "test"} and counts == {s: int((got["split"] == s).sum())
                                                                 for s in ("train", "test")}
    for r in got.iter_rows(named=True):
        assert (r["split"] == "test") == (folds[r["flight_id"]] == 0)    # every part of an id in its fold
    frames = pl.read_parquet(tmp_path / "fold0" / "frames.parquet")
    assert set(frames["flight_id"]) == set(train_ids)                    # val and test flights never enter


@pytest.fixture
def project(tmp_path, monkeypatch):
    tree = make_tree(tmp_path / "tree")
    params = _params(tmp_path, epochs=1, val_split=None, batch=5)   # no batch of one at the 1 x 1 stride-32 map
    import models.device
    import models.train

    monkeypatch.setattr(models.train, "set_threads", lambda world=None: 1)
    monkeypatch.setattr(models.device, "set_cpu_threads", lambda local_world_size=1: 1)
    return tree, params


def test_crossfit_scores_every_train_frame_out_of_sample(project, tmp_path):
    tree, params = project
    out = tmp_path / "crossfit"
    summary = crossfit("2d_only", params, seed=0, folds=2, curated=tree["curated"], raw=tree["raw"], out=out,
                       work=tmp_path, progress=False)
    frames = pl.read_parquet(tree["curated"] / "frames.parquet").join(
        pl.read_csv(tree["curated"] / "splits.csv").filter(pl.col("split") == "train"), on=["part", "flight_id"])
    preds = pl.from_arrow(read_predictions(out / "2d_only" / "seed0" / "train.parquet"))
    keys = {f"{r['part']}_{r['flight_id']}_{r['frame']:06d}" for r in frames.iter_rows(named=True)}
    assert set(preds["key"]) <= keys and preds.height
    written = json.loads((out / SUMMARY).read_text())
    assert written == {k: v for k, v in summary.items() if k != "seconds"} and len(summary["seconds"]) == 2
    assert sum(f["scored_frames"] for f in written["folds"]) == frames.height
    for f in written["folds"]:
        assert f["train_frames"] + f["scored_frames"] == frames.height
    assert not list(tmp_path.glob("crossfit-*")), "the folds' shards and checkpoints are removed"


def test_crossfit_refuses_a_variant_that_starts_from_a_full_checkpoint(project, tmp_path):
    tree, params = project
    with pytest.raises(AOTFormatError, match="saw every train flight"):
        crossfit("sigmoid_sl1", params, seed=0, folds=2, curated=tree["curated"], raw=tree["raw"],
                 out=tmp_path / "o")


def test_the_stage_with_no_folds_writes_only_its_summary(tmp_path, monkeypatch):
    from stages import crossfit as stage

    params = yaml.safe_load((ROOT / "params.yaml").read_text())
    assert params["suspects"].get("crossfit_folds", 0) == 0, "the default runs no cross-fitting"
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(params))
    (tmp_path / "results" / "crossfit" / "old").mkdir(parents=True)
    monkeypatch.chdir(tmp_path)
    assert stage.main(["--curated", "data/curated", "--manifest", "data/raw/manifest.parquet",
                       "--out", "results/crossfit"]) == 0
    assert sorted(p.name for p in (tmp_path / "results" / "crossfit").iterdir()) == [SUMMARY]
