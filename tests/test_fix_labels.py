"""Label rules: the paper's range fix (property-tested) and the two flags."""

from __future__ import annotations

import math

import numpy as np
import polars as pl
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.curation.rules import FixLabelsOptions, apply_rules, counts_by_rule, fix_labels_options, fmt
from pipeline.core.errors import AOTFormatError
from pipeline.core.params import ParamsError, project_section
from pipeline.curation.schemas import FRAMES, OBJECTS

FID = "c" * 32
PARAMS = dict(min_range_m=10.0, max_range_rate_mps=100.0, range_noise_m=5.0, clip_margin_px=0.5)


def tables(rows: list[dict], width: int = 640, height: int = 512) -> tuple[pa.Table, pa.Table]:
    objects = pa.Table.from_pylist([{"part": "part1", "flight_id": FID, "time_ns": 10**18 + r["frame"] * 10**8,
                                     **({"time_ns": r.pop("time_ns")} if "time_ns" in r else {}),
                                     "class": r["object_id"].rstrip("0123456789"), "planned": r["range_m"] is not None,
                                     "is_above_horizon": 0, **r} for r in rows], schema=OBJECTS)
    frames_ = sorted({r["frame"] for r in rows})
    frames = pa.Table.from_pylist([{"part": "part1", "flight_id": FID, "frame": f, "time_ns": 10**18 + f * 10**8,
                                    "img_name": "", "width": width, "height": height, "n_objects": 0} for f in frames_],
                                  schema=FRAMES)
    return objects, frames


ranges = st.one_of(st.none(), st.floats(0.0, 30.0), st.floats(0.0, 2000.0))


@st.composite
def objects_rows(draw):
    rows = []
    for frame in range(draw(st.integers(0, 12))):
        for oid in draw(st.lists(st.sampled_from(["Airplane1", "Helicopter1", "Bird2"]), unique=True, max_size=3)):
            rows.append(dict(frame=frame, object_id=oid, range_m=draw(ranges),
                             x=draw(st.floats(1.0, 600.0)), y=draw(st.floats(1.0, 480.0)), w=6.0, h=6.0))
    return rows


@settings(max_examples=60, deadline=None)
@given(objects_rows(), st.floats(1.0, 50.0))
def test_short_ranges_are_stripped_with_one_audit_row_and_nothing_else_changes(rows, threshold):
    objects, frames = tables(rows)
    fixed, audit = apply_rules(objects, frames, **{**PARAMS, "min_range_m": threshold})
    before, after = objects.to_pylist(), fixed.to_pylist()
    assert len(before) == len(after)
    fixes = [a for a in audit.to_pylist() if a["action"] == "fixed"]
    for b, a in zip(before, after):
        short = b["range_m"] is not None and b["range_m"] < threshold
        assert a["range_m_raw"] == b["range_m"]
        assert a["range_m"] == (None if short else b["range_m"])
        assert a["placeholder_box"] == (b["w"] == b["h"] == 6.0)
        assert {k: v for k, v in a.items() if k not in ("range_m", "range_m_raw", "placeholder_box")} == \
               {k: v for k, v in b.items() if k != "range_m"}  # box, class and all else untouched
        mine = [f for f in fixes if (f["frame"], f["object_id"]) == (b["frame"], b["object_id"])]
        assert len(mine) == (1 if short else 0)
        if short:
            assert mine[0]["rule"] == "range_below_min" and mine[0]["before"] == fmt(b["range_m"])
            assert mine[0]["after"] == "null" and mine[0]["class"] == b["class"]
    assert all(a["action"] == "flagged" for a in audit.to_pylist() if a["rule"] != "range_below_min")


def test_range_jump_is_flagged_from_time_deltas_and_changes_nothing():
    rows = [dict(frame=f, object_id="Helicopter1", range_m=r, x=100.0, y=100.0, w=6.0, h=6.0)
            for f, r in [(0, 500.0), (1, 510.0), (2, 560.0), (12, 700.0), (13, None), (14, 702.0)]]
    objects, frames = tables(rows)
    fixed, audit = apply_rules(objects, frames, **PARAMS)
    jumps = [a for a in audit.to_pylist() if a["rule"] == "range_jump"]
    # 500->510 in 0.1 s: 10 m <= 100*0.1+5 = 15, fine; 510->560: 50 m > 15, flagged; 560->700 over 1 s: 140 > 105,
    # flagged; 700 -> 702 across the unknown frame 13 (0.2 s): fine.
    assert [(j["frame"], j["before"], j["after"]) for j in jumps] == [(2, "510.0", "560.0"), (12, "560.0", "700.0")]
    assert fixed.column("range_m").to_pylist() == objects.column("range_m").to_pylist()


def test_boxes_on_the_border_are_flagged():
    rows = [dict(frame=0, object_id="Bird1", range_m=None, x=0.0, y=100.0, w=6.0, h=6.0),
            dict(frame=0, object_id="Bird2", range_m=None, x=634.0, y=100.0, w=6.0, h=6.0),
            dict(frame=0, object_id="Bird3", range_m=None, x=300.0, y=100.0, w=6.0, h=6.0)]
    objects, frames = tables(rows)
    _, audit = apply_rules(objects, frames, **PARAMS)
    clipped = [a for a in audit.to_pylist() if a["rule"] == "box_clipped"]
    assert [c["object_id"] for c in clipped] == ["Bird1", "Bird2"]
    assert clipped[0]["before"] == clipped[0]["after"] == "0.0,100.0,6.0,6.0"
    assert counts_by_rule(audit) == {"range_below_min": 0, "range_jump": 0, "box_clipped": 2, "glitch_run": 0,
                                     "placeholder_box": 3}


def test_audit_is_sorted_and_deterministic():
    rows = [dict(frame=f, object_id=o, range_m=r, x=0.0 if f == 1 else 50.0, y=50.0, w=6.0, h=6.0)
            for f in range(4) for o, r in (("Airplane1", 5.0 + 300 * f), ("Bird1", None))]
    objects, frames = tables(rows)
    a1 = apply_rules(objects, frames, **PARAMS)[1]
    a2 = apply_rules(objects, frames, **PARAMS)[1]
    assert a1.equals(a2)
    keys = [(r["frame"], r["object_id"], r["rule"]) for r in a1.to_pylist()]
    assert keys == sorted(keys) and not any(math.isnan(float(r["before"])) for r in a1.to_pylist() if r["field"] == "range_m")


def series(ranges_m, times_s=None, oid="Helicopter1"):
    times_s = np.arange(len(ranges_m)) * 0.1 if times_s is None else times_s
    return [dict(frame=i, object_id=oid, range_m=None if r is None else float(r), x=100.0, y=100.0, w=20.0,
                 h=12.0, time_ns=10**18 + int(round(t * 1e9))) for i, (r, t) in enumerate(zip(ranges_m, times_s))]


def glitch_rows(audit):
    return [a for a in audit.to_pylist() if a["rule"] == "glitch_run"]


def test_a_run_of_twenty_fast_steps_is_one_glitch_run_and_loses_its_ranges():
    # 10 s of a 600 m approach at 30 m/s, with 21 frames in the middle jumping between ~1 m and ~1.2 km
    ranges = [600.0 - 3.0 * i for i in range(100)]
    for i in range(40, 61):
        ranges[i] = 1.0 + i % 3 if i % 2 else 1200.0 + i
    objects, frames = tables(series(ranges))
    fixed, audit = apply_rules(objects, frames, **PARAMS, glitch_runs="drop_range")
    rows = glitch_rows(audit)
    # the run spans the frame before the first fast step (39) to the last fast step (61: back to the approach)
    assert [r["frame"] for r in rows] == list(range(39, 62))
    assert all(r["action"] == "fixed" and r["after"] == "null" for r in rows)
    got = fixed.column("range_m").to_pylist()
    assert all(got[i] is None for i in range(39, 62)) and got[38] == ranges[38] and got[62] == ranges[62]
    assert fixed.column("range_m_raw").to_pylist() == ranges  # the raw values stay
    assert fixed.column("w").to_pylist() == objects.column("w").to_pylist()  # box kept
    flagged, audit_flag = apply_rules(objects, frames, **PARAMS, glitch_runs="flag")
    assert [(r["frame"], r["action"], r["before"] == r["after"]) for r in glitch_rows(audit_flag)] == \
        [(f, "flagged", True) for f in range(39, 62)]
    # flag only: every range but the 10 m rule's stays
    assert [r for r in flagged.column("range_m").to_pylist()] == [None if r < 10 else r for r in ranges]


def test_a_real_fast_closing_with_noise_is_no_glitch_run():
    rng = np.random.default_rng(0)
    t = np.cumsum(rng.uniform(0.055, 0.235, 200))  # irregular AOT frame spacing
    ranges = 2500.0 - 70.0 * t + rng.normal(0, 2.0, t.size)
    objects, frames = tables(series(ranges.round(1).tolist(), t))
    fixed, audit = apply_rules(objects, frames, **PARAMS)
    assert glitch_rows(audit) == []
    assert fixed.column("range_m").to_pylist() == objects.column("range_m").to_pylist()


def test_a_single_bogus_value_below_10_m_gets_only_the_10_m_rule():
    ranges = [800.0 - 2.0 * i for i in range(50)]
    ranges[25] = 3.0
    objects, frames = tables(series(ranges))
    fixed, audit = apply_rules(objects, frames, **PARAMS)
    assert glitch_rows(audit) == []
    assert [(a["frame"], a["rule"]) for a in audit.to_pylist() if a["action"] == "fixed"] == [(25, "range_below_min")]
    assert fixed.column("range_m").to_pylist()[25] is None and fixed.column("range_m").to_pylist()[24] == ranges[24]


def test_fewer_fast_steps_than_the_minimum_are_no_run():
    ranges = [500.0] * 60
    for i in range(20, 38):  # 18 bogus frames: 19 glitch steps (into, between and out of them)
        ranges[i] = 1200.0 if i % 2 else 2.0
    objects, frames = tables(series(ranges))
    assert glitch_rows(apply_rules(objects, frames, **PARAMS)[1]) == []
    assert len(glitch_rows(apply_rules(objects, frames, **PARAMS, glitch_min_steps=19)[1])) == 20


def test_placeholder_boxes_of_exactly_the_listed_sizes_are_flagged():
    rows = [dict(frame=0, object_id=o, range_m=None, x=100.0, y=100.0, w=w, h=h)
            for o, (w, h) in {"Bird1": (6.0, 6.0), "Bird2": (16.0, 16.0), "Bird3": (6.0, 16.0), "Bird4": (6.1, 6.0),
                              "Bird5": (30.0, 12.0)}.items()]
    objects, frames = tables(rows)
    fixed, audit = apply_rules(objects, frames, **PARAMS)
    assert fixed.column("placeholder_box").to_pylist() == [True, True, False, False, False]
    flags = [(a["object_id"], a["before"]) for a in audit.to_pylist() if a["rule"] == "placeholder_box"]
    assert flags == [("Bird1", "100.0,100.0,6.0,6.0"), ("Bird2", "100.0,100.0,16.0,16.0")]
    assert fixed.column("w").to_pylist() == objects.column("w").to_pylist()
    fixed, _ = apply_rules(objects, frames, **PARAMS, placeholder_sizes_px=((6.0, 16.0),))
    assert fixed.column("placeholder_box").to_pylist() == [False, False, True, False, False]


def test_options_are_strict_and_defaults_equal_params_yaml():
    assert fix_labels_options(project_section("fix_labels")) == FixLabelsOptions()
    with pytest.raises(ParamsError, match="glitch_rate"):
        fix_labels_options({"glitch_rate": 300})
    with pytest.raises(ParamsError, match="glitch_min_steps"):
        fix_labels_options({"glitch_min_steps": 2.5})
    with pytest.raises(ParamsError, match="glitch_runs"):
        fix_labels_options({"glitch_runs": "delete"})
    with pytest.raises(ParamsError, match="placeholder_sizes_px"):
        fix_labels_options({"placeholder_sizes_px": [[6, 6, 6]]})


def test_fmt_column_is_fmt_of_every_value():
    """The audit's text columns are formatted per distinct value: the same strings as fmt row by row."""
    import polars as pl

    from pipeline.curation.rules import fmt_box_column, fmt_column

    rng = np.random.default_rng(4)
    values = [None, 0.0, -0.0, 1e-7, 1e16, 6.0, 16.0, 1199.9, *np.round(rng.uniform(0, 3000, 200), 1).tolist(),
              *rng.uniform(-1, 1, 50).tolist(), None, 6.0]
    assert fmt_column(pl.Series("v", values)).to_list() == [fmt(v) for v in values]
    assert fmt_column(pl.Series("v", [1.5, math.nan, None])).to_list() == ["1.5", "nan", "null"]
    df = pl.DataFrame({"x": [1.0, 0.5], "y": [2.25, 0.0], "w": [6.0, 16.0], "h": [6.0, 1e-3]})
    assert fmt_box_column(df).to_list() == ["1.0,2.25,6.0,6.0", "0.5,0.0,16.0,0.001"]


def ranges_table(rows: list[dict]) -> pa.Table:
    """Ingest's full range track (tables.RANGES) of ``series`` rows."""
    from pipeline.curation.schemas import RANGES

    return pa.Table.from_pylist([{"part": "part1", "flight_id": FID, "object_id": r["object_id"], "frame": r["frame"],
                                  "time_ns": r["time_ns"], "range_m": r["range_m"]}
                                 for r in rows if r["range_m"] is not None], schema=RANGES)


def cut_glitch_track() -> tuple[list[float], list[dict], list[dict]]:
    """(ranges, full track, selected rows): 24 glitch frames (40..63) in a 600 m approach, of which the selection
    kept only every third (the encounters split at the ~1 km ranges)."""
    ranges = [600.0 - 3.0 * i for i in range(100)]
    for i in range(40, 64):
        ranges[i] = 1.0 + i % 3 if i % 2 else 1200.0 + i
    full = series(ranges)
    return ranges, full, [r for r in full if not 40 <= r["frame"] <= 63 or r["frame"] % 3 == 0]


def test_a_glitch_run_that_the_selection_cuts_is_found_on_the_full_track():
    # 8 selected glitch frames hold fewer than 20 fast steps, the full track 25
    ranges, full, selected = cut_glitch_track()
    objects, frames = tables([dict(r) for r in selected])
    assert glitch_rows(apply_rules(objects, frames, **PARAMS)[1]) == []   # the selected rows alone: no run
    fixed, audit = apply_rules(objects, frames, **PARAMS, ranges=ranges_table(full))
    # the run (frame 39 to 64, by time) applied to the selected rows inside it
    inside = [r["frame"] for r in selected if 39 <= r["frame"] <= 64]
    assert [r["frame"] for r in glitch_rows(audit)] == inside and len(inside) < 20
    got = dict(zip(fixed.column("frame").to_pylist(), fixed.column("range_m").to_pylist()))
    assert all(got[f] is None for f in inside) and got[38] == ranges[38] and got[65] == ranges[65]
    assert fixed.column("range_m_raw").to_pylist() == [r["range_m"] for r in selected]


def test_the_ranges_file_is_read_with_its_keys_as_codes_and_gives_the_same_runs(tmp_path):
    from pipeline.curation.ranges import read_ranges

    ranges, full, selected = cut_glitch_track()
    objects, frames = tables([dict(r) for r in selected])
    path = tmp_path / "ranges.parquet"
    pq.write_table(ranges_table(full), path)
    read = read_ranges(path)
    assert all(read[c].dtype == pl.Categorical for c in ("part", "flight_id", "object_id"))   # 4 bytes a row
    plain = apply_rules(objects, frames, **PARAMS, ranges=ranges_table(full))
    coded = apply_rules(objects, frames, **PARAMS, ranges=read)
    assert plain[0].equals(coded[0]) and plain[1].equals(coded[1]) and glitch_rows(coded[1])
    pq.write_table(ranges_table(full).drop_columns(["time_ns"]), path)
    with pytest.raises(AOTFormatError, match="column.s. time_ns missing"):
        read_ranges(path)
    with pytest.raises(AOTFormatError, match="not found"):
        read_ranges(tmp_path / "absent.parquet")
