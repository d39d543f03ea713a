"""Subsampling keeps exactly the frames on the frame-number grid, and their objects."""

from __future__ import annotations

import pyarrow as pa
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.curation.subsample import subsample
from pipeline.curation.schemas import CURATED_OBJECTS, FRAMES


def tables(flights: dict[str, list[int]]):
    frames, objects = [], []
    for fid, numbers in sorted(flights.items()):
        for f in sorted(set(numbers)):
            n = f % 3
            frames.append(dict(part="part1", flight_id=fid, frame=f, time_ns=10**18 + f, img_name="", width=8,
                               height=8, n_objects=n))
            objects += [dict(part="part1", flight_id=fid, frame=f, time_ns=10**18 + f, object_id=f"Bird{i}",
                             **{"class": "Bird"}, x=1.0, y=1.0, w=1.0, h=1.0, range_m=None, planned=False,
                             is_above_horizon=0, range_m_raw=None) for i in range(n)]
    return pa.Table.from_pylist(frames, schema=FRAMES), pa.Table.from_pylist(objects, schema=CURATED_OBJECTS)


@settings(max_examples=80, deadline=None)
@given(st.dictionaries(st.sampled_from(["a" * 32, "b" * 32, "c" * 32]), st.lists(st.integers(0, 400), max_size=60),
                       min_size=1), st.integers(1, 7), st.data())
def test_keeps_exactly_the_grid_frames(flights, keep_every, data):
    phase = data.draw(st.integers(0, keep_every - 1))
    frames, objects = tables(flights)
    kept, kept_objects = subsample(frames, objects, keep_every=keep_every, phase=phase)
    want = [(r["flight_id"], r["frame"]) for r in frames.to_pylist() if r["frame"] % keep_every == phase]
    assert [(r["flight_id"], r["frame"]) for r in kept.to_pylist()] == want  # order kept, gaps never shift the grid
    assert [(r["flight_id"], r["frame"]) for r in kept_objects.to_pylist()] == \
           [(r["flight_id"], r["frame"]) for r in objects.to_pylist() if r["frame"] % keep_every == phase]


def test_every_fifth_frame_with_a_gap():
    frames, objects = tables({"a" * 32: [3, 4, 5, 6, 7, 8, 9, 10, 11, 14, 15, 16, 20, 21]})
    kept, _ = subsample(frames, objects, keep_every=5)
    assert kept.column("frame").to_pylist() == [5, 10, 15, 20]


def test_bad_grid_is_refused():
    frames, objects = tables({"a" * 32: [0, 1]})
    with pytest.raises(ValueError):
        subsample(frames, objects, keep_every=5, phase=5)


def test_a_dropped_object_lowers_its_frames_count_and_an_emptied_frame_stays():
    frames, objects = tables({"a" * 32: [0, 1, 2, 5, 10]})   # frame 5: 2 objects, frame 10: 1
    keep = [not (r["frame"] == 10 or (r["frame"] == 5 and r["object_id"] == "Bird0")) for r in objects.to_pylist()]
    kept, kept_objects = subsample(frames, objects.filter(pa.array(keep)), keep_every=5)
    assert kept.column("frame").to_pylist() == [0, 5, 10]
    assert kept.column("n_objects").to_pylist() == [0, 1, 0]    # recounted; frame 10 is now an empty frame
    assert kept.schema == frames.schema and kept_objects.num_rows == 1


def test_objects_that_frames_do_not_account_for_are_refused():
    frames, objects = tables({"a" * 32: [5, 10]})
    extra = objects.slice(0, 1)
    with pytest.raises(ValueError, match="frame 5 has 3 objects, ingest counted 2"):
        subsample(frames, pa.concat_tables([objects, extra]), keep_every=5)
    orphan = pa.Table.from_pylist([{**objects.slice(0, 1).to_pylist()[0], "frame": 15}], schema=objects.schema)
    with pytest.raises(ValueError, match="missing from the frames table, e.g. part1/a+ frame 15"):
        subsample(frames, pa.concat_tables([objects, orphan]), keep_every=5)
