"""The synthetic AOT source: the generated tree is the AOT format to the letter, quirks included, and the
images are consistent with the labels (pinhole sizes, boxes from the silhouettes, horizon flags)."""

from __future__ import annotations

import hashlib
import json
import math
import re
from collections import defaultdict
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
import pytest

from pipeline.aot import CLASSES, class_from_id, parse_image_key
from pipeline.aot.groundtruth import ENTITY_KEYS
from pipeline.sources.manifest import read_manifest
from pipeline.sources.synthetic import generate
from pipeline.aot.facts import AOT_HEIGHT_PX as AOT_HEIGHT, AOT_WIDTH_PX as AOT_WIDTH
from pipeline.sources.synthetic.camera import DEFAULT_HEIGHT, DEFAULT_WIDTH, Camera, aot_pitch_fov
from pipeline.sources.synthetic.generate import MARKER
from pipeline.sources.synthetic.scene import SIZE_M, plan_flight

GT = "ImageSets/groundtruth.json"
ENC = "ImageSets/valid_encounters_maxRange700_maxGap3_minEncLen30.json"
PARTS = ["part1", "part2"]
W, H = 192, 160
HFOV, VFOV = aot_pitch_fov(W, H)
TINY = dict(seed=11, parts=PARTS, flights=4, seconds=6.0, width=W, height=H, hfov_deg=HFOV, vfov_deg=VFOV,
            progress=False)
# Labels only at the default camera: many planned boxes of every size, for the geometry checks.
LABELS = dict(seed=5, parts=PARTS, flights=12, seconds=40.0, images=False, workers=1, progress=False)


@pytest.fixture(scope="module")
def tree(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("synth") / "raw"
    generate(out, workers=1, **TINY)
    return out


@pytest.fixture(scope="module")
def labels_tree(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("labels") / "raw"
    generate(out, **LABELS)
    return out


def _files(root: Path) -> dict[str, bytes]:
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def _load(root: Path, part: str) -> dict:
    return json.loads((root / part / GT).read_text())


def _entities(root: Path):
    for part in PARTS:
        for fid, sample in _load(root, part)["samples"].items():
            for e in sample["entities"]:
                yield part, fid, e


def _is_planned(e) -> bool:
    """AOT: planned means the label carries a range (not NaN, key present); the id does not say it."""
    r = e.get("blob", {}).get("range_distance_m")
    return r is not None and not math.isnan(r)


def _is_aircraft(e) -> bool:
    return class_from_id(e["id"]) in ("Airplane", "Helicopter")


def _raise_on_constant(name):
    raise ValueError(f"non-standard JSON constant {name}")


# --- JSON and schema ------------------------------------------------------------------------------------------

def test_groundtruth_parses_with_json_and_strict_parsers_refuse_it(tree):
    for part in PARTS:
        text = (tree / part / GT).read_text()
        assert isinstance(json.loads(text), dict)
        assert '"range_distance_m": NaN' in text
        with pytest.raises(ValueError, match="NaN"):
            json.loads(text, parse_constant=_raise_on_constant)
        orjson = pytest.importorskip("orjson")
        with pytest.raises(orjson.JSONDecodeError):
            orjson.loads(text)


def test_groundtruth_schema_and_names(tree):
    for part in PARTS:
        doc = _load(tree, part)
        assert list(doc) == ["metadata", "samples"] and isinstance(doc["samples"], dict)
        assert set(doc["metadata"]) == {"description", "last_modified", "version"}
        for fid, sample in doc["samples"].items():
            assert re.fullmatch(r"[a-f0-9]{32}", fid)
            assert list(sample) == ["metadata", "entities"]
            meta, ents = sample["metadata"], sample["entities"]
            frames = sorted({e["blob"]["frame"] for e in ents})
            assert meta == {"data_path": f"train/{fid}/", "fps": 10.0, "number_of_frames": len(frames),
                            "resolution": {"height": H, "width": W}, "duration": 100.0 * len(frames)}
            time_of = {}
            for e in ents:
                assert [k for k in ENTITY_KEYS if k in e] == list(e), "keys in the real order, nothing else"
                assert e["flight_id"] == fid and isinstance(e["time"], int)
                assert e["img_name"] == f"{e['time']:019d}{fid}.png"
                assert time_of.setdefault(e["blob"]["frame"], e["time"]) == e["time"], "one time per frame"
                if "id" in e:
                    assert set(e) == set(ENTITY_KEYS)
                    assert class_from_id(e["id"]) in CLASSES
                    assert len(e["bb"]) == 4 and all(isinstance(v, float) for v in e["bb"])
                    assert e["labels"]["is_above_horizon"] in (-1, 0, 1)
                else:  # an empty frame: no id, no box, no labels, no range
                    assert list(e) == ["time", "blob", "flight_id", "img_name"] and list(e["blob"]) == ["frame"]
            times = [time_of[f] for f in frames]
            assert times == sorted(times) and len(set(times)) == len(times)
            assert frames[0] > 0, "frame numbers do not start at 0"


def test_label_quirks_of_the_real_data(tree):
    ids, planned_ranges, unplanned_ranges, missing_key, empty, gaps = set(), [], [], 0, 0, 0
    unplanned_ids = set()
    for part in PARTS:
        for sample in _load(tree, part)["samples"].values():
            planned_ids = set()
            frames = sorted({e["blob"]["frame"] for e in sample["entities"]})
            gaps += sum(b - a > 1 for a, b in zip(frames, frames[1:]))
            for e in sample["entities"]:
                if "id" not in e:
                    empty += 1
                    continue
                ids.add(e["id"])
                if "range_distance_m" not in e["blob"]:
                    missing_key += 1
                    unplanned_ids.add(e["id"])
                    continue
                r = e["blob"]["range_distance_m"]
                (planned_ranges if _is_planned(e) else unplanned_ranges).append(r)
                (planned_ids if _is_planned(e) else unplanned_ids).add(e["id"])
            assert len(planned_ids) <= 1, f"AOT: at most one planned object per flight, got {sorted(planned_ids)}"
    assert {"Airplane1", "Helicopter1"} <= ids and any(i.startswith("BIrd") for i in ids)
    assert unplanned_ranges and planned_ranges
    assert "Airplane1" in unplanned_ids, "planned is not tied to the name (the showcase's unplanned Airplane1)"
    assert not any(i.startswith("Drone") for i in unplanned_ids), "AOT: every drone is planned"
    assert missing_key > 0 and empty > 0 and gaps > 0
    assert any(r < 10 for r in planned_ranges), "bogus planned ranges below 10 m"
    assert max(planned_ranges) > 100
    fids = [set(_load(tree, p)["samples"]) for p in PARTS]
    assert not fids[0] & fids[1], "camera-0 parts share no flight id (as in AOT)"


def test_many_plans_cover_every_class_with_at_most_one_planned_object_per_flight():
    cam = Camera()
    plans = [plan_flight(3, "part1", i, 20.0, cam, "0" * 32) for i in range(120)]
    ids = {o.object_id for p in plans for o in p.objects}
    assert {class_from_id(i) for i in ids} == set(CLASSES)
    planned = [[o for o in p.objects if o.planned] for p in plans]
    assert all(len(objs) <= 1 for objs in planned) and any(not objs for objs in planned)   # AOT.md
    assert all(objs[0].object_id == f"{objs[0].cls}1" for objs in planned if objs)
    assert {objs[0].cls for objs in planned if objs} == {"Airplane", "Helicopter", "Drone"}
    assert all(o.planned for p in plans for o in p.objects if o.cls == "Drone"), "AOT: every drone is planned"
    # ids are per class and camera: an unplanned Airplane1 beside a planned helicopter, Airplane2 beside a planned
    # airplane, never a second helicopter (helicopters are only ever the planned object)
    unplanned = {o.object_id for p in plans for o in p.objects if not o.planned}
    assert {"Airplane1", "Airplane2"} <= unplanned and "Helicopter2" not in ids
    for p in plans:
        taken = [o.object_id for o in p.objects]
        assert len(taken) == len(set(taken)), taken


def test_tiny_objects_get_fixed_6x6_boxes(labels_tree):
    boxes = [e["bb"] for _, _, e in _entities(labels_tree) if "bb" in e]
    assert any(b[2:] == [6.0, 6.0] for b in boxes)
    assert not any(b[2] < 6 and b[3] < 6 for b in boxes), "nothing smaller than the fixed tiny box"


# --- valid encounters, re-derived independently -----------------------------------------------------------

def _official_encounters(gt_path: Path) -> list[dict]:
    """The starter kit's algorithm written again with pandas (sort, diff, cumsum, groupby)."""
    rows = []
    for fid, sample in json.loads(gt_path.read_text())["samples"].items():
        for e in sample["entities"]:
            if "id" in e:
                rows.append({"flight_id": fid, "id": e["id"], "time": e["time"], "frame": e["blob"]["frame"],
                             "range_distance_m": e["blob"].get("range_distance_m", np.nan),
                             "is_above_horizon": e["labels"]["is_above_horizon"], "img_name": e["img_name"]})
    df = pd.DataFrame(rows)
    df = df[df["range_distance_m"] <= 700].sort_values(["flight_id", "id", "time", "frame"]).reset_index(drop=True)
    step = df["frame"].diff()
    switch = (step > 3) | (step < 0) | (df["flight_id"] != df["flight_id"].shift()) | (df["id"] != df["id"].shift())
    df["encounter_id"] = switch.cumsum() - 1
    out = []
    for enc_id, g in df.groupby("encounter_id", sort=True):
        if len(g) < 30 or g["range_distance_m"].min() > 330:
            continue
        out.append({"encounter_id": float(enc_id), "flight_id": g["flight_id"].iloc[0],
                    "framemin": int(g["frame"].min()), "framemax": int(g["frame"].max()), "framecount": len(g),
                    "enc_len_with_gaps": int(g["frame"].max() - g["frame"].min() + 1),
                    "is_above_horizon": float(g["is_above_horizon"].mean()),
                    "min_enc_range": float(g["range_distance_m"].min()),
                    "max_enc_range": float(g["range_distance_m"].max()),
                    "median_enc_range": float(g["range_distance_m"].median()),
                    "mean_enc_range": float(g["range_distance_m"].mean()), "img_name": list(g["img_name"])})
    return out


@pytest.mark.parametrize("which", ["tree", "labels_tree"])
def test_valid_encounters_match_an_independent_derivation(which, request):
    root = request.getfixturevalue(which)
    total = 0
    for part in PARTS:
        text = (root / part / ENC).read_text()
        written = [json.loads(piece) for piece in text.split("\n\n    ") if piece.strip()]
        expected = _official_encounters(root / part / GT)
        assert len(written) == len(expected)
        for got, want in zip(written, expected):
            assert list(got) == list(want)
            for k, v in want.items():
                assert got[k] == (pytest.approx(v, rel=1e-9) if isinstance(v, float) else v), k
        total += len(written)
    assert total > 0


def test_most_flights_have_an_encounter(labels_tree):
    flights = with_enc = 0
    for part in PARTS:
        flights += len(_load(labels_tree, part)["samples"])
        with_enc += len({json.loads(p)["flight_id"] for p in (labels_tree / part / ENC).read_text().split("\n\n    ")
                         if p.strip()})
    assert with_enc >= 0.6 * flights


# --- determinism, manifest, modes ---------------------------------------------------------------------------

def test_same_seed_same_bytes_and_other_seed_other_bytes(tree, tmp_path):
    generate(tmp_path / "again", workers=2, **TINY)  # in parallel: the bytes must not depend on workers
    assert _files(tmp_path / "again") == _files(tree)
    generate(tmp_path / "other", workers=1, **{**TINY, "seed": 12})
    other = _files(tmp_path / "other")
    for part in PARTS:
        assert other[f"{part}/{GT}"] != _files(tree)[f"{part}/{GT}"]
    assert not set(other) & {k for k in _files(tree) if k.endswith(".png")}, "other flights, other frame names"


def test_manifest_lists_every_file_with_its_md5(tree):
    table = read_manifest(tree / "manifest.parquet").to_pylist()
    files = {k: v for k, v in _files(tree).items() if k not in ("manifest.parquet", MARKER)}
    assert [r["key"] for r in table] == sorted(files)
    for r in table:
        data = files[r["key"]]
        assert r["path"] == r["key"] and r["size"] == len(data) and r["md5"] == hashlib.md5(data).hexdigest()
        assert r["etag"] is None and r["verified"] is True
        if r["key"].endswith(".png"):
            parse_image_key(r["key"])


def test_labels_only_writes_the_same_ground_truth_without_images(tree, tmp_path):
    generate(tmp_path / "labels", workers=1, **{**TINY, "images": False})
    got, want = _files(tmp_path / "labels"), _files(tree)
    for part in PARTS:
        assert got[f"{part}/{GT}"] == want[f"{part}/{GT}"] and got[f"{part}/{ENC}"] == want[f"{part}/{ENC}"]
    assert not any(k.endswith(".png") for k in got)
    assert [r["key"] for r in read_manifest(tmp_path / "labels" / "manifest.parquet").to_pylist()] == sorted(
        f"{p}/{f}" for p in PARTS for f in (GT, ENC))


def test_regenerating_replaces_a_synthetic_tree_and_refuses_other_folders(tmp_path):
    out = tmp_path / "raw"
    generate(out, workers=1, **{**TINY, "flights": 4, "seconds": 2.0, "images": True})
    generate(out, workers=1, **{**TINY, "flights": 2, "seconds": 2.0, "parts": ["part1", "part2"]})
    keys = {r["key"] for r in read_manifest(out / "manifest.parquet").to_pylist()}
    assert {k for k in _files(out) if k not in ("manifest.parquet", MARKER)} == keys, "no stale frames left"
    foreign = tmp_path / "real"
    foreign.mkdir()
    (foreign / "part1").mkdir()
    with pytest.raises(FileExistsError, match="refusing to overwrite"):
        generate(foreign, workers=1, **TINY)
    assert (foreign / "part1").is_dir()


def test_bad_arguments_are_clear_errors(tmp_path):
    with pytest.raises(ValueError, match="at least one flight per part"):
        generate(tmp_path / "a", **{**TINY, "flights": 1})
    with pytest.raises(ValueError, match="part<N>"):
        generate(tmp_path / "a", **{**TINY, "parts": ["part1", "bogus"]})
    with pytest.raises(ValueError, match="listed twice"):
        generate(tmp_path / "a", **{**TINY, "parts": ["part1", "part1"]})
    with pytest.raises(ValueError, match="width and height"):
        generate(tmp_path / "a", **{**TINY, "width": 8})


# --- images and geometry ----------------------------------------------------------------------------------

def test_images_decode_to_the_declared_size_single_channel(tree):
    by_frame = defaultdict(set)
    for part, fid, e in _entities(tree):
        by_frame[(part, fid)].add(e["img_name"])
    pngs = sorted(tree.rglob("*.png"))
    assert {(p.parts[-4], p.parts[-2], p.name) for p in pngs} == {
        (part, fid, name) for (part, fid), names in by_frame.items() for name in names}, "one image per frame"
    for p in pngs[::7]:
        data = p.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and data[24] == 8 and data[25] == 0, "8-bit grayscale PNG"
        img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
        assert img.dtype == np.uint8 and img.shape == (H, W)
        assert img.std() > 0.5, "noise and texture, not a flat frame"


@pytest.mark.parametrize("which, width, height", [("tree", W, H), ("labels_tree", DEFAULT_WIDTH, DEFAULT_HEIGHT)])
def test_boxes_lie_inside_the_image(which, width, height, request):
    n = 0
    for _, _, e in _entities(request.getfixturevalue(which)):
        if "bb" in e:
            x, y, w, h = e["bb"]
            assert x >= 0 and y >= 0 and w > 0 and h > 0
            assert x + w <= width and y + h <= height  # exactly: ingest's default tolerance is 0 px
            n += 1
    assert n > 100


def test_boxes_frame_the_drawn_objects(tree):
    """Inside a box the object darkens or brightens the frame; the box is tight around it."""
    checked = 0
    for part, fid, e in _entities(tree):
        if not _is_planned(e) or min(e["bb"][2:]) < 12:
            continue
        img = cv2.imread(str(tree / part / "Images" / fid / e["img_name"]), cv2.IMREAD_UNCHANGED).astype(float)
        x, y, w, h = e["bb"]
        inner = img[int(y) + 1: int(y + h) - 1, int(x) + 1: int(x + w) - 1]
        ring = np.concatenate([img[max(0, int(y) - 3): int(y), int(x): int(x + w)].ravel(),
                               img[int(y + h) + 1: int(y + h) + 4, int(x): int(x + w)].ravel()])
        if ring.size < 10:
            continue
        assert abs(np.percentile(inner, 5) - np.median(ring)) > 10 or abs(np.percentile(inner, 95) - np.median(ring)) > 10
        checked += 1
    assert checked > 20


def test_apparent_size_times_range_is_constant_per_planned_object(labels_tree):
    """Pinhole: width = k / range. Unclipped, un-bogus planned boxes keep w x r constant per object, within the
    rasterisation's tolerance (sub-pixel coverage edges, about 1.5 px on thin parts of small silhouettes)."""
    per_object = defaultdict(list)
    for part, fid, e in _entities(labels_tree):
        r = e.get("blob", {}).get("range_distance_m")
        if not _is_planned(e) or not _is_aircraft(e) or r < 10 or r >= 1000:
            continue  # glitch runs: below 10 m and ~1.2 km
        x, y, w, h = e["bb"]
        if x <= 0.5 or y <= 0.5 or x + w >= DEFAULT_WIDTH - 0.5 or y + h >= DEFAULT_HEIGHT - 0.5:
            continue  # clipped at the border
        if (w, h) in ((6.0, 6.0), (16.0, 16.0)):
            continue  # a placeholder box: not the drawn size
        per_object[(part, fid, e["id"])].append((w, h, r))
    assert len(per_object) >= 8
    spans = []
    for obj, rows in per_object.items():
        a = np.asarray(rows)
        for j in (0, 1):
            k = np.median(a[:, j] * a[:, 2])
            assert np.all(np.abs(a[:, j] - k / a[:, 2]) <= 2.0 + 0.01 * a[:, j]), obj
        spans.append(a[:, 0].max() / a[:, 0].min())
    assert max(spans) > 3, "sizes vary a lot along the encounters, the product does not"


def test_default_camera_is_aot_pitch_and_keeps_700m_aircraft_detectable():
    cam = Camera()
    assert cam.width == DEFAULT_WIDTH and abs(1000 / cam.fx - 0.48) < 0.02  # mrad per pixel
    assert abs(1000 / cam.fy - 0.48) < 0.02, "square pixels"
    smallest = min(n * (1 - s) for c, (n, s) in SIZE_M.items() if c in ("Airplane", "Helicopter"))
    assert cam.pixels(smallest, 700.0) >= 10, "at native scale (the frame is the training input)"


def test_default_frame_is_the_training_input_at_native_scale_with_aots_aspect():
    """The letterbox to train.input_size leaves the default frame as it is: birds of 4-6 px stay 4-6 px."""
    from models.data import resize_ratios
    from pipeline.core.params import section

    params = Path(__file__).resolve().parents[1] / "params.yaml"
    size = section("train", params)["input_size"]
    assert (DEFAULT_WIDTH, DEFAULT_HEIGHT) == (320, 268)
    assert resize_ratios((DEFAULT_WIDTH, DEFAULT_HEIGHT), size, "letterbox") == (1.0, 1.0)
    assert max(DEFAULT_WIDTH, DEFAULT_HEIGHT) == size
    assert abs(DEFAULT_WIDTH / DEFAULT_HEIGHT - AOT_WIDTH / AOT_HEIGHT) < 0.005


def test_700m_planned_boxes_are_at_least_10px(labels_tree):
    widths = [e["bb"][2] for _, _, e in _entities(labels_tree)
              if _is_planned(e) and _is_aircraft(e) and 650 <= e["blob"]["range_distance_m"] <= 750]
    assert widths and min(widths) >= 16


def test_is_above_horizon_agrees_with_the_horizon_line(tree):
    seen = set()
    for part in PARTS:
        doc = _load(tree, part)
        counts = defaultdict(int)
        for i, fid in enumerate(doc["samples"]):
            plan = plan_flight(TINY["seed"], part, i, TINY["seconds"], Camera(W, H, HFOV, VFOV), fid)
            for e in doc["samples"][fid]["entities"]:
                if "bb" not in e:
                    continue
                flag = e["labels"]["is_above_horizon"]
                seen.add(flag)
                counts[flag] += 1
                if plan.horizon is None:
                    assert flag == 1
                    continue
                x, y, w, h = e["bb"]
                line = plan.horizon.y_at(x + w / 2, plan.seconds(e["blob"]["frame"]))
                assert (flag == 1) == (y + h <= line) and (flag == -1) == (y >= line)
    assert 1 in seen and len(seen) >= 2


# --- CLI and stage --------------------------------------------------------------------------------------------

def test_cli_synth_writes_a_tree_and_reports_bad_input_in_one_line(tmp_path, capsys):
    from pipeline.cli import main

    out = tmp_path / "cli"
    argv = ["synth", "--out", str(out), "--seed", "3", "--flights", "3", "--seconds", "1", "--width", "64",
            "--height", "48", "--workers", "1", "--no-progress"]
    assert main(argv) == 0
    doc = json.loads((out / "part2" / GT).read_text())
    assert next(iter(doc["samples"].values()))["metadata"]["resolution"] == {"height": 48, "width": 64}
    assert (out / "manifest.parquet").is_file() and list((out / "part1" / "Images").iterdir())
    assert (out / "part3" / GT).is_file()  # the default parts: part1-3
    assert main(["synth", "--out", str(tmp_path / "x"), "--seed", "3", "--flights", "2", "--seconds", "1",
                 "--parts", "part1,nope", "--labels-only"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "'nope'" in err[0]


def test_download_stage_runs_the_synthetic_source_and_names_unknown_sources(tmp_path):
    from stages.download import run

    params = {"source": "synthetic", "out": str(tmp_path / "raw"),
              "synthetic": {"seed": 1, "parts": ["part1", "part2"], "flights": 2, "seconds": 1.0, "images": False,
                            "width": 64, "height": 48, "hfov_deg": 2.0, "vfov_deg": 1.5, "workers": 1}}
    run(params)
    assert (tmp_path / "raw" / "manifest.parquet").is_file()
    with pytest.raises(ValueError, match="'ftp'"):
        run({**params, "source": "ftp"})


def test_params_yaml_synthetic_section_matches_generate():
    import inspect

    from pipeline.core.params import section

    synth = section("download", Path(__file__).resolve().parents[1] / "params.yaml")["synthetic"]
    signature = inspect.signature(generate).parameters
    accepted = set(signature) - {"out", "progress"}
    assert set(synth) == accepted
    defaults = {k: v.default for k, v in signature.items() if v.default is not inspect.Parameter.empty}
    for key in ("width", "height", "hfov_deg", "vfov_deg", "workers", "images"):
        assert synth[key] == defaults[key], key
    assert synth["parts"] == list(defaults["parts"])
    assert (synth["hfov_deg"], synth["vfov_deg"]) == aot_pitch_fov(synth["width"], synth["height"])


# --- cameras, glitch runs, placeholder boxes -------------------------------------------------------------------

CAMERAS = dict(seed=5, parts=["part1", "part2", "part3"], flights=12, seconds=40.0, images=False, workers=1,
               progress=False)


@pytest.fixture(scope="module")
def camera_tree(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("cameras") / "raw"
    generate(out, **CAMERAS)
    return out


def _by_frame(doc: dict, fid: str) -> dict[int, list[dict]]:
    out = defaultdict(list)
    for e in doc["samples"][fid]["entities"]:
        out[e["blob"]["frame"]].append(e)
    return out


def test_part3_is_camera_1_and_re_records_camera_0_flights(camera_tree):
    docs = {p: _load(camera_tree, p) for p in CAMERAS["parts"]}
    ids = {p: set(d["samples"]) for p, d in docs.items()}
    assert not ids["part1"] & ids["part2"]
    shared = (ids["part3"] & ids["part1"]) | (ids["part3"] & ids["part2"])
    assert ids["part3"] & ids["part1"] and ids["part3"] & ids["part2"] and shared != ids["part3"]
    assert "camera 1" in docs["part3"]["metadata"]["description"]
    compared = offsets = 0
    for fid in sorted(shared):
        src = "part1" if fid in ids["part1"] else "part2"
        a, b = _by_frame(docs[src], fid), _by_frame(docs["part3"], fid)
        assert set(a) == set(b)  # the same frame numbers ...
        for frame in a:
            ta, tb = a[frame][0]["time"], b[frame][0]["time"]
            assert 5_000_000 <= abs(tb - ta) <= 100_000_000  # ... not synchronised: tens of ms apart
            offsets += 1
            ra = {e["id"]: e["blob"].get("range_distance_m") for e in a[frame] if _is_planned(e)}
            rb = {e["id"]: e["blob"].get("range_distance_m") for e in b[frame] if _is_planned(e)}
            for oid in ra.keys() & rb.keys():
                if min(ra[oid], rb[oid]) >= 10 and max(ra[oid], rb[oid]) < 1000:  # outside glitch runs
                    assert abs(ra[oid] - rb[oid]) <= 1.0
                    compared += 1
    assert compared > 50 and offsets > 100


def test_camera_1_has_its_own_view_and_unplanned_ids(camera_tree):
    docs = {p: _load(camera_tree, p) for p in CAMERAS["parts"]}
    other_box = missing = same_unplanned = unplanned = 0
    for fid in sorted(set(docs["part3"]["samples"]) & (set(docs["part1"]["samples"]) | set(docs["part2"]["samples"]))):
        src = "part1" if fid in docs["part1"]["samples"] else "part2"
        a, b = _by_frame(docs[src], fid), _by_frame(docs["part3"], fid)
        for frame in a:
            boxes_a = {e["id"]: e["bb"] for e in a[frame] if _is_planned(e)}
            boxes_b = {e["id"]: e["bb"] for e in b[frame] if _is_planned(e)}
            missing += len(boxes_a.keys() - boxes_b.keys())  # often out of camera 1's frame
            other_box += sum(boxes_a[k] != boxes_b[k] for k in boxes_a.keys() & boxes_b.keys())
            un_a = {(e["id"], tuple(e["bb"])) for e in a[frame] if "id" in e and not _is_planned(e)}
            un_b = {(e["id"], tuple(e["bb"])) for e in b[frame] if "id" in e and not _is_planned(e)}
            same_unplanned += len(un_a & un_b)
            unplanned += len(un_a | un_b)
    assert missing > 0 and other_box > 0
    assert unplanned > 0 and same_unplanned == 0  # numbered and placed per camera


def test_bogus_ranges_below_10_m_sit_inside_glitch_runs(camera_tree):
    """Every planned range below 10 m lies in a run of 20+ range steps faster than 300 m/s (AOT.md)."""
    lows = in_runs = 0
    for part in CAMERAS["parts"]:
        for fid, sample in _load(camera_tree, part)["samples"].items():
            series = defaultdict(list)
            for e in sample["entities"]:
                r = e.get("blob", {}).get("range_distance_m")
                if _is_planned(e) and r is not None:
                    series[e["id"]].append((e["time"], r))
            for rows in series.values():
                rows.sort()
                t = np.array([r[0] for r in rows]) / 1e9
                r = np.array([r[1] for r in rows])
                fast = np.flatnonzero(np.abs(np.diff(r)) > 300 * np.diff(t)) + 1
                for i in np.flatnonzero(r < 10):
                    lows += 1
                    near = fast[np.abs(t[fast] - t[i]) <= 10.0]
                    in_runs += len(near) >= 20
    assert lows > 0 and in_runs == lows


def test_placeholder_boxes_grow_with_range(camera_tree):
    near = far = near_ph = far_ph = 0
    for part in CAMERAS["parts"]:
        for sample in _load(camera_tree, part)["samples"].values():
            for e in sample["entities"]:
                r = e.get("blob", {}).get("range_distance_m")
                if not _is_planned(e) or not _is_aircraft(e) or r < 10 or r >= 1100:
                    continue
                ph = tuple(e["bb"][2:]) in ((6.0, 6.0), (16.0, 16.0))
                if r < 300:
                    near, near_ph = near + 1, near_ph + ph
                elif r >= 700:
                    far, far_ph = far + 1, far_ph + ph
    assert near and far and near_ph / near < far_ph / far


# --- the labels-only fast path (boxes.py) ---------------------------------------------------------------------
def _slow_items(plan):
    """Per frame, what the image run's labels read: object, true range, tight box, centroid of tiny boxes."""
    from pipeline.sources.synthetic.frames import iter_frames
    from pipeline.sources.synthetic.raster import centroid, tight_box

    out = []
    for state in iter_frames(plan):
        row = []
        for d in state.drawn:
            box = tight_box(d.patch, plan.camera.width, plan.camera.height)
            row.append((d.obj.object_id, d.range_m, box, centroid(d.patch) if max(box[2:]) < 6 else None))
        out.append(row)
    return out


def _fast_items(plan):
    from pipeline.sources.synthetic.boxes import flight_items

    return [[(obj.object_id, r, box, centre() if max(box[2:]) < 6 else None) for obj, r, box, centre in row]
            for row in flight_items(plan)]


@pytest.mark.parametrize("width, height, index", [(512, 432, 0), (512, 432, 3), (64, 48, 1), (1024, 864, 2)])
def test_labels_only_boxes_equal_the_image_runs_bit_for_bit(width, height, index):
    """Batched tiles, edge strips (clipped and big patches) and dots: every float equal, frame by frame."""
    hfov, vfov = aot_pitch_fov(width, height)
    cam = Camera(width=width, height=height, hfov_deg=hfov, vfov_deg=vfov)
    for part in ("part1", "part2"):
        plan = plan_flight(3, part, index, 30.0, cam, f"{index:032x}")
        assert _fast_items(plan) == _slow_items(plan)


def test_groundtruth_writer_gives_the_same_bytes_for_encoded_entities():
    import io

    from pipeline.aot.groundtruth import FILE_METADATA, FlightMeta, entity, write_groundtruth

    flights = [(FlightMeta("a" * 32, 2, 64, 48), [entity(time_ns=1, frame=1, flight_id="a" * 32, img_name="x.png"),
                                                  entity(time_ns=2, frame=2, flight_id="a" * 32, img_name="y.png",
                                                         object_id="Bird1", bb=(1.0, 2.0, 3.0, 4.0), range_m=None)]),
               (FlightMeta("b" * 32, 0, 64, 48), [])]
    want, got = io.StringIO(), io.StringIO()
    write_groundtruth(want, flights, FILE_METADATA)
    write_groundtruth(got, [(m, json.dumps(e)) for m, e in flights], FILE_METADATA)
    assert got.getvalue() == want.getvalue()
