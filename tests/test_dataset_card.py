"""data/shards/README.md: `datasets.load_dataset` on the shards folder gives the three splits with images and
objects, offline; the card's bytes are stable and its counts are the manifests'."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
import yaml
from PIL import Image

from pipeline.export.card import CARD_NAME, write_card
from pipeline.core.params import load_params
from pipeline.shards.manifest import read_manifest
from pipeline.shards.writer import ShardOptions, shard_dataset
from tests.shard_tree import H, W, make_tree

ROOT = Path(__file__).resolve().parents[1]
SPLITS = ("train", "val", "test")
OPTS = ShardOptions(samples_per_shard=4, bytes_per_shard=10**9, parquet_row_group_size=3)


def _shard(root: Path, name: str) -> Path:
    out = root / name
    shard_dataset(root / "curated", root / "raw", out, OPTS)
    write_card(out, load_params(ROOT / "params.yaml"))
    return out


@pytest.fixture(scope="module")
def tree(tmp_path_factory):
    root = tmp_path_factory.mktemp("card")
    make_tree(root)
    return root


@pytest.fixture(scope="module")
def shards(tree):
    return _shard(tree, "shards")


def _header(shards: Path) -> dict:
    text = (shards / CARD_NAME).read_text(encoding="utf-8")
    assert text.startswith("---\n")
    return yaml.safe_load(text.split("---\n", 2)[1])


def test_load_dataset_gives_three_splits_with_images_and_objects(shards, tmp_path, monkeypatch):
    monkeypatch.setenv("HF_DATASETS_OFFLINE", "1")
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    datasets = pytest.importorskip("datasets")
    loaded = datasets.load_dataset(str(shards), cache_dir=str(tmp_path / "hf"))
    assert sorted(loaded) == sorted(SPLITS)
    parquet = {}
    for split in SPLITS:
        manifest = read_manifest(shards / split)
        assert loaded[split].num_rows == manifest["samples"]
        for path in (shards / split).glob("*.parquet"):
            parquet.update({r["key"]: r for r in pq.read_table(path).to_pylist()})
    n_objects = 0
    for split in SPLITS:
        for row in loaded[split]:
            image = row["png"]
            assert image.size == (W, H)
            labels = row["json"]
            assert row["__key__"] == labels["key"]
            assert labels["objects"] == parquet[labels["key"]]["objects"]
            n_objects += len(labels["objects"])
    assert n_objects == sum(read_manifest(shards / s)["objects"] for s in SPLITS) > 0


def test_images_decode_to_the_raw_pixels(shards, tree, tmp_path, monkeypatch):
    monkeypatch.setenv("HF_DATASETS_OFFLINE", "1")
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    datasets = pytest.importorskip("datasets")
    row = datasets.load_dataset(str(shards), split="val", cache_dir=str(tmp_path / "hf"))[0]
    meta = row["json"]
    raw = tree / "raw" / meta["part"] / "Images" / meta["flight_id"] / meta["img_name"]
    assert np.array_equal(np.asarray(row["png"]), np.asarray(Image.open(io.BytesIO(raw.read_bytes()))))


def test_header_has_configs_licence_tags_and_declared_features(shards):
    header = _header(shards)
    assert header["license"] == "cdla-permissive-1.0"
    assert "depth-estimation" in header["tags"]
    (config,) = header["configs"]
    assert config["data_files"] == [{"split": s, "path": f"{s}/{s}-*.tar"} for s in SPLITS]
    features = {f["name"]: f for f in header["dataset_info"]["features"]}
    assert features["png"]["dtype"] == "image"
    objects = next(f for f in features["json"]["struct"] if f["name"] == "objects")
    assert {f["name"]: f["dtype"] for f in objects["list"]}["range_m"] == "float64"


def test_body_counts_are_the_manifests_and_curation_is_listed(shards):
    text = (shards / CARD_NAME).read_text(encoding="utf-8")
    for split in SPLITS:
        m = read_manifest(shards / split)
        assert f"| {split} | {m['samples']:,} | {m['objects']:,} | {len(m['shards'])} | 0 |" in text
    assert "`range_below_min` (fixed)" in text
    assert '"min_range_m": 10.0' in text
    assert "@inproceedings{silva2023longrange" in text


def test_two_runs_give_identical_bytes_without_absolute_paths(tree, shards):
    again = _shard(tree, "again")
    assert (shards / CARD_NAME).read_bytes() == (again / CARD_NAME).read_bytes()
    assert str(tree) not in (shards / CARD_NAME).read_text(encoding="utf-8")
