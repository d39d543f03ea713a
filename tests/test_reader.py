"""The shard reader the training code uses: decoded samples, seeded read-time shuffling, label tables."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from pipeline.core.errors import AOTFormatError
from pipeline.shards.manifest import read_manifest
from pipeline.shards.reader import (Sample, epoch_refs, index_split, iter_samples, read_ref, read_split_index,
                                    read_split_objects)
from pipeline.shards.writer import ShardOptions, shard_dataset
from tests.shard_tree import H, W, make_tree


@pytest.fixture(scope="module")
def shards(tmp_path_factory):
    root = tmp_path_factory.mktemp("reader")
    tree = make_tree(root)
    shard_dataset(tree["curated"], tree["raw"], root / "shards", ShardOptions(samples_per_shard=3))
    return {"train": root / "shards" / "train", "val": root / "shards" / "val", "raw": tree["raw"]}


def keys(samples) -> list[str]:
    return [s.key for s in samples]


def test_samples_are_decoded_arrays_with_their_labels(shards):
    samples = list(iter_samples(shards["train"]))
    assert len(samples) == read_manifest(shards["train"])["samples"] == 15
    assert keys(samples) == sorted(keys(samples))
    for s in samples:
        assert isinstance(s, Sample)
        assert s.image.shape == (H, W) and s.image.dtype == np.uint8
        m = s.meta
        assert m["key"] == s.key
        raw = shards["raw"] / m["part"] / "Images" / m["flight_id"] / m["img_name"]
        np.testing.assert_array_equal(s.image, cv2.imread(str(raw), cv2.IMREAD_UNCHANGED))
        assert set(m) == {"key", "part", "flight_id", "frame", "time_ns", "img_name", "width", "height", "objects"}
        for o in m["objects"]:
            assert set(o) == {"object_id", "class", "x", "y", "w", "h", "range_m", "planned", "is_above_horizon"}
            assert o["range_m"] is None or isinstance(o["range_m"], float)


def test_shuffle_is_seeded_by_seed_and_epoch(shards):
    plain = keys(iter_samples(shards["train"], decode=False))
    a = keys(iter_samples(shards["train"], shuffle_seed=3, epoch=0, buffer_size=4, decode=False))
    b = keys(iter_samples(shards["train"], shuffle_seed=3, epoch=0, buffer_size=4, decode=False))
    c = keys(iter_samples(shards["train"], shuffle_seed=3, epoch=1, buffer_size=4, decode=False))
    d = keys(iter_samples(shards["train"], shuffle_seed=4, epoch=0, buffer_size=4, decode=False))
    assert a == b
    assert sorted(a) == sorted(c) == sorted(d) == plain
    assert a != plain and a != c and a != d


def test_shuffle_buffer_is_bounded(shards):
    # buffer_size=1 passes samples through in order: only the shard order changes.
    order = keys(iter_samples(shards["train"], shuffle_seed=0, buffer_size=1, decode=False))
    shards_seen = [order[i:i + 3] for i in range(0, 15, 3)]
    assert all(chunk == sorted(chunk) for chunk in shards_seen)
    assert sorted(order) == keys(iter_samples(shards["train"], decode=False))


def test_workers_split_the_shards(shards):
    every = keys(iter_samples(shards["train"], shuffle_seed=1, decode=False))
    parts = [keys(iter_samples(shards["train"], shuffle_seed=1, decode=False, worker_index=i, num_workers=2))
             for i in range(2)]
    assert not set(parts[0]) & set(parts[1])
    assert sorted(parts[0] + parts[1]) == sorted(every)
    with pytest.raises(ValueError):
        next(iter_samples(shards["train"], worker_index=2, num_workers=2))


@pytest.mark.parametrize("seed,epoch,buffer", [(None, 0, 256), (0, 0, 256), (3, 1, 4), (4, 2, 1), (5, 0, 7)])
def test_references_give_the_streaming_order_and_bytes(shards, seed, epoch, buffer):
    """Random access (the training loader) reproduces the streaming reader sample for sample: same order for every
    (seed, epoch, buffer), same JSON and PNG bytes."""
    index = index_split(shards["train"])
    assert [len(v) for v in index.values()] == [3] * 5
    refs = epoch_refs(index, epoch, shuffle_seed=seed, buffer_size=buffer)
    streamed = list(iter_samples(shards["train"], shuffle_seed=seed, epoch=epoch, buffer_size=buffer, decode=False))
    assert [r.key for r in refs] == keys(streamed)
    assert [read_ref(r) for r in refs] == streamed
    decoded = read_ref(refs[0], decode=True)
    assert decoded.image.shape == (H, W) and decoded.meta == streamed[0].meta


def test_a_tar_changed_after_indexing_is_a_clear_error(shards, tmp_path):
    import shutil

    shard = tmp_path / "shard.tar"
    first_tar, refs = next(iter(index_split(shards["val"]).items()))
    shutil.copy(first_tar, shard)
    ref = refs[-1]._replace(path=shard)
    shard.write_bytes(shard.read_bytes()[: ref.png_span[0] + 10])
    with pytest.raises(AOTFormatError, match="shorter than its index") as err:
        read_ref(ref)
    assert str(shard) in str(err.value) and ref.key in str(err.value)


def test_decode_false_yields_png_bytes(shards):
    s = next(iter_samples(shards["val"], decode=False))
    assert isinstance(s.image, bytes) and s.image[:8] == b"\x89PNG\r\n\x1a\n"


def test_index_and_objects_tables(shards):
    index = read_split_index(shards["train"])
    assert index["key"].to_list() == keys(iter_samples(shards["train"], decode=False))
    assert index["shard"].unique().sort().to_list() == [f"train-{i:06d}.tar" for i in range(5)]
    objects = read_split_objects(shards["train"])
    assert objects.height == read_manifest(shards["train"])["objects"]
    assert {"key", "class", "range_m", "object_id"} <= set(objects.columns)


def test_missing_manifest_is_a_clear_error(tmp_path):
    with pytest.raises(AOTFormatError, match="no shard manifest"):
        list(iter_samples(tmp_path))


def test_image_not_matching_labels_is_an_error(shards, tmp_path):
    from pipeline.shards.reader import decode_png

    ok, buf = cv2.imencode(".png", np.zeros((H, W), np.uint8))
    with pytest.raises(AOTFormatError, match="labels say"):
        decode_png(buf.tobytes(), {"key": "k", "width": W + 1, "height": H})
