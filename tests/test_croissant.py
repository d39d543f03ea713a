"""croissant.json of the shards: mlcroissant validates it and its records are the Parquet rows, byte-stable."""

from __future__ import annotations

import io
import json
from pathlib import Path

import mlcroissant as mlc
import numpy as np
import pyarrow.parquet as pq
import pytest
from PIL import Image

from pipeline.export.croissant import (CROISSANT_NAME, PROVENANCE_SECTIONS, build_croissant, croissant_bytes,
                                       write_croissant)
from pipeline.core.hashing import sha256_file
from pipeline.core.params import load_params
from pipeline.shards.writer import ShardOptions, shard_dataset
from tests.shard_tree import make_tree

ROOT = Path(__file__).resolve().parents[1]
SPLITS = ("train", "val", "test")
OPTS = ShardOptions(samples_per_shard=4, bytes_per_shard=10**9, parquet_row_group_size=3)
# The one warning left: a datePublished would have to come from the clock, and the bytes must not.
ALLOWED_WARNING = 'Property "https://schema.org/datePublished" is recommended, but does not exist.'


def _shard(root: Path, name: str, opts: ShardOptions) -> Path:
    tree = {"raw": root / "raw", "curated": root / "curated"}
    out = root / name
    shard_dataset(tree["curated"], tree["raw"], out, opts)
    write_croissant(out, load_params(ROOT / "params.yaml"))
    return out


@pytest.fixture(scope="module")
def tree(tmp_path_factory):
    root = tmp_path_factory.mktemp("croissant")
    make_tree(root)
    return root


@pytest.fixture(scope="module")
def shards(tree):
    return _shard(tree, "shards", OPTS)


def _parquet_rows(shards: Path) -> list[dict]:
    rows = []
    for split in SPLITS:
        for path in sorted((shards / split).glob("*.parquet")):
            rows += [{**r, "split": split} for r in pq.read_table(path).to_pylist()]
    return sorted(rows, key=lambda r: r["key"])


def _plain(value):
    """mlcroissant's record values as Python values: bytes text decoded, field ids cut to their last name."""
    if isinstance(value, bytes):
        return value.decode()
    if isinstance(value, dict):
        return {k.rsplit("/", 1)[-1]: _plain(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_plain(v) for v in value]
    return value


def _records(shards: Path, record_set: str) -> list[dict]:
    dataset = mlc.Dataset(jsonld=str(shards / CROISSANT_NAME))
    return [_plain(r) for r in dataset.records(record_set)]


def test_mlcroissant_validates_with_no_error_and_only_the_date_warning(shards):
    dataset = mlc.Dataset(jsonld=str(shards / CROISSANT_NAME))
    issues = dataset.metadata.ctx.issues
    assert issues.errors == set()
    assert {w.split("] ", 1)[-1] for w in issues.warnings} <= {ALLOWED_WARNING}
    meta = dataset.metadata.to_json()
    assert meta["conformsTo"] == "http://mlcommons.org/croissant/1.1"
    assert meta["license"] == "https://cdla.dev/permissive-1-0/"
    assert "@misc{aicrowd2021aot" in meta["citeAs"] and "2302.08943" in meta["citeAs"]


def test_frame_records_equal_the_parquet_rows_objects_included(shards):
    records = sorted(_records(shards, "frames"), key=lambda r: r["key"])
    rows = _parquet_rows(shards)
    assert len(records) == len(rows) == 25
    assert records == rows
    assert sum(len(r["objects"]) for r in rows) > 0 and any(not r["objects"] for r in rows)  # both kinds seen
    assert any(o["range_m"] is None for r in rows for o in r["objects"])  # nulls survive


def test_splits_record_set_names_the_three_splits(shards):
    assert _records(shards, "splits") == [
        {"name": "train", "url": "cr:TrainingSplit"}, {"name": "val", "url": "cr:ValidationSplit"},
        {"name": "test", "url": "cr:TestSplit"},
    ]


def test_file_objects_carry_the_sha256_and_size_of_every_shard(shards):
    meta = json.loads((shards / CROISSANT_NAME).read_text())
    files = [d for d in meta["distribution"] if d["@type"] == "cr:FileObject"]
    on_disk = sorted(str(p.relative_to(shards)) for p in shards.rglob("*") if p.suffix in (".tar", ".parquet"))
    assert sorted(f["contentUrl"] for f in files) == on_disk
    for f in files:
        path = shards / f["contentUrl"]
        assert f["sha256"] == sha256_file(path)
        assert f["contentSize"] == f"{path.stat().st_size} B"


def test_provenance_records_every_section_and_the_label_rules(shards):
    meta = json.loads((shards / CROISSANT_NAME).read_text())
    params = load_params(ROOT / "params.yaml")
    activities = {a["@id"]: a for a in meta["prov:wasGeneratedBy"]}
    assert sorted(activities) == sorted(f"stage/{s}" for s in PROVENANCE_SECTIONS)
    fix = activities["stage/fix_labels"]["description"]
    assert "range_below_min (fixed)" in fix
    assert json.dumps(params["fix_labels"], sort_keys=True) in fix
    assert meta["prov:wasDerivedFrom"] == {"@id": "https://registry.opendata.aws/airborne-object-tracking/"}


def test_run_only_params_leave_the_metadata_unchanged(shards):
    """shard.workers, ingest.batch_mib ... change how a stage runs, not its bytes: nor do they change croissant.json."""
    params = load_params(ROOT / "params.yaml")
    manifests = {s: json.loads((shards / s / "manifest.json").read_text()) for s in ("train", "val", "test")}
    other = {**params, "shard": {**params["shard"], "workers": 7}, "ingest": {**params["ingest"], "batch_mib": 1,
                                                                              "workers": 9}}
    assert croissant_bytes(build_croissant(manifests, params)) == croissant_bytes(build_croissant(manifests, other))
    changed = {**params, "fix_labels": {**params["fix_labels"], "min_range_m": 12.0}}
    assert croissant_bytes(build_croissant(manifests, params)) != croissant_bytes(build_croissant(manifests, changed))


def test_two_runs_give_identical_bytes_without_absolute_paths(tree, shards):
    again = _shard(tree, "again", OPTS)
    first, second = (shards / CROISSANT_NAME).read_bytes(), (again / CROISSANT_NAME).read_bytes()
    assert first == second
    assert str(tree) not in first.decode()


def test_embedded_images_are_an_image_field_equal_to_the_png(tree):
    shards = _shard(tree, "embedded", ShardOptions(samples_per_shard=100, embed_images=True))
    records = {r["key"]: r for r in mlc.Dataset(jsonld=str(shards / CROISSANT_NAME)).records("frames")
               for r in [{"key": r["frames/key"].decode(), "image": r["frames/image"]}]}
    rows = {r["key"]: r["image"] for r in _parquet_rows(shards)}
    assert records.keys() == rows.keys()
    for key, png in rows.items():
        assert np.array_equal(np.asarray(records[key]["image"]), np.asarray(Image.open(io.BytesIO(png))))
