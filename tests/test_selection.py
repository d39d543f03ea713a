"""The partial-set selection shared by the s3 and local sources: which image names a ground truth's kept frames
have. Arrow reads the batches as columns; a batch it refuses goes through Python's reader with the same rule."""

from __future__ import annotations

import json

import pytest

from pipeline.aot.encounters import write_encounters
from pipeline.core.errors import AOTFormatError
from pipeline.sources.selection import partial_image_names

FLIGHT, OTHER = "a" * 32, "b" * 32


def name(t: int, flight: str = FLIGHT) -> str:
    return f"{1_600_000_000_000_000_000 + t:019d}{flight}.png"


def entity(frame, img_name, *, flight=FLIGHT, range_m="NaN"):
    e = {"time": 1, "blob": {"frame": frame, "range_distance_m": "RANGE"}, "id": "Airplane1", "bb": [1, 2, 3, 4],
         "labels": {"is_above_horizon": 1}, "flight_id": flight, "img_name": img_name}
    return json.dumps(e).replace('"RANGE"', str(range_m))


def write(tmp_path, entities: list[str], spans=((2, 5),), flight=FLIGHT, batch_entities=None):
    gt = tmp_path / "groundtruth.json"
    body = ",\n".join(entities)
    gt.write_text('{"metadata": {"data_path": "x"}, "samples": {"%s": {"metadata": {"resolution": {"width": 64, '
                  '"height": 48}}, "entities": [%s]}}}' % (flight, body))
    enc = tmp_path / "valid_encounters.json"
    write_encounters(str(enc), [{"flight_id": flight, "framemin": lo, "framemax": hi, "encounter_id": i}
                                for i, (lo, hi) in enumerate(spans)])
    return gt, enc


def test_kept_frames_names_sorted_and_unique(tmp_path):
    ents = [entity(f, name(f)) for f in range(8)] + [entity(3, name(3)), entity(None, name(99))]
    gt, enc = write(tmp_path, ents, spans=((2, 3), (5, 5)))
    assert partial_image_names(gt, enc) == {FLIGHT: [name(2), name(3), name(5)]}


def test_a_batch_arrow_refuses_is_read_record_by_record(tmp_path):
    # a float frame makes Arrow's strict reader refuse the batch; Python's rule skips that record (not an int)
    ents = [entity(2, name(2)), entity(3.0, name(3)), entity(4, name(4)), '{"blob": 5}', '[1, 2]']
    gt, enc = write(tmp_path, ents)
    assert partial_image_names(gt, enc, workers=1) == {FLIGHT: [name(2), name(4)]}


@pytest.mark.parametrize("bad,message", [(name(3, OTHER), "belongs to flight"), ("x.png", "does not match"),
                                         (None, "does not match")])
def test_a_kept_frame_with_a_bad_image_name_is_a_clear_error(tmp_path, bad, message):
    ents = [entity(2, name(2)), entity(3, bad), entity(9, "outside-the-encounter.png")]
    gt, enc = write(tmp_path, ents)
    with pytest.raises(AOTFormatError, match=message) as err:
        partial_image_names(gt, enc)
    assert str(gt) in str(err.value) and f"samples[{FLIGHT}]" in str(err.value)


def test_bad_names_outside_the_partial_set_do_not_matter(tmp_path):
    gt, enc = write(tmp_path, [entity(2, name(2)), entity(9, "x.png"), entity(1, None)])
    assert partial_image_names(gt, enc) == {FLIGHT: [name(2)]}
