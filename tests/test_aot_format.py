"""pipeline.aot: names, keys, classes, the ground-truth writer and the valid-encounters rule and format."""

from __future__ import annotations

import io
import json
import math

import pytest

from pipeline.aot import (
    CLASSES,
    class_from_id,
    image_key,
    image_name,
    imagesets_key,
    parse_image_key,
    parse_image_name,
    sample_key,
    validate_flight_id,
    validate_part,
)
from pipeline.aot.encounters import (
    SEPARATOR,
    LabelRow,
    PartialSelection,
    derive_encounters,
    format_encounters,
    parse_encounters,
    read_encounters,
    rows_from_entities,
    write_encounters,
)
from pipeline.aot.groundtruth import FlightMeta, entity, iter_entities, write_groundtruth
from pipeline.core.errors import AOTFormatError

FLIGHT = "673f29c3e4b4428fa26bc55d812d45d9"
TIME = 1566556046185850341
NAME = f"{TIME}{FLIGHT}.png"


# --- names and keys -----------------------------------------------------------------------------------------

def test_image_name_round_trip():
    assert image_name(TIME, FLIGHT) == NAME
    assert parse_image_name(NAME) == (TIME, FLIGHT)


@pytest.mark.parametrize("bad", [
    f"{TIME // 10}{FLIGHT}.png",          # 18-digit timestamp
    f"{TIME}{FLIGHT.upper()}.png",        # upper-case hex
    f"{TIME}{FLIGHT}.jpg",                # wrong extension
    f"{TIME}{FLIGHT[:-1]}.png",           # 31-character flight id
    f"{TIME}{FLIGHT}.png ",               # trailing space
    "",
])
def test_parse_image_name_refuses_malformed_names(bad):
    with pytest.raises(AOTFormatError) as err:
        parse_image_name(bad, file="groundtruth.json", record="entity 7")
    msg = str(err.value)
    assert msg.startswith("groundtruth.json: entity 7: ")
    assert repr(bad) in msg and "does not match" in msg


def test_parse_image_name_refuses_non_strings():
    with pytest.raises(AOTFormatError, match="image name 42"):
        parse_image_name(42)


def test_image_name_refuses_bad_time_and_id():
    with pytest.raises(AOTFormatError, match="19-digit"):
        image_name(123, FLIGHT)
    with pytest.raises(AOTFormatError, match="19-digit"):
        image_name(float(TIME), FLIGHT)
    with pytest.raises(AOTFormatError, match="32 lowercase hex"):
        image_name(TIME, "xyz")


def test_flight_id_and_part_validation_messages():
    assert validate_flight_id(FLIGHT) == FLIGHT
    with pytest.raises(AOTFormatError) as err:
        validate_flight_id(FLIGHT[:-1] + "g", file="f.json", record="sample 3")
    assert str(err.value) == f"f.json: sample 3: flight id {FLIGHT[:-1] + 'g'!r} is not 32 lowercase hex characters"
    assert validate_part("part12") == "part12"
    for bad in ("part", "Part1", "part1/..", "p1"):
        with pytest.raises(AOTFormatError, match="part<N>"):
            validate_part(bad)


def test_keys_round_trip_and_layout():
    key = image_key("part2", FLIGHT, TIME)
    assert key == f"part2/Images/{FLIGHT}/{NAME}"
    assert parse_image_key(key) == ("part2", FLIGHT, TIME)
    assert imagesets_key("part1", "ImageSets/groundtruth.json") == "part1/ImageSets/groundtruth.json"
    assert sample_key("part1", FLIGHT, 42) == f"part1_{FLIGHT}_000042"
    assert "." not in sample_key("part1", FLIGHT, 42)


@pytest.mark.parametrize("bad", [
    f"part1/Images/{FLIGHT}/../{NAME}",
    f"/part1/Images/{FLIGHT}/{NAME}",
    f"part1/images/{FLIGHT}/{NAME}",
    f"part1/Images/{NAME}",
])
def test_parse_image_key_refuses_malformed_keys(bad):
    with pytest.raises(AOTFormatError, match="is not <part>/Images/<flight_id>/<time><flight_id>.png"):
        parse_image_key(bad, file="manifest.parquet")


def test_parse_image_key_refuses_folder_that_differs_from_the_name():
    other = "0" * 32
    with pytest.raises(AOTFormatError, match="folder flight id differs"):
        parse_image_key(f"part1/Images/{other}/{NAME}")


# --- classes --------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("object_id, cls", [
    ("Airplane1", "Airplane"), ("Airplane2", "Airplane"), ("Helicopter1", "Helicopter"), ("Bird12", "Bird"),
    ("BIrd3", "Bird"), ("Flock1", "Flock"), ("Drone2", "Drone"), ("Airborne7", "Airborne"),
])
def test_class_from_id(object_id, cls):
    assert class_from_id(object_id) == cls
    assert cls in CLASSES


def test_class_from_id_refuses_unknown_classes_and_bad_ids():
    with pytest.raises(AOTFormatError) as err:
        class_from_id("Unicorn1", file="gt.json", record="entity 5")
    msg = str(err.value)
    assert msg.startswith("gt.json: entity 5: ") and "unknown class 'Unicorn'" in msg and "Helicopter" in msg
    for bad in ("Airplane", "1", "Air plane1", "", None):
        with pytest.raises(AOTFormatError, match="is not <Class><number>"):
            class_from_id(bad)


# --- ground truth writer --------------------------------------------------------------------------------------

def test_entity_shapes_and_groundtruth_stream():
    empty = entity(time_ns=TIME, frame=3, flight_id=FLIGHT, img_name=NAME)
    assert list(empty) == ["time", "blob", "flight_id", "img_name"] and empty["blob"] == {"frame": 3}
    planned = entity(time_ns=TIME, frame=3, flight_id=FLIGHT, img_name=NAME, object_id="Airplane1",
                     bb=(1.5, 2.5, 6.0, 6.0), range_m=1366.0, is_above_horizon=-1)
    assert list(planned) == ["time", "blob", "id", "bb", "labels", "flight_id", "img_name"]
    unplanned = entity(time_ns=TIME, frame=3, flight_id=FLIGHT, img_name=NAME, object_id="Bird1", bb=(0, 0, 6, 6))
    no_key = entity(time_ns=TIME, frame=3, flight_id=FLIGHT, img_name=NAME, object_id="Drone1", bb=(0, 0, 6, 6),
                    range_key=False)
    assert "range_distance_m" not in no_key["blob"]
    fh = io.StringIO()
    write_groundtruth(fh, [(FlightMeta(FLIGHT, number_of_frames=1199, width=2448, height=2048),
                            iter([empty, planned, unplanned, no_key]))])
    text = fh.getvalue()
    assert '"range_distance_m": NaN' in text
    doc = json.loads(text)
    meta = doc["samples"][FLIGHT]["metadata"]
    assert meta == {"data_path": f"train/{FLIGHT}/", "fps": 10.0, "number_of_frames": 1199,
                    "resolution": {"height": 2048, "width": 2448}, "duration": 119900.0}
    ents = list(iter_entities(doc))
    assert len(ents) == 4 and math.isnan(ents[2]["blob"]["range_distance_m"])
    assert ents[1]["blob"]["range_distance_m"] == 1366.0


# --- valid encounters -----------------------------------------------------------------------------------------

def _rows(object_id, frames, ranges, flight=FLIGHT, horizon=1):
    return [LabelRow(flight, object_id, TIME + f * 100_000_000, f, r, horizon, f"{TIME + f * 100_000_000}{flight}.png")
            for f, r in zip(frames, ranges)]


def test_derive_encounters_official_rule():
    rows = (
        _rows("Helicopter1", range(10, 50), [300.0 + i for i in range(40)])          # 40 frames -> kept
        + _rows("Helicopter1", range(60, 80), [200.0] * 20)                           # gap > 3, 20 frames -> dropped
        + _rows("Airplane1", [0, 3, 6] + list(range(7, 40)), [100.0] * 36, horizon=-1)  # steps of 3 continue
        + _rows("Airplane1", range(100, 140), [400.0] * 40)                           # min range > 330 -> dropped
        + _rows("Bird1", range(0, 40), [None] * 40)                                   # NaN never counts
        + _rows("Airplane1", range(200, 240), [800.0] * 40)                           # beyond 700 m
    )
    enc = derive_encounters(rows)
    assert [(e["flight_id"], e["framemin"], e["framemax"], e["framecount"]) for e in enc] == [
        (FLIGHT, 0, 39, 36), (FLIGHT, 10, 49, 40)]
    # Ids count every encounter before the length / range filter, sorted by id: Airplane1 first.
    assert [e["encounter_id"] for e in enc] == [0.0, 2.0]
    a, h = enc
    assert a["enc_len_with_gaps"] == 40 and a["is_above_horizon"] == -1.0 and a["min_enc_range"] == 100.0
    assert h["max_enc_range"] == 339.0 and h["median_enc_range"] == 319.5 and h["mean_enc_range"] == 319.5
    assert len(h["img_name"]) == 40 and h["img_name"][0] == f"{TIME + 10 * 100_000_000}{FLIGHT}.png"


def test_rows_from_entities_skips_empty_frames_and_reads_nan_and_missing_ranges():
    ents = [
        entity(time_ns=TIME, frame=1, flight_id=FLIGHT, img_name=NAME),
        entity(time_ns=TIME, frame=1, flight_id=FLIGHT, img_name=NAME, object_id="Bird1", bb=(0, 0, 6, 6)),
        entity(time_ns=TIME, frame=1, flight_id=FLIGHT, img_name=NAME, object_id="Drone1", bb=(0, 0, 6, 6),
               range_key=False),
        entity(time_ns=TIME, frame=1, flight_id=FLIGHT, img_name=NAME, object_id="Airplane1", bb=(0, 0, 6, 6),
               range_m=512, is_above_horizon=0),
    ]
    rows = rows_from_entities(ents)
    assert [(r.object_id, r.range_m, r.is_above_horizon) for r in rows] == [
        ("Bird1", None, 0), ("Drone1", None, 0), ("Airplane1", 512.0, 0)]


def test_encounters_format_round_trip(tmp_path):
    records = derive_encounters(_rows("Helicopter1", range(5, 40), [50.0 + i for i in range(35)])
                                + _rows("Airplane1", range(0, 31), [10.5] * 31, flight="1" * 32))
    text = format_encounters(records)
    # pandas to_json(orient='records', lines=True, indent=4): pretty records joined by the separator.
    assert text.startswith("\n    {\n        \"encounter_id\":") and text.endswith("}\n")
    assert text.count(SEPARATOR) == len(records) - 1
    assert parse_encounters(text) == records
    path = tmp_path / "valid.json"
    write_encounters(str(path), records)
    assert path.read_text() == text and read_encounters(str(path)) == records
    assert format_encounters([]) == "\n" and parse_encounters("\n") == []


@pytest.mark.parametrize("text, problem", [
    ('\n    {"flight_id": "a", "framemin": 1,', "record 0: not JSON"),
    ('\n    [1, 2]\n', "record 0: record is not a JSON object"),
    ('\n    {"flight_id": "a", "framemin": 1, "framemax": 2}' + SEPARATOR + '{"framemin": 1, "framemax": 2}\n',
     "record 1: missing field(s) flight_id"),
    ('\n    {"flight_id": "a", "framemin": 1.5, "framemax": 2}\n', "record 0: framemin is 1.5"),
    ('\n    {"flight_id": "a", "framemin": true, "framemax": 2}\n', "record 0: framemin is True"),
    ('\n    {"flight_id": "a", "framemin": 9, "framemax": 2}\n', "record 0: framemin 9 > framemax 2"),
])
def test_parse_encounters_errors_name_file_record_and_problem(text, problem):
    with pytest.raises(AOTFormatError) as err:
        parse_encounters(text, file="valid.json")
    assert str(err.value).startswith(f"valid.json: {problem}")


def test_partial_selection_merges_spans():
    sel = PartialSelection([{"flight_id": "b", "framemin": 5, "framemax": 9},
                            {"flight_id": "a", "framemin": 0, "framemax": 3},
                            {"flight_id": "a", "framemin": 4, "framemax": 8}])
    assert sel.flights == ["a", "b"] and sel.spans["a"] == [(0, 8)]
    assert sel.keeps("a", 8) and not sel.keeps("a", 9) and sel.keeps("b", 5) and not sel.keeps("c", 5)


def test_encounters_format_is_the_bytes_pandas_writes():
    """pandas to_json(orient='records', lines=True, indent=4) with its default ten decimal places; pandas >= 1.5
    adds one more trailing newline than the 2020 writer of the real file, which is the only difference allowed."""
    pd = pytest.importorskip("pandas")
    rows = ([LabelRow(FLIGHT, "Helicopter1", TIME + f * 10**8, f, 50.0 + f / 3, 1 if f % 3 else -1, f"{f}.png")
             for f in range(5, 40)]
            + [LabelRow("1" * 32, "Airplane1", TIME + f * 10**8, f, 10.5 + f * 1.1, 0, f"{f}.png") for f in range(31)])
    records = derive_encounters(rows)
    ours = format_encounters(records)
    assert any(len(repr(r["mean_enc_range"])) > 14 for r in records), "long decimals, so rounding is tested"
    expected = pd.DataFrame(records).to_json(orient="records", lines=True, indent=4)
    assert ours == expected.rstrip("\n") + "\n"


def test_partial_set_membership_is_one_rule_for_scalars_and_arrays():
    import numpy as np

    from pipeline.aot.encounters import PartialSelection, in_spans, in_spans_mask

    sel = PartialSelection([{"flight_id": "f", "framemin": 3, "framemax": 5}, {"flight_id": "f", "framemin": 6,
                                                                            "framemax": 8},
                            {"flight_id": "f", "framemin": 20, "framemax": 20}])
    assert sel.spans == {"f": [(3, 8), (20, 20)]}
    frames = np.arange(0, 25)
    mask = in_spans_mask(frames, sel.spans["f"])
    assert mask.tolist() == [in_spans(int(f), sel.spans["f"]) for f in frames] == [sel.keeps("f", int(f)) for f in frames]
    assert frames[mask].tolist() == [3, 4, 5, 6, 7, 8, 20] and not sel.keeps("g", 4)
