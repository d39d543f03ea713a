"""``aotdepth audit``: summaries, one flight frame by frame, the gallery, a clear error without inputs."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pyarrow as pa
import pytest

from pipeline.aot import image_key
from pipeline.cli import main
from pipeline.curation.rules import apply_rules
from pipeline.curation.schemas import CURATED_OBJECTS, FRAMES, LABEL_FIXES, OBJECTS, write_table

FID = "d" * 32


@pytest.fixture
def tree(tmp_path: Path) -> Path:
    frames, objects = [], []
    for f in range(6):
        t = 10**18 + f * 10**8
        frames.append(dict(part="part1", flight_id=FID, frame=f, time_ns=t, img_name=f"{t}{FID}.png", width=320,
                           height=240, n_objects=2))
        objects += [dict(part="part1", flight_id=FID, frame=f, time_ns=t, object_id="Helicopter1",
                         **{"class": "Helicopter"}, x=100.0, y=80.0, w=20.0, h=12.0, range_m=8.0 if f < 2 else 400.0 + f,
                         planned=True, is_above_horizon=1),
                    dict(part="part1", flight_id=FID, frame=f, time_ns=t, object_id="Bird1", **{"class": "Bird"},
                         x=0.0, y=10.0, w=6.0, h=6.0, range_m=None, planned=False, is_above_horizon=0)]
        if f != 5:  # one image missing: the gallery says so instead of failing
            path = tmp_path / "raw" / image_key("part1", FID, t)
            path.parent.mkdir(parents=True, exist_ok=True)
            cv2.imwrite(str(path), np.full((240, 320), 40 * f, np.uint8))
    frames_t, objects_t = pa.Table.from_pylist(frames, schema=FRAMES), pa.Table.from_pylist(objects, schema=OBJECTS)
    fixed, audit = apply_rules(objects_t, frames_t, min_range_m=10.0, max_range_rate_mps=100.0, range_noise_m=5.0,
                               clip_margin_px=0.5)
    write_table(tmp_path / "interim" / "frames.parquet", frames_t, FRAMES)
    write_table(tmp_path / "interim" / "objects_fixed.parquet", fixed, CURATED_OBJECTS)
    write_table(tmp_path / "curated" / "label_fixes.parquet", audit, LABEL_FIXES)
    return tmp_path


def args(tree: Path, *extra: str) -> list[str]:
    return ["audit", "--curated", str(tree / "curated"), "--interim", str(tree / "interim"), "--raw", str(tree / "raw"),
            *extra]


def test_summary_per_rule_class_and_flight(tree: Path, capsys):
    assert main(args(tree)) == 0
    out = capsys.readouterr().out
    # 2 short ranges; 6 clipped birds, 6 placeholder (6 x 6) bird boxes; the raw 8 m -> 402 m jump
    assert "2 fixed" in out and "13 flagged" in out
    for text in ("per rule:", "range_below_min  fixed", "box_clipped", "placeholder_box", "per class:", "Helicopter", "per flight:", FID):
        assert text in out


def test_one_flight_frame_by_frame(tree: Path, capsys):
    assert main(args(tree, "--flight", f"part1/{FID}", "--rule", "range_below_min")) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 4 and lines[2].split()[:4] == ["part1", "0", "Helicopter1", "Helicopter"]
    assert "8.0" in lines[2] and "null" in lines[2]
    assert main(args(tree, "--flight", "e" * 32)) == 0
    assert "no fixes" in capsys.readouterr().out


def test_gallery_draws_a_contact_sheet(tree: Path, capsys):
    out = tree / "sheet.png"
    assert main(args(tree, "--gallery", str(out), "--columns", "4", "--rule", "box_clipped")) == 0
    assert "6 crops" in capsys.readouterr().out
    assert main(args(tree, "--gallery", str(out), "--columns", "4")) == 0
    printed = capsys.readouterr().out
    assert "15 crops" in printed and "(2 images missing)" in printed  # frame 5: clipped + placeholder
    sheet = cv2.imread(str(out))
    assert sheet.shape[1] == 4 * 192 and sheet.shape[0] == 4 * (192 + 34)
    assert (sheet[:192, :192, 2] > 200).any()  # the red box is drawn on the first crop


def test_missing_inputs_are_one_clear_error(tmp_path: Path, capsys):
    assert main(["audit", "--curated", str(tmp_path)]) == 2
    assert "label_fixes.parquet" in capsys.readouterr().err


def test_help_lists_the_rules(capsys):
    with pytest.raises(SystemExit):
        main(["audit", "--help"])
    out = capsys.readouterr().out
    assert "range_below_min" in out and "glitch_run" in out and "placeholder_box" in out and "--gallery" in out and "--flight" in out


@pytest.fixture
def decided(tree: Path) -> Path:
    """The tree's audit with two reviewer decisions applied (pipeline.curation.decisions)."""
    from pipeline.curation.decisions import apply_decisions, read_decisions
    from pipeline.curation.schemas import read_table

    path = tree / "decisions.csv"
    path.write_text("part,flight_id,frame,object_id,action,rule,value,reason,reviewer\n"
                    f"part1,{FID},0,Helicopter1,reject,range_below_min,,GPS is right here,ana\n"
                    f"part1,{FID},,Bird1,set_class,,Drone,a drone on every frame,bo\n")
    fixed = read_table(tree / "interim" / "objects_fixed.parquet", CURATED_OBJECTS)
    audit = read_table(tree / "curated" / "label_fixes.parquet", LABEL_FIXES)
    fixed, audit = apply_decisions(fixed, audit, read_decisions(path), str(path))
    write_table(tree / "curated" / "label_fixes.parquet", audit, LABEL_FIXES)
    return tree


def test_summary_shows_the_decisions_beside_the_rules(decided: Path, capsys):
    assert main(args(decided)) == 0
    out = capsys.readouterr().out
    assert "2 fixed, 13 flagged by the rules; 2 reviewer decisions on 7 object-frames" in out
    assert "review:reject" in out and "review:set_class" in out
    section = out.split("reviewer decisions (review:*, by file line):")[1].splitlines()
    assert section[3].split()[:2] == ["2", "review:reject"] and "GPS is right here" in section[3]
    assert section[4].split()[:2] == ["3", "review:set_class"] and section[4].split()[6:9] == ["6", "6", "bo"]


def test_decisions_lists_every_decided_object_frame(decided: Path, capsys):
    assert main(args(decided, "--decisions")) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 2 + 1 + 6
    assert lines[2].split()[:8] == ["2", "part1", FID, "0", "Helicopter1", "review:reject", "fixed", "range_m"]
    assert main(args(decided, "--rule", "review:set_class")) == 0
    assert "review:reject" not in capsys.readouterr().out


def test_suspects_prints_the_queue_or_one_clear_error(tmp_path: Path, capsys):
    import polars as pl

    path = tmp_path / "suspects.parquet"
    assert main(["audit", "--suspects", "--suspects-file", str(path)]) == 2
    assert capsys.readouterr().err.strip() == f"aotdepth audit: error: {path}: not found (run `dvc repro suspects` first)"
    pl.DataFrame({"rank": [2, 1], "part": ["part1"] * 2, "flight_id": [FID] * 2, "frame": [7, None],
                  "object_id": ["Helicopter1", "Airplane1"], "class": ["Helicopter", "Airplane"], "split": ["train", None],
                  "source": ["physics", "model"], "check": ["size_vs_range", "depth_disagrees"], "score": [0.4, 0.9],
                  "evidence": ["8 px at 400 m", "model 300 m vs label 1200 m"],
                  "suggested_action": ["set_box", "remove_range"], "suggested_value": ["1 2 3 4", None],
                  "checks": ["size_vs_range", "depth_disagrees"],
                  "decisions": [[{"frame": 7, "action": "set_box", "value": "1 2 3 4"}],
                                [{"frame": None, "action": "remove_range", "value": None}]]},
                 schema_overrides={"rank": pl.Int64, "frame": pl.Int64}).write_parquet(path)
    assert main(["audit", "--suspects", "--suspects-file", str(path), "--limit", "1"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("2 suspects") and "physics  size_vs_range    1" in out
    table = out.split("\n\n")[-1].splitlines()
    assert table[2].split()[:2] == ["1", "part1"] and "depth_disagrees" in table[2] and table[3] == "... 1 more"
