"""The embedded default (params.yaml download.synthetic) as a benchmark: enough flight ids for the flight
bootstrap in val and test, each flight with a useful encounter, frames at the detector's native scale, and AOT's
quirks and class mix still there. Built labels-only (a few seconds): the labels equal the image run's."""

from __future__ import annotations

import json
import math
from collections import Counter, defaultdict
from pathlib import Path

import pyarrow as pa
import pytest

from pipeline.aot import CLASSES, class_from_id
from pipeline.core.params import section
from pipeline.curation.split import assign_splits, split_options
from pipeline.sources.synthetic import generate
from pipeline.sources.synthetic.camera import DEFAULT_HEIGHT, DEFAULT_WIDTH

PARAMS = Path(__file__).resolve().parents[1] / "params.yaml"
GT = "ImageSets/groundtruth.json"
ENC = "ImageSets/valid_encounters_maxRange700_maxGap3_minEncLen30.json"
MIN_EVAL_FLIGHT_IDS = 12     # per val and test split: what the flight bootstrap needs (bench_coverage)
KEEP_EVERY = 5               # subsample's 10 Hz -> 2 Hz (params.yaml subsample.keep_every)



def _encounter_windows(default, part: str) -> dict[str, list[tuple[int, int]]]:
    """flight id -> its valid encounters' (framemin, framemax) in ``part``."""
    windows = defaultdict(list)
    for e in default["encounters"][part]:
        windows[e["flight_id"]].append((e["framemin"], e["framemax"]))
    return windows

@pytest.fixture(scope="module")
def default(tmp_path_factory) -> dict:
    synth = section("download", PARAMS)["synthetic"]
    out = tmp_path_factory.mktemp("default") / "raw"
    generate(out, **{**synth, "images": False, "workers": 1, "progress": False})
    docs = {p: json.loads((out / p / GT).read_text()) for p in synth["parts"]}
    encounters = {p: [json.loads(piece) for piece in (out / p / ENC).read_text().split("\n\n    ") if piece.strip()]
                  for p in synth["parts"]}
    return {"synth": synth, "docs": docs, "encounters": encounters}


def _partial_set(default: dict) -> tuple[pa.Table, pa.Table]:
    """The split's inputs as ingest (partial set) and subsample leave them: frames and objects of the frames inside
    a valid encounter, on the 2 Hz grid."""
    frame_rows, object_rows = set(), []
    for part, doc in default["docs"].items():
        windows = _encounter_windows(default, part)
        for fid, sample in doc["samples"].items():
            for e in sample["entities"]:
                frame = e["blob"]["frame"]
                if frame % KEEP_EVERY or not any(a <= frame <= b for a, b in windows[fid]):
                    continue
                frame_rows.add((part, fid))
                if "id" in e:
                    r = e["blob"].get("range_distance_m")
                    object_rows.append((fid, class_from_id(e["id"]), None if r is None or math.isnan(r) or r < 10 else r))
    frames = pa.table({"part": [p for p, _ in sorted(frame_rows)], "flight_id": [f for _, f in sorted(frame_rows)]})
    objects = pa.table({"flight_id": [o[0] for o in object_rows], "class": [o[1] for o in object_rows],
                        "range_m": pa.array([o[2] for o in object_rows], pa.float64())})
    return frames, objects


def test_the_default_split_puts_at_least_12_flight_ids_in_val_and_in_test(default):
    options = split_options(section("split", PARAMS))
    frames, objects = _partial_set(default)
    _, report = assign_splits(frames, objects, strategy=options.strategy, seed=options.seed,
                              fractions=options.fractions, candidates=options.candidates)
    assert report["flights"]["val"] >= MIN_EVAL_FLIGHT_IDS and report["flights"]["test"] >= MIN_EVAL_FLIGHT_IDS, \
        report["flights"]
    assert sum(report["cross_part_flights"].values()) > 0, "camera-1 re-recordings reach the split"


def test_almost_every_default_flight_has_an_encounter_long_enough_to_learn_from(default):
    ids = {fid for doc in default["docs"].values() for fid in doc["samples"]}
    longest: dict[str, int] = {}
    for records in default["encounters"].values():
        for e in records:
            longest[e["flight_id"]] = max(longest.get(e["flight_id"], 0), e["framecount"])
    assert len(longest) >= 0.9 * len(ids), f"{len(longest)} of {len(ids)} flight ids have a valid encounter"
    lengths = sorted(longest.values())
    assert lengths[0] >= 40, "every flight's longest encounter lasts 4 s or more (8 frames at 2 Hz)"
    assert lengths[len(lengths) // 2] >= 0.6 * default["synth"]["seconds"] * 10, "most fill most of their flight"


def test_the_default_frame_is_the_native_training_input(default):
    synth = default["synth"]
    assert (synth["width"], synth["height"]) == (DEFAULT_WIDTH, DEFAULT_HEIGHT)
    assert max(synth["width"], synth["height"]) == section("train", PARAMS)["input_size"]
    resolutions = {json.dumps(s["metadata"]["resolution"], sort_keys=True)
                   for doc in default["docs"].values() for s in doc["samples"].values()}
    assert resolutions == {json.dumps({"height": DEFAULT_HEIGHT, "width": DEFAULT_WIDTH}, sort_keys=True)}


def test_the_default_keeps_aots_quirks_and_class_mix(default):
    docs = default["docs"]
    ids = {p: set(d["samples"]) for p, d in docs.items()}
    assert ids["part3"] & ids["part1"] and ids["part3"] & ids["part2"] and not ids["part1"] & ids["part2"]
    assert ids["part3"] - ids["part1"] - ids["part2"], "camera 1 also has flights of its own"
    planned, labels, boxes, low, no_key, empty = Counter(), Counter(), Counter(), 0, 0, 0
    for doc in docs.values():
        for sample in doc["samples"].values():
            planned_ids = set()
            frames = [e["blob"]["frame"] for e in sample["entities"]]
            assert min(frames) > 0 and any(b - a > 1 for a, b in zip(frames, frames[1:])), "no frame 0, gaps"
            for e in sample["entities"]:
                if "id" not in e:
                    empty += 1
                    continue
                cls = class_from_id(e["id"])
                labels[cls] += 1
                boxes[tuple(e["bb"][2:])] += 1
                r = e["blob"].get("range_distance_m", "absent")
                no_key += r == "absent"
                if isinstance(r, float) and not math.isnan(r):
                    planned[cls] += 1
                    planned_ids.add(e["id"])
                    low += r < 10
            assert len(planned_ids) <= 1, "AOT: at most one planned object per flight"
    assert set(labels) == set(CLASSES) and any(i.startswith("BIrd") for d in docs.values()
                                               for s in d["samples"].values() for i in (e.get("id", "") for e in s["entities"]))
    assert planned.most_common(1)[0][0] == "Helicopter" and set(planned) == {"Helicopter", "Airplane", "Drone"}
    assert labels["Drone"] == planned["Drone"], "AOT: every drone is planned"
    assert boxes[(6.0, 6.0)] and boxes[(16.0, 16.0)], "placeholder boxes"
    assert low > 0 and no_key > 0 and empty > 0, "glitch runs below 10 m, missing range keys, empty frames"
    unplanned = sum(labels.values()) - sum(planned.values())
    assert 0.15 <= unplanned / sum(labels.values()) <= 0.6, "planned aircraft most, unplanned traffic a good part"


def test_the_default_planned_ranges_spread_over_the_bins_and_stay_mostly_in_view(default):
    """Short flights record slices of longer fly-bys (scene._lead_s): the partial set's planned ranges fill the
    paper's 100 m bins instead of piling up near the closest approach, where an aircraft overflows the frame."""
    w, h = default["synth"]["width"], default["synth"]["height"]
    bins, clipped, n = Counter(), 0, 0
    for part, doc in default["docs"].items():
        windows = _encounter_windows(default, part)
        for fid, sample in doc["samples"].items():
            for e in sample["entities"]:
                r = e["blob"].get("range_distance_m")
                frame = e["blob"]["frame"]
                if (not isinstance(r, float) or math.isnan(r) or not 10 <= r < 700 or frame % KEEP_EVERY
                        or not any(a <= frame <= b for a, b in windows[fid])):
                    continue
                x, y, bw, bh = e["bb"]
                bins[int(r // 100)] += 1
                clipped += x <= 0.5 or y <= 0.5 or x + bw >= w - 0.5 or y + bh >= h - 0.5
                n += 1
    shares = [bins[b] / n for b in range(7)]
    assert n > 1000 and all(s >= 0.03 for s in shares[:5]) and max(shares) <= 0.4, shares
    assert clipped / n <= 0.2, f"{clipped} of {n} planned boxes touch the border"


def test_the_default_partial_set_has_aots_empty_frames(default):
    """AOT.md: inside an encounter, a frame where the planned object has a short label gap and nothing else is
    labelled is selected with no object. The default has such frames on the 2 Hz grid, so every stage carries them."""
    empty, frames = 0, 0
    for part, doc in default["docs"].items():
        windows = _encounter_windows(default, part)
        for fid, sample in doc["samples"].items():
            labelled = defaultdict(int)
            for e in sample["entities"]:
                frame = e["blob"]["frame"]
                if frame % KEEP_EVERY == 0 and any(a <= frame <= b for a, b in windows[fid]):
                    labelled[frame] += "id" in e
            frames += len(labelled)
            empty += sum(1 for n in labelled.values() if n == 0)
    assert 10 <= empty <= 0.05 * frames, (empty, frames)
