"""Ingest: the streaming reader, validation (the bad-ground-truth corpus), partial selection, determinism."""

from __future__ import annotations

import hashlib
import json
import math
import shutil
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from pipeline.aot import GROUNDTRUTH_JSON, VALID_ENCOUNTERS_JSON, image_name
from pipeline.aot.encounters import write_encounters
from pipeline.aot.groundtruth import FlightMeta, entity, load_groundtruth, write_groundtruth
from pipeline.aot.stream import index_groundtruth, read_batch, split_elements
from pipeline.curation.ingest import ingest
from pipeline.errors import AOTFormatError

CORPUS = Path(__file__).parent / "data" / "bad_groundtruth"
T0 = 1566556046185850341
FA, FB = "a" * 32, "0123456789abcdef" * 2


def make_flight(fid: str, frames: list[int], *, t0: int = T0, objects=None, width=2448, height=2048):
    """A flight of ``frames``; ``objects(frame) -> [(id, range or None, bb)]`` (default: an airplane and a bird)."""
    objects = objects or (lambda f: [("Airplane1", 100.0 + f, (10.0 + f, 20.0, 6.0, 6.0)),
                                     ("BIrd2", None, (500.0, 60.0 + f, 8.0, 8.0))] if f % 4 else [])
    ents = []
    for f in frames:
        t = t0 + f * 100_000_000
        objs = objects(f)
        if not objs:
            ents.append(entity(time_ns=t, frame=f, flight_id=fid, img_name=image_name(t, fid)))
        for oid, rng, bb in objs:
            ents.append(entity(time_ns=t, frame=f, flight_id=fid, img_name=image_name(t, fid), object_id=oid, bb=bb,
                               range_m=rng, range_key=not oid.startswith("BIrd"), is_above_horizon=1))
    return FlightMeta(fid, len(frames), width, height), ents


def write_tree(root: Path, parts: dict[str, list], encounters: dict[str, list[dict]] | None = None) -> Path:
    for part, flights in parts.items():
        d = root / part / "ImageSets"
        d.mkdir(parents=True, exist_ok=True)
        with open(root / part / GROUNDTRUTH_JSON, "w", encoding="utf-8") as fh:
            write_groundtruth(fh, flights)
        write_encounters(str(root / part / VALID_ENCOUNTERS_JSON), (encounters or {}).get(part, []))
    return root


def digest(folder: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.glob("*.parquet"))}


@pytest.fixture
def tree(tmp_path: Path) -> Path:
    frames = [3, 4, 5, 6, 8, 9, 10, 13]  # starts at 3, with gaps
    return write_tree(tmp_path / "raw", {
        "part1": [make_flight(FB, frames), make_flight(FA, frames)],
        "part2": [make_flight(FA, list(range(0, 12)), t0=T0 + 10**12)],  # the same flight id in another part
    }, {"part1": [{"flight_id": FA, "framemin": 4, "framemax": 9}], "part2": [{"flight_id": FA, "framemin": 0,
                                                                            "framemax": 5}]})


def test_tables_follow_the_contract(tree: Path, tmp_path: Path):
    m = ingest(tree, tmp_path / "out", partial=False)
    frames, objects = (pq.read_table(tmp_path / "out" / n) for n in ("frames.parquet", "objects.parquet"))
    assert [str(t) for t in frames.schema.types] == ["string", "string", "int64", "int64", "string", "int32", "int32", "int32"]
    assert objects.schema.field("is_above_horizon").type == "int8" and objects.schema.field("planned").type == "bool"
    assert frames.num_rows == 8 + 8 + 12 and m["frames"] == frames.num_rows
    keys = list(zip(*(frames.column(c).to_pylist() for c in ("part", "flight_id", "frame"))))
    assert keys == sorted(keys) and len(set(keys)) == len(keys)
    okeys = list(zip(*(objects.column(c).to_pylist() for c in ("part", "flight_id", "frame", "object_id"))))
    assert okeys == sorted(okeys)
    assert set(objects.column("class").to_pylist()) == {"Airplane", "Bird"}  # BIrd normalised
    rows = objects.to_pylist()
    assert all(r["range_m"] is None and not r["planned"] for r in rows if r["class"] == "Bird")  # missing key
    assert all(r["range_m"] == 100.0 + r["frame"] and r["planned"] for r in rows if r["class"] == "Airplane")
    empty = [r for r in frames.to_pylist() if r["frame"] % 4 == 0]
    assert empty and all(r["n_objects"] == 0 for r in empty)  # empty frames are rows of frames
    assert all(r["img_name"] == image_name(r["time_ns"], r["flight_id"]) for r in frames.to_pylist())
    assert m["records_in"] == m["records_out"] + m["rejects"] and m["rejects"] == 0


def test_partial_selection_uses_the_encounters(tree: Path, tmp_path: Path):
    m = ingest(tree, tmp_path / "out", partial=True)
    frames = pq.read_table(tmp_path / "out" / "frames.parquet").to_pylist()
    got = {(r["part"], r["flight_id"], r["frame"]) for r in frames}
    assert got == {("part1", FA, f) for f in (4, 5, 6, 8, 9)} | {("part2", FA, f) for f in range(6)}
    assert m["flights_not_selected"] == 1 and m["entities_outside_partial"] > 0
    assert m["records_in"] == m["records_out"] + m["rejects"]


def test_partial_needs_the_encounters_file(tree: Path, tmp_path: Path):
    (tree / "part2" / VALID_ENCOUNTERS_JSON).unlink()
    with pytest.raises(AOTFormatError, match="valid-encounters"):
        ingest(tree, tmp_path / "out", partial=True)


def test_fast_and_exact_paths_and_batch_sizes_give_the_same_bytes(tree: Path, tmp_path: Path):
    ingest(tree, tmp_path / "a", partial=False)
    ingest(tree, tmp_path / "b", partial=False, fast=False, batch_bytes=700)
    ingest(tree, tmp_path / "c", partial=True)
    ingest(tree, tmp_path / "d", partial=True, fast=False, batch_bytes=1)
    ingest(tree, tmp_path / "e", partial=True)
    assert digest(tmp_path / "a") == digest(tmp_path / "b")
    assert digest(tmp_path / "c") == digest(tmp_path / "d") == digest(tmp_path / "e")


def test_stream_matches_json_load(tmp_path: Path):
    path = tmp_path / "gt.json"
    flights = [make_flight(FA, list(range(40))), make_flight(FB, [])]
    with open(path, "w") as fh:
        write_groundtruth(fh, flights, metadata={"description": 'odd "quoted" {[text]} \\ NaN', "version": "1.0"})
    doc = load_groundtruth(str(path))
    for batch_bytes in (1, 500, 1 << 20):
        index = index_groundtruth(path, batch_bytes=batch_bytes, chunk_bytes=97)  # chunks cut tokens anywhere
        assert index.metadata == doc["metadata"] and not index.truncated
        assert [f.flight_id for f in index.flights] == list(doc["samples"])
        with open(path, "rb", buffering=0) as fh:
            for f in index.flights:
                assert f.metadata == doc["samples"][f.flight_id]["metadata"]
                got = [e for b in f.batches for e in read_batch(fh.fileno(), b).entities]
                want = doc["samples"][f.flight_id]["entities"]
                norm = lambda es: json.dumps(es).replace("NaN", "null")
                assert norm(got) == norm(want)


def test_nan_inside_strings_is_left_alone(tmp_path: Path):
    fid = FA
    ents = [dict(entity(time_ns=T0, frame=0, flight_id=fid, img_name=image_name(T0, fid), object_id="Drone1",
                        bb=(1.0, 2.0, 3.0, 4.0), range_m=None), note="NaN, [not] {json}")]
    path = tmp_path / "gt.json"
    with open(path, "w") as fh:
        write_groundtruth(fh, [(FlightMeta(fid, 1, 64, 64), ents)])
    index = index_groundtruth(path)
    (batch,) = index.flights[0].batches
    assert batch.n_in_strings
    with open(path, "rb", buffering=0) as fh:
        (e,) = read_batch(fh.fileno(), batch).entities
    assert e["note"] == "NaN, [not] {json}" and math.isnan(e["blob"]["range_distance_m"])


def test_split_elements_respects_strings_and_nesting():
    body = b' {"a": "x, y", "b": [1, 2]} ,[3, {"c": ","}], 4 '
    assert [body[a:b] for a, b in split_elements(body)] == [b'{"a": "x, y", "b": [1, 2]}', b'[3, {"c": ","}]', b"4"]


# The bad-ground-truth corpus: each file has one problem; the reason each must produce.
CASES = {
    "truncated": "truncated",
    "wrong_type_time": "time is '1566556046285850341'",
    "wrong_type_frame": "blob.frame is 1.5",
    "wrong_type_box": "not [left, top, width, height]",
    "wrong_type_range": "range_distance_m is 'far'",
    "negative_box": "no positive size",
    "outside_box": "not inside the 2448x2048 image",
    "negative_position_box": "not inside the 2448x2048 image",
    "unknown_class": "unknown class 'Balloon'",
    "duplicate": "duplicate record of (0, Airplane1)",
    "wrong_img_name": "img_name",
    "wrong_flight_id": "differs from its samples key",
    "time_conflict": "differs from frame 0's time",
    "time_order": "does not increase with the frame number",
    "bad_horizon": "is_above_horizon is 2",
    "negative_range": "not a finite distance >= 0",
    "box_without_id": "box without an object id",
    "not_json_record": "not JSON",
    "entity_not_object": "entity is int",
}


def test_corpus_is_complete():
    assert {p.stem for p in CORPUS.glob("*.json")} == set(CASES)


def _corpus_tree(tmp_path: Path, name: str) -> Path:
    root = tmp_path / "raw"
    (root / "part1" / "ImageSets").mkdir(parents=True)
    shutil.copy(CORPUS / f"{name}.json", root / "part1" / GROUNDTRUTH_JSON)
    return root


@pytest.mark.parametrize("name", sorted(CASES))
def test_bad_groundtruth_gives_a_reject_with_its_reason(tmp_path: Path, name: str):
    root = _corpus_tree(tmp_path, name)
    m = ingest(root, tmp_path / "out", partial=False)
    rejects = pq.read_table(tmp_path / "out" / "rejects.parquet").to_pylist()
    assert len(rejects) == 1 and m["rejects"] == 1, rejects
    (r,) = rejects
    assert CASES[name] in r["reason"]
    assert r["part"] == "part1" and r["flight_id"] == FB and r["record"]
    assert m["records_in"] == m["records_out"] + m["rejects"]
    assert m["objects"] >= 1  # the good record next to the bad one is kept


@pytest.mark.parametrize("name", sorted(CASES))
def test_bad_groundtruth_under_strict_is_a_clear_error(tmp_path: Path, name: str):
    root = _corpus_tree(tmp_path, name)
    with pytest.raises(AOTFormatError) as err:
        ingest(root, tmp_path / "out", partial=False, strict=True)
    msg = str(err.value)
    assert msg.startswith(str(root / "part1" / GROUNDTRUTH_JSON)) and f"samples['{FB}'].entities[" in msg
    assert CASES[name] in msg


def test_structural_damage_is_an_error_even_without_strict(tmp_path: Path):
    root = _corpus_tree(tmp_path, "duplicate")
    gt = root / "part1" / GROUNDTRUTH_JSON
    gt.write_text(gt.read_text().replace('"samples": {', '"samples": [', 1))
    with pytest.raises(AOTFormatError, match="'samples' is a list"):
        ingest(root, tmp_path / "out", partial=False)
    gt.write_text((CORPUS / "duplicate.json").read_text()[:150])  # ends inside a flight's metadata
    with pytest.raises(AOTFormatError, match="truncated"):
        ingest(root, tmp_path / "out", partial=False)
