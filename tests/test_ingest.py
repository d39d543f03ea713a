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
from pipeline.core.errors import AOTFormatError
from tests.stage_cmds import dvc_argv

CORPUS = Path(__file__).parent / "data" / "bad_groundtruth"
T0 = 1566556046185850341
FA, FB = "a" * 32, "0123456789abcdef" * 2


def make_flight(fid: str, frames: list[int], *, t0: int = T0, objects=None, width=2448, height=2048, times=None):
    """A flight of ``frames``; ``objects(frame) -> [(id, range or None, bb)]`` (default: an airplane and a bird);
    ``times(frame) -> ns`` (default: ``t0`` + 100 ms per frame number)."""
    objects = objects or (lambda f: [("Airplane1", 100.0 + f, (10.0 + f, 20.0, 6.0, 6.0)),
                                     ("BIrd2", None, (500.0, 60.0 + f, 8.0, 8.0))] if f % 4 else [])
    ents = []
    for f in frames:
        t = times(f) if times else t0 + f * 100_000_000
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


def assert_accounting(m: dict) -> None:
    assert m["records_in"] == m["entities_read"]
    assert m["records_in"] == m["records_out"] + m["rejects"] + m["not_selected"] + m["not_downloaded"]
    assert m["records_out"] == m["objects"] + m["frame_records"]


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
    assert_accounting(m)
    assert m["rejects"] == 0 and m["not_selected"] == 0 and m["not_downloaded"] == 0


def test_partial_selection_uses_the_encounters(tree: Path, tmp_path: Path):
    m = ingest(tree, tmp_path / "out", partial=True)
    frames = pq.read_table(tmp_path / "out" / "frames.parquet").to_pylist()
    got = {(r["part"], r["flight_id"], r["frame"]) for r in frames}
    assert got == {("part1", FA, f) for f in (4, 5, 6, 8, 9)} | {("part2", FA, f) for f in range(6)}
    assert m["flights_not_selected"] == 1 and m["not_selected"] > 0
    assert_accounting(m)


def test_ranges_hold_the_whole_track_of_the_selected_flights(tree: Path, tmp_path: Path):
    m = ingest(tree, tmp_path / "out", partial=True)
    ranges = pq.read_table(tmp_path / "out" / "ranges.parquet")
    assert ranges.schema.names == ["part", "flight_id", "object_id", "frame", "time_ns", "range_m"]
    rows = ranges.to_pylist()
    # every ranged label of the selected flights (the Airplane), frames outside the encounters (3, 10, 13) included;
    # the unselected flight FB and the unranged bird are not in it
    assert [(r["part"], r["frame"]) for r in rows] == [("part1", f) for f in (3, 5, 6, 9, 10, 13)] + \
        [("part2", f) for f in (1, 2, 3, 5, 6, 7, 9, 10, 11)]
    assert all(r["flight_id"] == FA and r["object_id"] == "Airplane1" and r["range_m"] == 100.0 + r["frame"]
               for r in rows)
    assert m["track_ranges"] == len(rows)
    selected = pq.read_table(tmp_path / "out" / "objects.parquet").to_pylist()
    assert {(r["part"], r["frame"]) for r in selected if r["range_m"] is not None} < \
        {(r["part"], r["frame"]) for r in rows}
    assert_accounting(m)  # a side table: the accounting is untouched


def test_partial_needs_the_encounters_file(tree: Path, tmp_path: Path):
    (tree / "part2" / VALID_ENCOUNTERS_JSON).unlink()
    with pytest.raises(AOTFormatError, match="valid-encounters"):
        ingest(tree, tmp_path / "out", partial=True)


def test_fast_and_exact_paths_batch_sizes_and_workers_give_the_same_bytes(tree: Path, tmp_path: Path):
    ingest(tree, tmp_path / "a", partial=False)
    ingest(tree, tmp_path / "b", partial=False, fast=False, batch_bytes=700)
    ingest(tree, tmp_path / "c", partial=True)
    ingest(tree, tmp_path / "d", partial=True, fast=False, batch_bytes=1)
    ingest(tree, tmp_path / "e", partial=True, workers=1)
    ingest(tree, tmp_path / "f", partial=False, workers=3, batch_bytes=300)  # more flights in flight than workers
    assert digest(tmp_path / "a") == digest(tmp_path / "b") == digest(tmp_path / "f")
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
    assert_accounting(m)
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


# --- the download manifest: only frames whose image was fetched are ingested ------------------------------------

def write_manifest_for(root: Path, drop=lambda part, fid, frame: False) -> Path:
    """A manifest of every image of the tree's ground truths (plus the ImageSets files) except those ``drop``s."""
    from pipeline.aot.layout import image_key
    from pipeline.sources.manifest import write_manifest

    rows, seen = [], set()
    for gt in sorted(root.glob(f"*/{GROUNDTRUTH_JSON}")):
        part = gt.parts[-3]
        rows.append(dict(key=f"{part}/{GROUNDTRUTH_JSON}", size=gt.stat().st_size, path=f"{part}/{GROUNDTRUTH_JSON}",
                         verified=True))
        for fid, flight in load_groundtruth(str(gt))["samples"].items():
            for e in flight["entities"]:
                key = image_key(part, fid, e["time"])
                if key not in seen and not drop(part, fid, e["blob"]["frame"]):
                    seen.add(key)
                    rows.append(dict(key=key, size=1, path=key, verified=True))
    write_manifest(root / "manifest.parquet", rows)
    return root / "manifest.parquet"


def frame_keys(out: Path) -> set[tuple[str, str, int]]:
    return {(r["part"], r["flight_id"], r["frame"]) for r in pq.read_table(out / "frames.parquet").to_pylist()}


def test_a_complete_manifest_changes_nothing(tree: Path, tmp_path: Path):
    manifest = write_manifest_for(tree)
    m = ingest(tree, tmp_path / "a", partial=False, manifest=manifest)
    ingest(tree, tmp_path / "b", partial=False)
    assert digest(tmp_path / "a") == digest(tmp_path / "b")
    assert m["not_downloaded"] == 0 and m["manifest"] and m["flights_not_downloaded"] == 0
    assert_accounting(m)


@pytest.mark.parametrize("fast", [True, False])
def test_frames_whose_image_is_missing_are_not_downloaded_not_rejects(tree: Path, tmp_path: Path, fast: bool):
    missing = {("part1", FA, 5), ("part1", FA, 8), ("part2", FA, 11)}  # 5: objects, 8: an empty frame
    manifest = write_manifest_for(tree, lambda part, fid, f: (part, fid, f) in missing)
    m = ingest(tree, tmp_path / "out", partial=False, manifest=manifest, fast=fast)
    full = ingest(tree, tmp_path / "full", partial=False)
    assert frame_keys(tmp_path / "out") == frame_keys(tmp_path / "full") - missing
    objects = pq.read_table(tmp_path / "out" / "objects.parquet").to_pylist()
    assert not {(r["part"], r["flight_id"], r["frame"]) for r in objects} & missing
    # frame 5: an airplane and a bird; frame 8: one empty-frame record; frame 11: two objects
    assert m["not_downloaded"] == 2 + 1 + 2 and m["rejects"] == 0
    assert m["records_in"] == full["records_in"] and m["objects"] == full["objects"] - 4
    assert_accounting(m)


def test_a_flight_missing_from_the_manifest_is_counted_whole(tree: Path, tmp_path: Path):
    manifest = write_manifest_for(tree, lambda part, fid, f: (part, fid) == ("part1", FB))
    m = ingest(tree, tmp_path / "out", partial=False, manifest=manifest)
    ingest(tree, tmp_path / "exact", partial=False, manifest=manifest, fast=False, workers=1)
    assert digest(tmp_path / "out") == digest(tmp_path / "exact")
    assert not any(k[:2] == ("part1", FB) for k in frame_keys(tmp_path / "out"))
    assert ("part2", FA, 0) in frame_keys(tmp_path / "out")  # the same flight id in another part is its own flight
    n_fb = len(load_groundtruth(str(tree / "part1" / GROUNDTRUTH_JSON))["samples"][FB]["entities"])
    assert m["not_downloaded"] == n_fb and m["flights_not_downloaded"] == 1
    assert_accounting(m)


def test_partial_set_and_manifest_are_counted_apart(tree: Path, tmp_path: Path):
    # The download fetched the partial set's frames but ingest wants everything (partial: false), and vice versa.
    fetched = {("part1", FA, f) for f in (4, 5, 6, 8, 9)} | {("part2", FA, f) for f in range(6)}
    manifest = write_manifest_for(tree, lambda part, fid, f: (part, fid, f) not in fetched)
    m = ingest(tree, tmp_path / "all", partial=False, manifest=manifest)
    assert frame_keys(tmp_path / "all") == fetched and m["not_downloaded"] > 0 and m["not_selected"] == 0
    assert_accounting(m)
    manifest = write_manifest_for(tree, lambda part, fid, f: (part, fid, f) == ("part1", FA, 6))
    m = ingest(tree, tmp_path / "partial", partial=True, manifest=manifest)
    assert frame_keys(tmp_path / "partial") == fetched - {("part1", FA, 6)}
    assert m["not_selected"] > 0 and m["not_downloaded"] == 2  # frame 6: an airplane and a bird
    assert_accounting(m)


def test_a_bad_record_is_a_reject_only_where_its_image_was_downloaded(tmp_path: Path):
    root = _corpus_tree(tmp_path, "outside_box")
    gt = root / "part1" / GROUNDTRUTH_JSON
    (bad,) = [(e["blob"]["frame"]) for e in load_groundtruth(str(gt))["samples"][FB]["entities"]
              if e.get("bb") and e["bb"][0] + e["bb"][2] > 2448]
    manifest = write_manifest_for(root)
    m = ingest(root, tmp_path / "a", partial=False, manifest=manifest)
    assert m["rejects"] == 1 and m["not_downloaded"] == 0
    manifest = write_manifest_for(root, lambda part, fid, f: f == bad)
    m = ingest(root, tmp_path / "b", partial=False, manifest=manifest, strict=True)  # strict: nothing in scope is bad
    assert m["rejects"] == 0 and m["not_downloaded"] >= 1
    assert_accounting(m)


def test_manifest_keys_follow_the_layout(tree: Path, tmp_path: Path):
    from pipeline.curation.downloaded import downloaded_images
    from pipeline.sources.manifest import write_manifest

    t = T0 + 3 * 100_000_000
    good, odd = f"part1/Images/{FA}/{image_name(t, FA)}", f"part1/Images/{FB}/{image_name(t, FA)}"
    path = tmp_path / "m.parquet"
    write_manifest(path, [dict(key=k, size=1, path=k, verified=True)
                          for k in (good, odd, "part1/ImageSets/groundtruth.json")])
    got = downloaded_images(path)
    assert list(got) == [("part1", FA)] and got[("part1", FA)].tolist() == [t]  # folder != file's flight: ignored
    write_manifest(path, [dict(key="part1/ImageSets/groundtruth.json", size=1, path="x", verified=True)])
    with pytest.raises(AOTFormatError, match="no images"):
        ingest(tree, tmp_path / "out", partial=False, manifest=path)


def test_stage_matches_the_manifest_and_writes_the_counts(tree: Path, tmp_path: Path, monkeypatch):
    import yaml

    from stages import ingest as stage

    work = tmp_path / "work"
    (work / "data").mkdir(parents=True)
    shutil.copytree(tree, work / "data" / "raw")
    write_manifest_for(work / "data" / "raw", lambda part, fid, f: (part, fid) == ("part1", FB))
    params = {"ingest": {"partial": False, "strict": False, "box_tolerance_px": 0.0, "batch_mib": 8,
                         "match_manifest": True, "workers": 2}}
    (work / "params.yaml").write_text(yaml.safe_dump(params))
    monkeypatch.chdir(work)
    assert stage.main(dvc_argv("ingest")) == 0
    m = json.loads((work / "data/interim/ingest_metrics.json").read_text())
    assert m["manifest"] and m["flights_not_downloaded"] == 1 and m["not_downloaded"] > 0
    assert_accounting(m)
    params["ingest"]["match_manifest"] = False
    (work / "params.yaml").write_text(yaml.safe_dump(params))
    assert stage.main(dvc_argv("ingest")) == 0
    m = json.loads((work / "data/interim/ingest_metrics.json").read_text())
    assert not m["manifest"] and m["not_downloaded"] == 0


def test_bare_nan_spaced_or_compact_gives_the_same_tables(tmp_path: Path):
    # " NaN" is rewritten to "null" in place; ":NaN" (no room) takes the copying route: same tables either way.
    objects = lambda f: [("Airplane1", None if f % 2 else 50.0 + f, (10.0, 20.0, 6.0, 6.0)),
                         ("Drone3", 30.0, (100.0, 20.0 + f, 6.0, 6.0))]
    tree = write_tree(tmp_path / "raw", {"part1": [make_flight(FA, list(range(9)), objects=objects)]})
    from pipeline.curation.columnar import read_flight

    def fast_path_proves_it() -> bool:
        with open(gt, "rb", buffering=0) as fh:
            (entry,) = index_groundtruth(gt).flights
            return read_flight(fh.fileno(), entry, "part1", 2448, 2048, 0.0, None) is not None

    ingest(tree, tmp_path / "spaced", partial=False)
    gt = tree / "part1" / GROUNDTRUTH_JSON
    text = gt.read_text()
    assert text.count(": NaN") == 4 and fast_path_proves_it()
    gt.write_text(text.replace(": NaN", ":NaN"))
    assert fast_path_proves_it()
    ingest(tree, tmp_path / "compact", partial=False)
    ingest(tree, tmp_path / "exact", partial=False, fast=False)
    assert digest(tmp_path / "spaced") == digest(tmp_path / "compact") == digest(tmp_path / "exact")
    rows = pq.read_table(tmp_path / "spaced" / "objects.parquet").to_pylist()
    assert [r["range_m"] is None for r in rows if r["object_id"] == "Airplane1"] == [bool(f % 2) for f in range(9)]
