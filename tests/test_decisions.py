"""Reviewers' decisions (pipeline.curation.decisions): every action applied after the rules, rejects restore
exactly, accepts only record, and every bad decision is one error naming the file and the line."""

from __future__ import annotations

import hashlib
from pathlib import Path

import pyarrow as pa
import pytest

from pipeline.curation.decisions import COLUMNS, apply_decisions, counts_by_action, read_decisions
from pipeline.curation.rules import apply_rules
from pipeline.curation.schemas import CURATED_OBJECTS, LABEL_FIXES, write_table
from pipeline.core.errors import AOTFormatError
from tests.test_fix_labels import FID, PARAMS, series, tables

HEADER = ",".join(COLUMNS)
HELI, PLANE = "Helicopter1", "Airplane1"


@pytest.fixture(scope="module")
def fixed() -> tuple[pa.Table, pa.Table]:
    """A helicopter approach with a glitch run (frames 39..61), a single 3 m range (frame 95) and a 16 x 16
    placeholder box (frame 5); an unranged airplane on frames 0..9."""
    ranges = [600.0 - 3.0 * i for i in range(100)]
    for i in range(40, 61):
        ranges[i] = 1.0 + i % 3 if i % 2 else 1200.0 + i
    ranges[95] = 3.0
    rows = series(ranges)
    rows[5].update(w=16.0, h=16.0)
    rows += [dict(frame=i, object_id=PLANE, range_m=None, x=300.0, y=50.0, w=30.0, h=10.0,
                  time_ns=10**18 + i * 10**8) for i in range(10)]
    rows.sort(key=lambda r: (r["frame"], r["object_id"]))
    objects, frames = tables(rows)
    return apply_rules(objects, frames, **PARAMS, glitch_runs="drop_range")


def decide(tmp_path: Path, fixed, *lines: str, name: str = "decisions.csv") -> tuple[pa.Table, pa.Table]:
    path = tmp_path / name
    path.write_text("\n".join([HEADER, *lines]) + "\n", encoding="utf-8")
    objects, audit = fixed
    return apply_decisions(objects, audit, read_decisions(path), str(path))


def row(part="part1", frame="", object_id=HELI, action="accept", rule="", value="", reason="looked at it",
        reviewer="ana") -> str:
    return ",".join([part, FID, str(frame), object_id, action, rule, value, reason, reviewer])


def column(table: pa.Table, name: str, object_id: str = HELI) -> dict[int, object]:
    return {r["frame"]: r[name] for r in table.to_pylist() if r["object_id"] == object_id}


def review_rows(audit: pa.Table) -> list[dict]:
    return [r for r in audit.to_pylist() if r["rule"].startswith("review:")]


def test_no_decisions_change_nothing(tmp_path: Path, fixed):
    objects, audit = decide(tmp_path, fixed, "# only a comment", "")
    assert objects.equals(fixed[0]) and audit.equals(fixed[1])
    assert audit.schema == LABEL_FIXES and all(r["reviewer"] is None and r["decision_line"] is None
                                               for r in audit.to_pylist())


def test_rejecting_the_glitch_run_restores_its_ranges_but_not_those_the_10_m_rule_still_removes(tmp_path, fixed):
    objects, audit = decide(tmp_path, fixed, row(action="reject", rule="glitch_run", reason="real manoeuvre"))
    rng, raw = column(objects, "range_m"), column(objects, "range_m_raw")
    reviews = review_rows(audit)
    assert [r["frame"] for r in reviews] == list(range(39, 62))   # the frames where the rule fired
    for r in reviews:
        f = r["frame"]
        assert r["rule"] == "review:reject" and r["field"] == "range_m" and r["decision_line"] == 2
        assert r["reviewer"] == "ana" and r["reason"] == "real manoeuvre"
        if raw[f] < 10:   # range_below_min still stands
            assert rng[f] is None and (r["action"], r["before"], r["after"]) == ("reviewed", "null", "null")
        else:
            assert rng[f] == raw[f] and (r["action"], r["after"]) == ("fixed", repr(raw[f]))
    before = column(fixed[0], "range_m")
    assert all(rng[f] == before[f] for f in rng if not 39 <= f <= 61)   # outside the run nothing changes
    assert rng[95] is None   # the 10 m rule's own fix outside the run stands


def test_rejecting_both_range_fixes_restores_every_range_exactly(tmp_path: Path, fixed):
    objects, audit = decide(tmp_path, fixed, row(action="reject", rule="glitch_run"),
                            row(action="reject", rule="range_below_min"))
    assert column(objects, "range_m") == column(objects, "range_m_raw")
    assert len(review_rows(audit)) == 23 + 10 + 1   # the glitch frames; the sub-10 m ones (10 in the run, frame 95)


def test_reject_of_one_frame_restores_only_that_frame(tmp_path: Path, fixed):
    objects, audit = decide(tmp_path, fixed, row(frame=95, action="reject", rule="range_below_min"))
    assert column(objects, "range_m")[95] == 3.0 and column(objects, "range_m")[41] is None
    (r,) = review_rows(audit)
    assert (r["frame"], r["action"], r["before"], r["after"]) == (95, "fixed", "null", "3.0")


def test_rejecting_a_placeholder_flag_clears_the_column(tmp_path: Path, fixed):
    objects, audit = decide(tmp_path, fixed, row(frame=5, action="reject", rule="placeholder_box"))
    assert column(fixed[0], "placeholder_box")[5] is True and column(objects, "placeholder_box")[5] is False
    (r,) = review_rows(audit)
    assert (r["field"], r["action"], r["before"], r["after"]) == ("placeholder_box", "fixed", "true", "false")


def test_accept_changes_nothing_but_is_recorded(tmp_path: Path, fixed):
    objects, audit = decide(tmp_path, fixed, row(frame=95, action="accept", rule="range_below_min"),
                            row(frame=5, action="accept", rule="placeholder_box"))
    assert objects.equals(fixed[0])
    assert [(r["frame"], r["rule"], r["action"], r["before"] == r["after"]) for r in review_rows(audit)] == \
        [(5, "review:accept", "reviewed", True), (95, "review:accept", "reviewed", True)]
    assert audit.num_rows == fixed[1].num_rows + 2


def test_every_manual_action(tmp_path: Path, fixed):
    objects, audit = decide(
        tmp_path, fixed,
        row(frame=10, action="remove_range"), row(frame=11, action="set_range", value="512.5"),
        row(frame=12, action="set_class", value="Airplane"), row(frame=13, action="set_box", value="1 2 3.5 4"),
        row(frame=5, action="set_box", value="10 20 30 40"), row(frame=14, action="drop_object"))
    assert column(objects, "range_m")[10] is None and column(objects, "range_m_raw")[10] == 570.0
    assert column(objects, "range_m")[11] == 512.5 and column(objects, "class")[12] == "Airplane"
    box = {f: (r["x"], r["y"], r["w"], r["h"]) for f, r in ((r["frame"], r) for r in objects.to_pylist()
                                                          if r["object_id"] == HELI)}
    assert box[13] == (1.0, 2.0, 3.5, 4.0) and box[5] == (10.0, 20.0, 30.0, 40.0)
    assert column(objects, "placeholder_box")[5] is False   # a drawn box is no placeholder
    assert 14 not in column(objects, "frame") and objects.num_rows == fixed[0].num_rows - 1
    got = {r["frame"]: (r["rule"], r["action"], r["field"], r["before"], r["after"]) for r in review_rows(audit)}
    assert got == {10: ("review:remove_range", "fixed", "range_m", "570.0", "null"),
                   11: ("review:set_range", "fixed", "range_m", "567.0", "512.5"),
                   12: ("review:set_class", "fixed", "class", "Helicopter", "Airplane"),
                   13: ("review:set_box", "fixed", "bb", "100.0,100.0,20.0,12.0", "1.0,2.0,3.5,4.0"),
                   5: ("review:set_box", "fixed", "bb", "100.0,100.0,16.0,16.0", "10.0,20.0,30.0,40.0"),
                   14: ("review:drop_object", "fixed", "object", "kept", "dropped")}
    assert objects.schema == CURATED_OBJECTS


def test_a_whole_track_decision_covers_every_frame_of_the_object(tmp_path: Path, fixed):
    objects, audit = decide(tmp_path, fixed, row(object_id=PLANE, action="set_class", value="Drone"))
    assert set(column(objects, "class", PLANE).values()) == {"Drone"}
    assert set(column(objects, "class").values()) == {"Helicopter"}   # the other object untouched
    assert [r["frame"] for r in review_rows(audit)] == list(range(10))
    objects, _ = decide(tmp_path, fixed, row(object_id=PLANE, action="drop_object"))
    assert column(objects, "frame", PLANE) == {} and objects.num_rows == fixed[0].num_rows - 10


def test_comments_and_blank_lines_keep_the_physical_line_numbers(tmp_path: Path, fixed):
    path = tmp_path / "d.csv"
    path.write_text("\n".join([HEADER, "# a comment, with commas", "", row(frame=95, action="accept",
                                                                           rule="range_below_min"),
                               '"# quoted comment",x', row(frame=10, action="set_range", value="-1")]) + "\n")
    with pytest.raises(AOTFormatError) as exc:
        read_decisions(path)
    assert str(exc.value).startswith(f"{path}: line 6: set_range value '-1'")
    path.write_text("\n".join([HEADER, "", "# note", row(frame=95, action="accept", rule="range_below_min")]) + "\n")
    (d,) = read_decisions(path)
    assert d.line == 4 and d.frame == 95 and d.rule == "range_below_min"
    _, audit = apply_decisions(*fixed, [d], str(path))
    assert review_rows(audit)[0]["decision_line"] == 4


BAD = {
    "no matching object": ([row(frame=500, action="remove_range")], 2, "matches no object"),
    "other part": ([row(part="part2", frame=10, action="remove_range")], 2, "matches no object"),
    "rule did not fire": ([row(frame=10, action="reject", rule="range_below_min")], 2, "did not fire"),
    "rule never fired on the track": ([row(object_id=PLANE, action="accept", rule="glitch_run")], 2, "did not fire"),
    "accept and reject": ([row(frame=95, action="accept", rule="range_below_min"),
                           row(frame=95, action="reject", rule="range_below_min")], 3, "contradicts line 2"),
    "two ranges": ([row(frame=10, action="set_range", value="5"), row(frame=10, action="remove_range")], 3,
                   "contradicts line 2"),
    "whole track and a frame": ([row(action="set_class", value="Drone"),
                                 row(frame=10, action="set_class", value="Bird")], 3, "contradicts line 2"),
    "reject and a manual range": ([row(frame=95, action="reject", rule="range_below_min"),
                                   row(frame=95, action="set_range", value="50")], 3, "contradicts line 2"),
    "drop and anything": ([row(frame=10, action="drop_object"), row(frame=10, action="accept", rule="range_jump")],
                          3, "contradicts line 2"),
    "unknown action": ([row(frame=10, action="delete")], 2, "unknown action 'delete'"),
    "unknown rule": ([row(frame=10, action="accept", rule="range_glitch")], 2, "'range_glitch' is not a rule"),
    "rule on a manual fix": ([row(frame=10, action="remove_range", rule="glitch_run")], 2, "takes no rule"),
    "unknown class": ([row(frame=10, action="set_class", value="bird")], 2, "'bird' is not a class"),
    "bad range": ([row(frame=10, action="set_range", value="nan")], 2, "not a positive finite number"),
    "zero range": ([row(frame=10, action="set_range", value="0")], 2, "not a positive finite number"),
    "bad box": ([row(frame=10, action="set_box", value='"1,2,3,4"')], 2, "is not 'x y w h'"),
    "box without size": ([row(frame=10, action="set_box", value="1 2 0 4")], 2, "is not 'x y w h'"),
    "value where none belongs": ([row(frame=10, action="remove_range", value="3")], 2, "takes no value"),
    "bad frame": ([row(frame="1.0", action="remove_range")], 2, "frame '1.0' is not a frame number"),
    "no reviewer": ([row(frame=10, action="remove_range", reviewer="")], 2, "reviewer is required"),
    "short row": ([row(frame=10, action="remove_range") + ",extra"], 2, "10 cells, expected 9"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_a_bad_decision_is_one_error_naming_the_file_and_line(tmp_path: Path, fixed, case: str):
    lines, line, message = BAD[case]
    with pytest.raises(AOTFormatError) as exc:
        decide(tmp_path, fixed, *lines)
    assert exc.value.file == str(tmp_path / "decisions.csv") and exc.value.record == f"line {line}"
    assert message in exc.value.problem


def test_an_unknown_or_missing_column_is_an_error_on_the_header(tmp_path: Path):
    path = tmp_path / "d.csv"
    path.write_text(HEADER + ",comment\n")
    with pytest.raises(AOTFormatError, match=r"line 1: unknown column 'comment'"):
        read_decisions(path)
    path.write_text(HEADER.replace(",value", "") + "\n")
    with pytest.raises(AOTFormatError, match=r"line 1: header is"):
        read_decisions(path)
    with pytest.raises(AOTFormatError, match="not found"):
        read_decisions(tmp_path / "missing.csv")


def test_the_project_file_parses_and_holds_no_decision():
    assert read_decisions(Path(__file__).parents[1] / "review" / "decisions.csv") == []


def test_same_decisions_give_the_same_bytes(tmp_path: Path, fixed):
    lines = [row(action="reject", rule="glitch_run"), row(frame=12, action="set_class", value="Bird"),
             row(object_id=PLANE, frame=3, action="drop_object")]

    def digest(name: str) -> tuple[str, str]:
        objects, audit = decide(tmp_path, fixed, *lines, name=name)
        write_table(tmp_path / f"{name}.o.parquet", objects, CURATED_OBJECTS)
        write_table(tmp_path / f"{name}.a.parquet", audit, LABEL_FIXES)
        return tuple(hashlib.sha256((tmp_path / f"{name}.{k}.parquet").read_bytes()).hexdigest() for k in "oa")

    assert digest("a.csv") == digest("b.csv")
    objects, audit = decide(tmp_path, fixed, *lines)
    keys = [(r["part"], r["flight_id"], r["frame"], r["object_id"], r["rule"]) for r in audit.to_pylist()]
    assert keys == sorted(keys)
    assert counts_by_action(read_decisions(tmp_path / "a.csv")) == {
        "accept": 0, "reject": 1, "remove_range": 0, "set_range": 0, "set_class": 1, "set_box": 0, "drop_object": 1}
