"""Label rules: the paper's range fix (property-tested) and the two flags."""

from __future__ import annotations

import math

import pyarrow as pa
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.curation.rules import apply_rules, counts_by_rule, fmt
from pipeline.curation.tables import FRAMES, OBJECTS

FID = "c" * 32
PARAMS = dict(min_range_m=10.0, max_range_rate_mps=100.0, range_noise_m=5.0, clip_margin_px=0.5)


def tables(rows: list[dict], width: int = 640, height: int = 512) -> tuple[pa.Table, pa.Table]:
    objects = pa.Table.from_pylist([{"part": "part1", "flight_id": FID, "time_ns": 10**18 + r["frame"] * 10**8,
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
        assert {k: v for k, v in a.items() if k not in ("range_m", "range_m_raw")} == \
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
    assert counts_by_rule(audit) == {"range_below_min": 0, "range_jump": 0, "box_clipped": 2}


def test_audit_is_sorted_and_deterministic():
    rows = [dict(frame=f, object_id=o, range_m=r, x=0.0 if f == 1 else 50.0, y=50.0, w=6.0, h=6.0)
            for f in range(4) for o, r in (("Airplane1", 5.0 + 300 * f), ("Bird1", None))]
    objects, frames = tables(rows)
    a1 = apply_rules(objects, frames, **PARAMS)[1]
    a2 = apply_rules(objects, frames, **PARAMS)[1]
    assert a1.equals(a2)
    keys = [(r["frame"], r["object_id"], r["rule"]) for r in a1.to_pylist()]
    assert keys == sorted(keys) and not any(math.isnan(float(r["before"])) for r in a1.to_pylist() if r["field"] == "range_m")
