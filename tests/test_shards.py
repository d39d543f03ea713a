"""The shard stage: deterministic tar + Parquet shards, manifests, quarantine, and compatibility."""

from __future__ import annotations

import json
import os
import tarfile
from pathlib import Path

import cv2
import numpy as np
import polars as pl
import pyarrow.dataset as pads
import pytest
import webdataset as wds

from pipeline.core.errors import AOTFormatError
from pipeline.shards import quarantine as q
from pipeline.core.hashing import sha256_file
from pipeline.shards.manifest import read_manifest, verify_shards
from pipeline.shards.records import build_split_records, read_curated, read_raw_paths
from pipeline.shards.tarwriter import TarWriter, tar_size
from pipeline.shards.writer import ShardOptions, plan_shards, shard_dataset, shard_metrics, write_split
from tests.shard_tree import FLIGHT_A, FLIGHT_B, H, W, image_path, make_tree
from tests.stage_cmds import dvc_argv

SPLITS = ("train", "val", "test")
OPTS = ShardOptions(samples_per_shard=4, bytes_per_shard=10**9, parquet_row_group_size=3)


@pytest.fixture(scope="module")
def sharded(tmp_path_factory):
    root = tmp_path_factory.mktemp("tree")
    tree = make_tree(root)
    manifests = shard_dataset(tree["curated"], tree["raw"], root / "shards", OPTS)
    return {"root": root, **tree, "shards": root / "shards", "manifests": manifests}


def all_files(d: Path) -> dict[str, bytes]:
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


def test_two_runs_give_byte_identical_shards(sharded, tmp_path):
    shard_dataset(sharded["curated"], sharded["raw"], tmp_path / "again", OPTS)
    first, second = all_files(sharded["shards"]), all_files(tmp_path / "again")
    assert first.keys() == second.keys()
    assert any(k.endswith(".tar") for k in first) and any(k.endswith(".parquet") for k in first)
    for name in first:
        assert first[name] == second[name], name


def test_tar_members_are_deterministic_and_png_bytes_pass_through(sharded):
    raw = sharded["raw"]
    for split in SPLITS:
        names = []
        for tar_path in sorted((sharded["shards"] / split).glob("*.tar")):
            with tarfile.open(tar_path) as tar:
                members = tar.getmembers()
                for m in members:
                    assert (m.mtime, m.uid, m.gid, m.uname, m.gname, m.mode) == (0, 0, 0, "", "", 0o644)
                    assert m.isfile()
                    names.append(m.name)
                for j, p in zip(members[0::2], members[1::2]):
                    key = j.name.removesuffix(".json")
                    assert p.name == f"{key}.png"  # per sample: .json then .png (alphabetical)
                    meta = json.loads(tar.extractfile(j).read())
                    assert meta["key"] == key
                    raw_file = raw / meta["part"] / "Images" / meta["flight_id"] / meta["img_name"]
                    assert tar.extractfile(p).read() == raw_file.read_bytes()
        keys = [n.rsplit(".", 1)[0] for n in names[0::2]]
        assert keys == sorted(keys)


def test_sample_keys_unique_without_dots_and_distinct_across_parts(sharded):
    keys = []
    for split in SPLITS:
        for tar_path in (sharded["shards"] / split).glob("*.tar"):
            with tarfile.open(tar_path) as tar:
                keys += [m.name.partition(".")[0] for m in tar.getmembers() if m.name.endswith(".png")]
    assert len(keys) == len(set(keys)) == 25
    assert all("." not in k for k in keys)
    # FLIGHT_A is in part1 and part2: two flights, two sets of keys.
    assert any(k.startswith(f"part1_{FLIGHT_A}_") for k in keys)
    assert any(k.startswith(f"part2_{FLIGHT_A}_") for k in keys)


def test_manifest_counts_equal_curated_tables(sharded):
    frames, objects, splits = read_curated(sharded["curated"])
    frames = frames.join(splits, on=["part", "flight_id"])
    objects = objects.join(splits, on=["part", "flight_id"])
    for split in SPLITS:
        m = read_manifest(sharded["shards"] / split)
        assert m["samples"] == frames.filter(pl.col("split") == split).height
        assert m["objects"] == objects.filter(pl.col("split") == split).height
        assert m["quarantined_count"] == 0 and m["quarantined"] == []
        assert sum(s["samples"] for s in m["shards"]) == m["samples"]
        assert all(s["samples"] <= OPTS.samples_per_shard for s in m["shards"])
        for s in m["shards"]:
            for kind in ("tar", "parquet"):
                path = sharded["shards"] / split / s[kind]["name"]
                assert path.stat().st_size == s[kind]["bytes"]
                assert sha256_file(path) == s[kind]["sha256"]
        assert verify_shards(sharded["shards"] / split) == []
    train = read_manifest(sharded["shards"] / "train")
    assert [s["tar"]["name"] for s in train["shards"]] == [f"train-{i:06d}.tar" for i in range(4)]
    assert [s["parquet"]["name"] for s in train["shards"]] == [f"train-{i:05d}-of-00004.parquet" for i in range(4)]


def test_shards_load_with_webdataset(sharded):
    urls = [str(p) for p in sorted((sharded["shards"] / "train").glob("*.tar"))]
    seen = []
    for sample in wds.WebDataset(urls, shardshuffle=False).decode("l8"):
        meta = sample["json"]
        assert sample["__key__"] == meta["key"]
        assert sample["png"].shape == (H, W) and sample["png"].dtype == np.uint8
        raw = sharded["raw"] / meta["part"] / "Images" / meta["flight_id"] / meta["img_name"]
        np.testing.assert_array_equal(sample["png"], cv2.imread(str(raw), cv2.IMREAD_UNCHANGED))
        seen.append(meta["key"])
    assert len(seen) == read_manifest(sharded["shards"] / "train")["samples"]


def test_parquet_shards_load_with_polars_and_pyarrow_dataset(sharded):
    split_dir = sharded["shards"] / "train"
    files = sorted(split_dir.glob("*.parquet"))
    df = pl.read_parquet(files)
    table = pads.dataset([str(f) for f in files], format="parquet").to_table()
    assert df.height == table.num_rows == 15
    assert table.column("key").to_pylist() == df["key"].to_list() == sorted(df["key"].to_list())
    assert df.schema["objects"] == pl.List(pl.Struct({
        "object_id": pl.String, "class": pl.String, "x": pl.Float64, "y": pl.Float64, "w": pl.Float64,
        "h": pl.Float64, "range_m": pl.Float64, "planned": pl.Boolean, "is_above_horizon": pl.Int8}))
    assert "image" not in df.columns
    objects = df.explode("objects").drop_nulls("objects").unnest("objects")
    assert objects.height == read_manifest(split_dir)["objects"]
    import pyarrow.parquet as pq

    meta = pq.ParquetFile(files[0]).metadata
    assert meta.num_rows == 4 and [meta.row_group(i).num_rows for i in range(meta.num_row_groups)] == [3, 1]


def test_embed_images_puts_png_bytes_in_parquet(sharded, tmp_path):
    opts = ShardOptions(samples_per_shard=100, embed_images=True)
    shard_dataset(sharded["curated"], sharded["raw"], tmp_path, opts)
    df = pl.read_parquet(sorted((tmp_path / "val").glob("*.parquet")))
    assert df.height == 5
    for row in df.iter_rows(named=True):
        raw = sharded["raw"] / row["part"] / "Images" / row["flight_id"] / row["img_name"]
        assert row["image"] == raw.read_bytes()


def test_plan_shards_rolls_by_count_and_bytes():
    assert plan_shards([10] * 5, 2, 10**6) == [range(0, 2), range(2, 4), range(4, 5)]
    # 1024 bytes of end-of-archive + 3 x 1000 fit under 4100; the fourth sample opens a new shard.
    assert plan_shards([1000] * 5, 100, 4100) == [range(0, 3), range(3, 5)]
    assert plan_shards([10**6, 10], 100, 1000) == [range(0, 1), range(1, 2)]  # oversized sample: own shard
    assert plan_shards([], 10, 10) == []


def test_tar_shards_respect_bytes_per_shard(sharded, tmp_path):
    frames, objects, splits = read_curated(sharded["curated"])
    records = build_split_records(frames, objects, splits, sharded["raw"])["train"]
    limit = 6000
    manifest = write_split(records, tmp_path, "train", ShardOptions(samples_per_shard=100, bytes_per_shard=limit))
    assert len(manifest["shards"]) > 1
    assert all(s["tar"]["bytes"] <= limit for s in manifest["shards"] if s["samples"] > 1)
    assert sum(s["samples"] for s in manifest["shards"]) == 15


def test_tar_size_is_exact(tmp_path):
    with TarWriter(tmp_path / "x.tar") as tar:
        tar.add("a.json", b"{}")
        tar.add("a.png", b"x" * 513)
        size, sha = tar.close()
    assert size == (tmp_path / "x.tar").stat().st_size == tar_size([2, 513])
    assert sha == sha256_file(tmp_path / "x.tar")
    with tarfile.open(tmp_path / "x.tar") as t:
        assert t.getnames() == ["a.json", "a.png"]


def _quarantine_tree(tmp_path):
    tree = make_tree(tmp_path)
    corrupt = image_path(tree["raw"], "part1", FLIGHT_A, 1)
    corrupt.write_bytes(b"this is not a png at all" * 4)
    missing = image_path(tree["raw"], "part1", FLIGHT_B, 2)
    missing.unlink()
    return tree, corrupt, missing


def test_corrupt_and_missing_images_are_quarantined_and_counted(tmp_path):
    tree, corrupt, missing = _quarantine_tree(tmp_path)
    manifests = shard_dataset(tree["curated"], tree["raw"], tmp_path / "shards", OPTS)
    train, val = manifests["train"], manifests["val"]
    assert [(e["img_name"], e["reason"]) for e in train["quarantined"]] == [(corrupt.name, q.NOT_PNG)]
    assert [(e["img_name"], e["reason"]) for e in val["quarantined"]] == [(missing.name, q.MISSING)]
    assert train["samples"] == 14 and val["samples"] == 4
    on_disk = read_manifest(tmp_path / "shards" / "val")
    assert on_disk["quarantined_by_reason"] == {"missing": 1}
    metrics = shard_metrics(manifests)
    assert metrics["total"]["quarantined"] == 2
    assert metrics["splits"]["train"]["quarantined_by_reason"] == {"not_png": 1}
    # the quarantined frames are not in the shards
    keys = pl.read_parquet(sorted((tmp_path / "shards" / "val").glob("*.parquet")))["key"].to_list()
    assert on_disk["quarantined"][0]["key"] not in keys


def test_strict_fails_with_a_clear_message(tmp_path):
    tree, corrupt, _ = _quarantine_tree(tmp_path)
    with pytest.raises(AOTFormatError) as exc:
        shard_dataset(tree["curated"], tree["raw"], tmp_path / "shards", ShardOptions(strict=True))
    message = str(exc.value)
    assert "strict" in message and "quarantined" in message and "not_png" in message
    assert corrupt.name in message


def test_stage_strict_exits_2_with_one_line(tmp_path, monkeypatch, capsys):
    from stages import shard as stage

    tree, _, _ = _quarantine_tree(tmp_path / "data")
    (tmp_path / "params.yaml").write_text("shard:\n  strict: true\n")
    monkeypatch.chdir(tmp_path)
    assert stage.main(dvc_argv("shard")) == 2
    errors = [line for line in capsys.readouterr().err.splitlines() if "error" in line]  # (tqdm also writes)
    assert len(errors) == 1 and errors[0].startswith("shard: error:") and "strict" in errors[0]
    (tmp_path / "params.yaml").write_text("shard:\n  strict: false\n  samples_per_shard: 4\n")
    assert stage.main(dvc_argv("shard")) == 0
    metrics = json.loads((tmp_path / "results/metrics/shard.json").read_text())
    assert metrics["total"]["quarantined"] == 2 and metrics["total"]["samples"] == 23


def _png_file(tmp_path, image, name="x.png") -> Path:
    ok, buf = cv2.imencode(".png", image)
    assert ok
    path = tmp_path / name
    path.write_bytes(buf.tobytes())
    return path


def test_check_png_reasons(tmp_path):
    gray = np.zeros((H, W), np.uint8)
    good = _png_file(tmp_path, gray)
    assert q.check_png(good, W, H).ok and q.check_png(good, W, H).size == good.stat().st_size
    assert q.check_png(good, W + 1, H).reason == q.SIZE_MISMATCH
    assert q.check_png(tmp_path / "nope.png", W, H).reason == q.MISSING
    assert q.check_png(_png_file(tmp_path, np.zeros((H, W, 3), np.uint8), "rgb.png"), W, H).reason == q.NOT_GRAY8
    assert q.check_png(_png_file(tmp_path, np.zeros((H, W), np.uint16), "g16.png"), W, H).reason == q.NOT_GRAY8
    data = good.read_bytes()
    (tmp_path / "trunc.png").write_bytes(data[: len(data) - 20])
    assert q.check_png(tmp_path / "trunc.png", W, H).reason == q.TRUNCATED
    (tmp_path / "short.png").write_bytes(data[:20])
    assert q.check_png(tmp_path / "short.png", W, H).reason == q.TRUNCATED
    broken = bytearray(data)
    broken[20] ^= 0xFF  # inside the IHDR width: CRC no longer matches
    (tmp_path / "crc.png").write_bytes(bytes(broken))
    assert q.check_png(tmp_path / "crc.png", W, H).reason == q.BAD_IHDR
    (tmp_path / "jpg.png").write_bytes(b"\xff\xd8\xff" + b"\0" * 100)
    assert q.check_png(tmp_path / "jpg.png", W, H).reason == q.NOT_PNG


def test_frame_of_a_flight_without_split_is_an_error(sharded, tmp_path):
    frames, objects, splits = read_curated(sharded["curated"])
    with pytest.raises(AOTFormatError, match="has no split"):
        build_split_records(frames, objects, splits.filter(pl.col("split") != "val"), sharded["raw"])
    bad = splits.with_columns(pl.when(pl.col("split") == "val").then(pl.lit("dev")).otherwise(pl.col("split"))
                              .alias("split"))
    with pytest.raises(AOTFormatError, match="'dev' is not one of"):
        build_split_records(frames, objects, bad, sharded["raw"])


def test_images_are_found_through_the_download_manifest(sharded, tmp_path):
    paths = read_raw_paths(sharded["raw"])
    assert len(paths) == 25 and all(k == v for k, v in paths.items())
    frames, objects, splits = read_curated(sharded["curated"])
    moved = {k: f"elsewhere/{os.path.basename(k)}" for k in paths}
    records = build_split_records(frames, objects, splits, sharded["raw"], moved)["val"]
    assert all(r.image_path.parent == sharded["raw"] / "elsewhere" for r in records)


@pytest.mark.parametrize("name,size", [("a.json", 0), (f"part1_{FLIGHT_A}_000003.png", 2_500_000),
                                       ("x" * 100, 8**11 - 1), ("k.json", 513)])
def test_member_header_equals_tarfile_ustar_header(name, size):
    from pipeline.shards.tarwriter import member_header

    info = tarfile.TarInfo(name)
    info.size, info.mtime, info.mode, info.uid, info.gid, info.uname, info.gname = size, 0, 0o644, 0, 0, "", ""
    assert member_header(name, size) == info.tobuf(tarfile.USTAR_FORMAT, "utf-8", "strict")


def test_member_header_rejects_names_tar_cannot_hold():
    from pipeline.shards.tarwriter import member_header

    with pytest.raises(ValueError):
        member_header("x" * 101, 1)
    with pytest.raises(ValueError):
        member_header("caf\u00e9.png", 1)


@pytest.mark.parametrize("workers", [2, 3])
def test_shard_bytes_do_not_depend_on_the_worker_count(sharded, tmp_path, workers):
    from dataclasses import replace

    shard_dataset(sharded["curated"], sharded["raw"], tmp_path / "w", replace(OPTS, workers=workers))
    first, other = all_files(sharded["shards"]), all_files(tmp_path / "w")
    assert first.keys() == other.keys() and sum(k.endswith(".tar") for k in first) > 3
    for name in first:
        assert first[name] == other[name], name  # manifests included: workers is not recorded


def test_hashes_taken_while_writing_match_the_files(sharded):
    for split in SPLITS:
        for shard in sharded["manifests"][split]["shards"]:
            for kind in ("tar", "parquet"):
                path = sharded["shards"] / split / shard[kind]["name"]
                assert shard[kind]["sha256"] == sha256_file(path) and shard[kind]["bytes"] == path.stat().st_size


def test_shard_options_are_strict_and_equal_params_yaml():
    from pipeline.core.params import ParamsError, project_section

    assert ShardOptions.from_params(project_section("shard")) == ShardOptions()
    with pytest.raises(ParamsError, match="worker"):
        ShardOptions.from_params({"worker": 2})
    with pytest.raises(ParamsError, match="samples_per_shard"):
        ShardOptions.from_params({"samples_per_shard": 10.5})
    with pytest.raises(ParamsError, match="workers"):
        ShardOptions.from_params({"workers": 0})
