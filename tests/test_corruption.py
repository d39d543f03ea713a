"""A changed byte is caught before it is used: the readers of the shards and of the feature cache check each file
against the sha256 its writer recorded, and a mismatch is one error naming the file and both hashes -- never a
sample trained or evaluated on. Each file is hashed once per process (the readers open them again and again)."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import pytest

import pipeline.core.hashing as hashing
from pipeline.core.errors import AOTFormatError
from pipeline.shards.manifest import read_manifest, verify_shards
from pipeline.shards.reader import index_split, iter_samples, read_split_index
from pipeline.shards.writer import ShardOptions, shard_dataset
from tests.shard_tree import make_tree
from tests.test_frozen_features import _features, _train, detector, project  # noqa: F401

SHA = re.compile(r"[0-9a-f]{64}")


@pytest.fixture
def shards(tmp_path):
    tree = make_tree(tmp_path)
    shard_dataset(tree["curated"], tree["raw"], tmp_path / "shards", ShardOptions(samples_per_shard=4))
    return tmp_path / "shards"


def change_a_box_digit(tar: Path) -> None:
    """One digit of the first box's x coordinate, in place: the tar stays a valid tar of valid JSON."""
    data = bytearray(tar.read_bytes())
    at = re.search(rb'"x": ?(\d)', data).start(1)
    data[at] = ord("7") if data[at] != ord("7") else ord("3")
    tar.write_bytes(bytes(data))


def _error_lines(err: str, stage: str) -> list[str]:
    """The stage's error lines (progress bars share stderr, and an unfinished one leaves its line open)."""
    marker = f"{stage}: error: "
    return [ln[ln.index(marker):] for ln in err.replace("\r", "\n").splitlines() if marker in ln]


def _one_error(exc: Exception, path: Path, expected: str) -> None:
    text = str(exc)
    assert "\n" not in text and text.startswith(str(path)), text
    found = [h for h in SHA.findall(text) if h != expected]
    assert expected in text and len(found) == 1, text


def test_a_changed_digit_in_a_shard_is_named_with_both_hashes_by_every_reader(shards):
    split = shards / "train"
    entry = read_manifest(split)["shards"][1]["tar"]
    change_a_box_digit(split / entry["name"])
    for read in (lambda: list(iter_samples(split)), lambda: index_split(split)):
        with pytest.raises(AOTFormatError) as err:
            read()
        _one_error(err.value, split / entry["name"], entry["sha256"])
    assert len(verify_shards(split)) == 1
    parquet = read_manifest(shards / "val")["shards"][0]["parquet"]
    (shards / "val" / parquet["name"]).write_bytes((shards / "val" / parquet["name"]).read_bytes()[:-1] + b"\0")
    with pytest.raises(AOTFormatError) as err:
        read_split_index(shards / "val")
    _one_error(err.value, shards / "val" / parquet["name"], parquet["sha256"])


def test_a_missing_or_resized_shard_is_named(shards):
    split = shards / "test"
    entry = read_manifest(split)["shards"][0]["tar"]
    path = split / entry["name"]
    path.write_bytes(path.read_bytes() + b"\0" * 512)
    with pytest.raises(AOTFormatError, match=rf"{re.escape(str(path))}: {entry['bytes'] + 512} bytes, but manifest"):
        index_split(split)
    path.unlink()
    with pytest.raises(AOTFormatError, match=rf"{re.escape(str(path))}: missing"):
        list(iter_samples(split))


def test_each_shard_is_hashed_once_per_process_until_it_changes(shards, monkeypatch):
    calls = []
    real = hashing.sha256_file
    monkeypatch.setattr(hashing, "sha256_file", lambda p: calls.append(Path(p).name) or real(p))
    split = shards / "train"
    tars = [s["tar"]["name"] for s in read_manifest(split)["shards"]]
    for epoch in range(3):
        list(iter_samples(split, shuffle_seed=1, epoch=epoch))
        index_split(split)
    assert sorted(calls) == sorted(tars)
    change_a_box_digit(split / tars[0])          # rewritten: hashed again, and refused
    with pytest.raises(AOTFormatError):
        index_split(split)
    assert calls.count(tars[0]) == 2


def test_features_refuses_a_changed_shard_in_one_line(project, capsys):
    """features@<seed> on a test shard with one digit of a box changed: exit 2, one line, nothing cached."""
    entry = read_manifest(Path("data/shards/test"))["shards"][0]["tar"]
    change_a_box_digit(Path("data/shards/test") / entry["name"])
    assert _features() == 2
    [err] = _error_lines(capsys.readouterr().err, "features@0")
    assert err.startswith(f"features@0: error: data/shards/test/{entry['name']}: sha256 "), err
    assert entry["sha256"] in err
    assert not Path("data/features/seed0/manifest.json").exists()


def test_a_changed_byte_of_the_feature_cache_is_never_trained_on(project, capsys):
    from models.engine.feature_cache import FeatureCache, FeatureCacheError

    assert _features() == 0
    cache = Path("data/features/seed0")
    manifest = json.loads((cache / "manifest.json").read_text())
    stem = cache / "train" / "stem0.npy"
    data = bytearray(stem.read_bytes())
    data[-3] ^= 0x01                              # one bit of one feature
    stem.write_bytes(bytes(data))
    with pytest.raises(FeatureCacheError) as err:
        FeatureCache(cache)
    _one_error(err.value, stem, manifest["files"]["train/stem0.npy"])
    capsys.readouterr()
    assert _train("cls_ce") == 2
    [err] = _error_lines(capsys.readouterr().err, "train@cls_ce")
    assert err.startswith(f"train@cls_ce: error: {stem}: sha256 "), err
    assert not Path("results/checkpoints/cls_ce/seed0/last.pt").exists()


def test_a_feature_cache_is_hashed_once_per_process(project, monkeypatch):
    from models.engine.feature_cache import FeatureCache

    assert _features() == 0
    calls = []
    real = hashing.sha256_file
    monkeypatch.setattr(hashing, "sha256_file", lambda p: calls.append(Path(p)) or real(p))
    monkeypatch.setattr(hashing, "_MATCHED", set())   # as a new process finds it (the stage above checked them)
    FeatureCache("data/features/seed0")
    first = [p for p in calls if p.name != "manifest.json"]
    assert len(first) == len(json.loads(Path("data/features/seed0/manifest.json").read_text())["files"])
    calls.clear()
    FeatureCache("data/features/seed0")
    assert all(p.name == "manifest.json" for p in calls)   # the identity hash only


def test_a_copied_cache_is_checked_on_its_own(project):
    """The memo is by path and file identity: another folder with the same content is hashed itself."""
    from models.engine.feature_cache import FeatureCache, FeatureCacheError

    assert _features() == 0
    FeatureCache("data/features/seed0")
    shutil.copytree("data/features/seed0", "copy")
    raw = next(Path("copy/eval").rglob("raw.npy"))
    data = bytearray(raw.read_bytes())
    data[-1] ^= 0x80
    raw.write_bytes(bytes(data))
    with pytest.raises(FeatureCacheError, match=re.escape(str(raw))):
        FeatureCache("copy")
