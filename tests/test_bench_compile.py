"""bench.bench_compile: it times the default detector's step (params.yaml's settings) and counts the steps of one
detector training from the train shards."""

from __future__ import annotations

import json

from bench import bench_compile
from pipeline.core.params import load_params


def test_the_default_step_is_the_detectors():
    params = load_params()
    train, own = params["train"], params["variants"]["2d_only"].get("train") or {}
    step = bench_compile.default_step()
    assert step["size"] == (train["crop"] or train["input_size"])
    assert step["precision"] == own.get("precision", train["precision"])
    assert (step["batch"], step["epochs"]) == (train["batch"], train["epochs"])


def test_steps_per_run_follow_the_train_shards(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert bench_compile.steps_per_run(6, 8) is None       # no shards built: no training to compare with
    manifest = tmp_path / bench_compile.TRAIN_MANIFEST
    manifest.parent.mkdir(parents=True)
    manifest.write_text(json.dumps({"samples": 1126}), encoding="utf-8")
    assert bench_compile.steps_per_run(6, 8) == 6 * 141    # the last, partial batch is a step
