"""The suspects queue's track checks (pipeline/review/tracks.py), its model checks on tracks and gaps, one row per
label, accepting suggestions (pipeline/review/accept.py) and the measurement on planted defects
(pipeline/review/measure.py): each defect kind is found where it was put and clean tracks give nothing."""

from __future__ import annotations

import math

import polars as pl
import pytest

from pipeline.core.errors import AOTFormatError
from pipeline.review import tracks
from pipeline.review.accept import accepted_decisions
from pipeline.review.measure import curated_truth, item_table, measure, precision_at, restored
from pipeline.review.model_checks import ModelOptions, check_prediction_keys, detector_overlooked, track_class
from pipeline.review.physics import PhysicsOptions
from pipeline.review.suspects import physics_suspects, rank_suspects
from pipeline.review.tracks import TrackOptions
from tests.test_suspects import F, HEIGHT, WIDTH, _clean_rows, _prepared, _tables, _track

OPTS = TrackOptions()


def _queue(rows):
    return rank_suspects(physics_suspects(_prepared(rows), PhysicsOptions(), OPTS))


def _row(rows, flight, oid, frame):
    return next(r for r in rows if (r["flight_id"], r["object_id"], r["frame"]) == (flight, oid, frame))


def test_clean_tracks_give_no_track_rows():
    labels = _prepared(_clean_rows())
    for name, check in tracks.TRACK_CHECKS.items():
        assert check(labels, OPTS).height == 0, name


def test_a_stretch_of_wrong_ranges_is_one_row_fixed_to_its_track():
    rows = _clean_rows()
    truth = {}
    for f in (50, 55, 60):
        r = _row(rows, F[0], "Helicopter1", f)
        truth[f] = r["range_m"]
        r["range_m"] += 300.0
    out = tracks.range_stretch(_prepared(rows), OPTS)
    assert out["frame"].to_list() == [50] and out["check"].to_list() == ["range_stretch"]
    fixed = {d["frame"]: float(d["value"]) for d in out["decisions"][0]}
    assert set(fixed) == {50, 55, 60} and all(abs(fixed[f] - truth[f]) < 2 for f in fixed)


def test_a_track_end_and_a_small_spike_are_found():
    rows = _clean_rows()
    end = [r for r in rows if (r["flight_id"], r["object_id"]) == (F[1], "Helicopter1")][-2:]
    for r in end:
        r["range_m"] *= 2.0
    spike = _row(rows, F[2], "Helicopter1", 100)
    truth = spike["range_m"]
    spike["range_m"] = truth * 1.6         # 1.6x: a step the helicopter cannot fly, and a bend it cannot make
    out = tracks.range_stretch(_prepared(rows), OPTS)
    got = {r["frame"]: r for r in out.iter_rows(named=True)}
    assert set(got) == {end[0]["frame"], 100}
    assert [d["frame"] for d in got[end[0]["frame"]]["decisions"]] == [end[0]["frame"], end[1]["frame"]]
    assert float(got[100]["suggested_value"]) == pytest.approx(truth, abs=3)


def test_a_closest_approach_is_no_stretch():
    """A fly-by at 60 m/s passing 40 m away: the range bends fast at the closest point, but as an object can."""
    rows = _track("part1", F[0], "Helicopter1", "Helicopter", n=30, r0=400, r1=400)
    for i, r in enumerate(rows):
        r["range_m"] = math.hypot(40.0, 60.0 * (i - 15) * 0.5)
    assert tracks.range_stretch(_prepared(rows), OPTS).height == 0


@pytest.mark.parametrize("kind", ["scale", "offset"])
def test_a_whole_tracks_range_is_one_row_with_its_fix(kind):
    rows = _clean_rows()
    truth = {}
    for r in rows:
        if (r["flight_id"], r["object_id"]) == (F[3], "Helicopter1"):
            truth[r["frame"]] = r["range_m"]
            r["range_m"] = r["range_m"] * 2.2 if kind == "scale" else r["range_m"] + 250.0
    queue = _queue(rows)
    assert queue.height == 1
    row = queue.row(0, named=True)
    assert (row["flight_id"], row["object_id"], row["frame"], row["check"]) == (F[3], "Helicopter1", None,
                                                                                  "track_range")
    assert ("an offset" in row["evidence"]) == (kind == "offset")
    assert "size_vs_range" in row["checks"] or kind == "offset"     # its per-frame rows are taken in
    fixed = {d["frame"]: float(d["value"]) for d in row["decisions"]}
    assert set(fixed) == set(truth)
    assert max(abs(fixed[f] / truth[f] - 1) for f in fixed) < 0.05


def test_a_moved_or_scaled_box_is_found_and_its_neighbours_are_not():
    rows = _clean_rows()
    moved = _row(rows, F[4], "Helicopter1", 60)
    true_x = moved["x"]
    moved["x"] += 2 * moved["w"]
    scaled = _row(rows, F[5], "Airplane1", 80)
    cx, w = scaled["x"] + scaled["w"] / 2, scaled["w"]
    scaled.update(w=w / 2.5, h=scaled["h"] / 2.5, x=cx - w / 5)
    out = tracks.box_outlier(_prepared(rows), OPTS)
    got = {(r["frame"]): r for r in out.iter_rows(named=True)}
    assert set(got) == {60, 80}
    x, y, bw, bh = map(float, got[60]["suggested_value"].split())
    assert x == pytest.approx(true_x, abs=2)
    x, y, bw, bh = map(float, got[80]["suggested_value"].split())
    assert bw == pytest.approx(w, rel=0.05) and x + bw / 2 == pytest.approx(cx, abs=0.1)


def test_a_placeholder_on_a_large_object_is_found():
    rows = _clean_rows()
    r = _row(rows, F[0], "Helicopter1", 185)
    side = r["w"]
    cx, cy = r["x"] + r["w"] / 2, r["y"] + r["h"] / 2
    r.update(x=cx - 8, y=cy - 8, w=16.0, h=16.0, placeholder_box=True)
    assert side > 2.5 * 16
    out = tracks.placeholder_small(_prepared(rows), OPTS)
    assert out["frame"].to_list() == [185]
    x, y, w, h = map(float, out["suggested_value"][0].split())
    assert w == pytest.approx(side, rel=0.05)


def test_an_id_switch_is_found_on_both_tracks_with_the_boxes_given_back():
    rows = _track("part1", F[0], "Bird1", "Helicopter", x0=600.0, seed=1, ranged=False)
    other = _track("part1", F[0], "Bird2", "Helicopter", x0=1600.0, seed=2, ranged=False)
    for r in rows + other:
        r["class"] = "Bird"
    true = {(r["object_id"], r["frame"]): (r["x"], r["y"], r["w"], r["h"]) for r in rows + other}
    by = {(r["object_id"], r["frame"]): r for r in rows + other}
    for f in range(100, 150, 5):          # exchanged from frame 100, given back at 150
        a, b = by[("Bird1", f)], by[("Bird2", f)]
        for k in ("x", "y", "w", "h"):
            a[k], b[k] = b[k], a[k]
    out = tracks.id_switch(_prepared(rows + other), OPTS)
    assert sorted(zip(out["frame"], out["check"])) == [(100, "id_switch"), (100, "id_switch")]
    assert "up to frame 150 where they switch back" in out["evidence"][0]
    objects = _prepared(rows + other).tracks
    for r in out.join(objects, on="track").iter_rows(named=True):
        fixed = {d["frame"]: tuple(map(float, d["value"].split())) for d in r["decisions"]}
        assert set(fixed) == set(range(100, 150, 5))
        assert all(max(abs(a - b) for a, b in zip(fixed[f], true[(r["object_id"], f)])) < 0.01 for f in fixed)


def _with_frames(rows, extra_frames=()):
    """Labels with a frames table that holds ``extra_frames`` (part, flight, frame, time_ns) too (empty frames)."""
    objects, frames, splits, fixes = _tables(rows)
    extra = pl.DataFrame([{"part": p, "flight_id": f, "frame": fr, "time_ns": t, "n": 0, "width": WIDTH,
                           "height": HEIGHT} for p, f, fr, t in extra_frames],
                         schema={**{c: frames.schema[c] for c in frames.columns}})
    from pipeline.aot.facts import AOT_HFOV_DEG
    from pipeline.review.physics import prepare_objects

    return prepare_objects(objects, pl.concat([frames, extra.select(frames.columns)]), splits, fixes, AOT_HFOV_DEG)


def _remove(rows, flight, oid, frame):
    r = _row(rows, flight, oid, frame)
    rows.remove(r)
    return r


def test_a_class_swap_on_one_frame_is_a_fragment_and_a_missing_label_a_gap():
    rows = _clean_rows()
    swapped = _remove(rows, F[4], "Helicopter1", 60)
    rows.append({**swapped, "object_id": "Airplane2", "class": "Airplane"})       # that frame, renamed
    gone = _remove(rows, F[6], "Airplane1", 70)                                   # overlooked: no label at all
    labels = _with_frames(rows, [(gone["part"], F[6], 70, gone["time_ns"])])
    queue = rank_suspects(physics_suspects(labels, PhysicsOptions(), OPTS))
    got = {(r["flight_id"], r["object_id"], r["frame"]): r for r in queue.iter_rows(named=True)}
    frag = got[(F[4], "Airplane2", 60)]
    assert frag["check"] == "id_fragment" and frag["suggested_action"] == "set_class"
    assert frag["suggested_value"] == "Helicopter"
    assert (F[4], "Helicopter1", 60) not in got                                  # the fragment explains the gap
    gap = got[(F[6], "Airplane1", 70)]
    assert gap["check"] == "track_gap" and gap["suggested_action"] is None and gap["decisions"] == []
    assert len(got) == 2


def test_a_lone_box_is_a_short_track():
    rows = _clean_rows()
    rows.append({**_row(rows, F[0], "Helicopter1", 50), "object_id": "Bird7", "class": "Bird", "x": 100.0,
                 "y": 100.0, "w": 10.0, "h": 9.0, "range_m": None, "range_m_raw": None, "planned": False})
    out = tracks.short_track(_prepared(rows), OPTS)
    assert out["frame"].to_list() == [50] and out["suggested_action"].to_list() == ["drop_object"]


# ------------------------------------------------------------------------------------------------ model checks

def _dets(labels, *, relabel=None, add=(), splits=("val", "test")):
    """A detection on every label of ``splits`` (its class, or ``relabel``'s for one track) and extra ones."""
    named = labels.objects.join(labels.tracks, on="track").with_columns(pl.col("class").cast(pl.String))
    out = []
    for r in named.filter(pl.col("split").is_in(list(splits))).iter_rows(named=True):
        cls = r["class"]
        if relabel and (r["flight_id"], r["object_id"]) == relabel[0]:
            cls = relabel[1]
        out.append({"key": f"{r['part']}_{r['flight_id']}_{r['frame']:06d}", "x": r["x"], "y": r["y"], "w": r["w"],
                    "h": r["h"], "score": 0.8, "class": cls, "depth_m": None, "split": r["split"], "file": "p"})
    out += list(add)
    return pl.DataFrame(out, schema={"key": pl.String, "x": pl.Float64, "y": pl.Float64, "w": pl.Float64,
                                     "h": pl.Float64, "score": pl.Float64, "class": pl.String, "depth_m": pl.Float64,
                                     "split": pl.String, "file": pl.String})


def test_a_whole_tracks_class_against_the_detectors_votes():
    """Train flights scored out of sample (cross-fitting): the detector's habit is learnt from the other tracks."""
    rows = _clean_rows()
    for r in rows:
        if (r["flight_id"], r["object_id"]) == (F[1], "Airplane1"):
            r["class"] = "Helicopter"                          # the whole track mislabelled
    labels = _prepared(rows)
    preds = _dets(labels, relabel=((F[1], "Airplane1"), "Airplane"), splits=("train",))
    out = track_class(labels, preds, ModelOptions())
    assert out.height == 1 and out["frame"][0] is None and out["suggested_value"][0] == "Airplane"
    clean = _prepared(_clean_rows())
    assert track_class(clean, _dets(clean, splits=("train",)), ModelOptions()).height == 0
    # a detector that calls every helicopter an airplane says nothing of one helicopter track
    habit = _dets(labels, splits=("train",)).with_columns(pl.lit("Airplane").alias("class"))
    assert track_class(labels, habit, ModelOptions()).height == 0
    # nor does one that has seen too few other tracks of the class to have a habit
    few = _dets(labels, relabel=((F[1], "Airplane1"), "Airplane"), splits=("train",)).filter(
        ~pl.col("key").str.contains(F[0]) & ~pl.col("key").str.contains(F[2]))
    assert track_class(labels, few, ModelOptions()).height == 0


def test_an_overlooked_object_is_confirmed_by_a_detection_in_the_gap():
    rows = _clean_rows()
    gone = _remove(rows, F[6], "Airplane1", 70)
    key = f"{gone['part']}_{F[6]}_{70:06d}"
    labels = _with_frames(rows, [(gone["part"], F[6], 70, gone["time_ns"])])
    seen = {"key": key, "x": gone["x"], "y": gone["y"], "w": gone["w"], "h": gone["h"], "score": 0.9,
            "class": "Airplane", "depth_m": None, "split": "test", "file": "p"}
    out = detector_overlooked(labels, _dets(labels, add=[seen]), ModelOptions(), OPTS)
    assert out.height == 1 and out["frame"][0] == 70 and out["ratio"][0] == pytest.approx(3.0)
    assert detector_overlooked(labels, _dets(labels), ModelOptions(), OPTS).height == 0   # nothing seen there


def test_predictions_on_an_empty_curated_frame_are_no_stale_predictions():
    """A frame whose only label a reviewer dropped (AOT's empty frames too) is still a curated frame."""
    rows = _clean_rows()
    gone = _remove(rows, F[6], "Helicopter1", 0)
    _remove(rows, F[6], "Airplane1", 0)
    labels = _with_frames(rows, [(gone["part"], F[6], 0, gone["time_ns"])])
    empty = {"key": f"{gone['part']}_{F[6]}_{0:06d}", "x": 1.0, "y": 1.0, "w": 5.0, "h": 5.0, "score": 0.1,
             "class": "Bird", "depth_m": None, "split": "test", "file": "p"}
    check_prediction_keys(_dets(labels, add=[empty]), labels)
    with pytest.raises(AOTFormatError, match="not a curated test frame"):
        check_prediction_keys(_dets(labels, add=[{**empty, "key": "part9_" + "f" * 32 + "_000000"}]), labels)


# ---------------------------------------------------------------------------------------- accept and measure

def _qrow(rank, oid, frame, *decisions, check="c"):
    return {"rank": rank, "part": "part1", "flight_id": "f", "object_id": oid, "frame": frame, "check": check,
            "decisions": [{"frame": f, "action": a, "value": v} for f, a, v in decisions]}


def test_accepting_suggestions_skips_what_the_decisions_file_would_refuse():
    rows = [_qrow(1, "A1", None, (None, "set_class", "Bird")),
            _qrow(2, "A1", 5, (5, "set_class", "Flock")),                         # the whole track is decided
            _qrow(3, "A1", 5, (5, "set_box", "1 2 3 4")),
            _qrow(4, "A1", 5, (5, "drop_object", None)),                          # beside a set_box
            _qrow(5, "B1", 5, (5, "drop_object", None)), _qrow(6, "B1", 5, (5, "set_range", "30")),
            _qrow(7, "C1", 5), _qrow(8, "C1", 10, (10, "set_range", "3"), (15, "set_range", "4"))]
    lines, counts = accepted_decisions(rows)
    assert [(l["object_id"], l["frame"], l["action"]) for l in lines] == [
        ("A1", "", "set_class"), ("A1", 5, "set_box"), ("B1", 5, "drop_object"), ("C1", 10, "set_range"),
        ("C1", 15, "set_range")]
    assert counts == {"rows": 8, "decisions": 5, "skipped": 3, "without": 1}
    assert lines[0]["reason"] == "accepted queue rank 1 (c)"


def _truth(rows):
    cols = ["part", "flight_id", "frame", "object_id", "true_object_id", "kind", "defect", "field", "true_value",
            "planted_value"]
    return pl.DataFrame([dict(zip(cols, r)) for r in rows], schema={c: pl.String for c in cols} | {
        "frame": pl.Int64, "defect": pl.Int64})


def test_recall_and_ap_of_a_ranking_on_known_defects():
    truth = _truth([("p", "f", 1, "A1", "A1", "range_frame", 1, "range_m", "100", "300"),
                    ("p", "f", 2, "A1", "A1", "range_track_scale", 2, "range_m", "100", "200"),
                    ("p", "f", 3, "A1", "A1", "range_track_scale", 2, "range_m", "100", "200"),
                    ("p", "f", 4, "B1", "B1", "spurious", 3, "object", None, "1 1 5 5")])
    queue = [{"part": "p", "flight_id": "f", "object_id": "Z9", "frame": 9, "decisions": []},       # a miss
             {"part": "p", "flight_id": "f", "object_id": "A1", "frame": None, "decisions": []},    # the track
             {"part": "p", "flight_id": "f", "object_id": "A1", "frame": 3, "decisions": []},       # again
             {"part": "p", "flight_id": "f", "object_id": "B1", "frame": 4, "decisions": []}]
    items = item_table(queue)
    rows = measure(items, 4, truth, budgets={"2": 2, "4": 4}, kinds=["range_frame", "range_track_scale",
                                                                     "spurious"])
    got = {r["kind"]: r for r in rows}
    # the whole-track row at rank 2 finds both A1 defects; rank 3 finds nothing new; B1 at rank 4
    assert got["range_track_scale"]["recall@2"] == 1 and got["spurious"]["recall@2"] == 0
    assert got["spurious"]["recall@4"] == 1 and got["all"]["found"] == 3
    assert got["range_track_scale"]["ap"] == pytest.approx(1 / 2)          # precision at rank 2: 1 new of 2
    assert got["spurious"]["ap"] == pytest.approx(2 / 4)                   # rank 4: 2 items found something new
    assert got["all"]["ap"] == pytest.approx((1 / 2 + 1 / 2 + 2 / 4) / 3)
    assert precision_at(items, 4, truth, top=50) == pytest.approx(2 / 4)
    images = item_table([{"part": "p", "flight_id": "f", "frame": 3}], image_items=True)
    assert measure(images, 1, truth, budgets={"1": 1}, kinds=["range_track_scale"])[0]["recall@1"] == 1


def test_curated_truth_and_restored_values():
    truth = _truth([("p", "f", 1, "A1", "A1", "range_frame", 1, "range_m", "100", "300"),
                    ("p", "f", 2, "A1", "A1", "box_shift", 2, "bb", "10 10 5 5", "30 10 5 5"),
                    ("p", "f", 3, "A1", "A1", "range_frame", 3, "range_m", "100", "300"),
                    ("p", "f", 4, "A1", "A1", "overlooked", 4, "object", "10 10 5 5", None),
                    ("p", "f", 9, "A1", "A1", "overlooked", 5, "object", "10 10 5 5", None)])
    def obj(frame, x=10.0, r=100.0, cls="Bird"):
        return {"part": "p", "flight_id": "f", "frame": frame, "object_id": "A1", "x": x, "y": 10.0, "w": 5.0,
                "h": 5.0, "range_m": r, "class": cls}
    before = pl.DataFrame([obj(1, r=300.0), obj(2, x=30.0), obj(3, r=None), obj(5), obj(6)])
    frames = pl.DataFrame({"part": ["p"] * 5, "flight_id": ["f"] * 5, "frame": [1, 2, 3, 4, 5]})
    curated = curated_truth(truth, before, frames)
    # frame 3's planted range was removed by a rule; frame 9 is no curated frame
    assert sorted(curated["defect"].to_list()) == [1, 2, 4]
    after = pl.DataFrame([obj(1, r=105.0), obj(2, x=29.0), obj(3, r=None), obj(5, cls="Flock"), obj(6)])
    rows, clean = restored(curated, before, after, ["range_frame", "box_shift", "overlooked"])
    got = {r["kind"]: r for r in rows}
    assert (got["range_frame"]["restored"], got["box_shift"]["restored"], got["box_shift"]["changed"]) == (1, 0, 1)
    assert got["overlooked"]["restored"] == 0 and got["all"]["events"] == 3
    assert clean == {"labels": 3, "removed": 0, "box": 0, "range": 0, "class": 1}



def test_the_page_offers_one_decision_row_per_suggested_value():
    from pipeline.review.page import suspect_items
    from pipeline.review.queue import SUSPECTS

    row = {"rank": 1, "part": "part1", "flight_id": F[0], "frame": None, "object_id": "Helicopter1",
           "class": "Helicopter", "split": "train", "source": "physics", "check": "track_range",
           "checks": "track_range,size_vs_range", "score": 0.8, "evidence": "e", "suggested_action": "set_range",
           "suggested_value": None,
           "decisions": [{"frame": 0, "action": "set_range", "value": "400"},
                         {"frame": 5, "action": "set_range", "value": "390"},
                         {"frame": 10, "action": "set_range", "value": "390"}]}
    gap = {**row, "rank": 2, "frame": 15, "check": "track_gap", "checks": "track_gap", "suggested_action": None,
           "decisions": []}
    queue = pl.DataFrame([row, gap], schema=pl.from_arrow(SUSPECTS.empty_table()).schema)
    items = suspect_items(queue)
    assert [(r["frames"], r["value"]) for r in items[0]["rows"]] == [([0], "400"), ([5, 10], "390")]
    assert items[1]["rows"] == []      # an overlooked object: no decision adds a label


def test_a_row_over_a_whole_track_finds_only_defects_of_its_field():
    truth = _truth([("p", "f", 1, "A1", "A1", "range_frame", 1, "range_m", "100", "300"),
                    ("p", "f", 2, "A1", "A1", "class_track", 2, "class", "Bird", "Flock")])
    track_class_row = {"part": "p", "flight_id": "f", "object_id": "A1", "frame": None, "suggested_action": "set_class",
                       "decisions": [{"frame": None, "action": "set_class", "value": "Bird"}]}
    rows = measure(item_table([track_class_row]), 1, truth, budgets={"1": 1}, kinds=["range_frame", "class_track"])
    got = {r["kind"]: r["found"] for r in rows}
    assert got == {"range_frame": 0, "class_track": 1, "all": 1}
    one_label = {"part": "p", "flight_id": "f", "object_id": "A1", "frame": 1, "suggested_action": "set_class",
                 "decisions": [{"frame": 1, "action": "set_class", "value": "Bird"}]}
    assert measure(item_table([one_label]), 1, truth, budgets={"1": 1}, kinds=["range_frame"])[0]["found"] == 1
